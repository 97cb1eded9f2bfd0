"""ROS 2 bags in SQLite storage (`.db3` beside `metadata.yaml`, rosbag2's default up to Humble), read with `rosbags`.

`rosbags` is the standard rosbag2 reader outside a ROS installation (pure Python). The same
topics and options as a ROS 2 MCAP bag apply (`uwmarl_cli.ingest.ros2_mcap_adapter`): a
NavSatFix topic for positions, a Temperature topic (or `--variable COLUMN=TOPIC:FIELD`), a
FluidPressure topic for depth; times are each message's receive time (ns).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from uwmarl_cli.errors import InputError, LogFormatError
from uwmarl_cli.ingest import _mcap
from uwmarl_cli.ingest.options import IngestOptions
from uwmarl_cli.ingest.registry import FileResult
from uwmarl_cli.ingest.ros2_mcap_adapter import bag_result, choose_topics

SQLITE_MAGIC = b"SQLite format 3\x00"
METADATA = "metadata.yaml"


class Rosbag2SqliteAdapter:
    """A rosbag2 bag's SQLite file; the bag is its folder (the file and its `metadata.yaml`)."""

    name = "rosbag2-sqlite"

    def sniff(self, path: Path, head: bytes) -> bool:
        """An SQLite database with a rosbag2 `metadata.yaml` beside it."""
        return head.startswith(SQLITE_MAGIC) and (path.parent / METADATA).is_file()

    def read(self, path: Path, options: IngestOptions) -> FileResult:
        """Decode the chosen topics of the bag this file belongs to."""
        from rosbags.rosbag2 import Reader
        from rosbags.typesys import Stores, get_typestore

        try:
            with Reader(path.parent) as reader:
                connections = list(reader.connections)
                channels = [
                    _mcap.Channel(c.id, c.topic, "cdr", c.msgtype, "ros2msg", b"") for c in connections
                ]
                counts: dict[str, int] = {}
                for c in connections:
                    counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
                topics = choose_topics(path, channels, options)
                store = get_typestore(Stores.ROS2_HUMBLE)
                decoded: dict[str, list[tuple[int, Any]]] = {}
                wanted = [c for c in connections if c.topic in topics.wanted]
                for connection, time_ns, raw in reader.messages(connections=wanted) if wanted else ():
                    try:
                        message = store.deserialize_cdr(raw, connection.msgtype)
                    except Exception as exc:  # rosbags raises its own and plain errors on bad CDR
                        raise LogFormatError(
                            path, f"topic {connection.topic}: not decodable {connection.msgtype} ({exc})"
                        ) from None
                    decoded.setdefault(connection.topic, []).append((int(time_ns), message))
        except InputError:
            raise
        except Exception as exc:  # rosbags' ReaderError and sqlite3's errors: a bag that cannot be opened
            raise LogFormatError(path, f"not a readable rosbag2 bag ({exc})") from None
        for rows in decoded.values():
            rows.sort(key=lambda r: r[0])
        return bag_result(path, self.name, channels, counts, decoded, topics, options, None)


ADAPTER = Rosbag2SqliteAdapter()
