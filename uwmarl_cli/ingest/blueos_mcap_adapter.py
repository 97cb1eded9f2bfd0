"""BlueOS 1.5+ MCAP recordings: mavlink2rest JSON on `mavlink/<sysid>/<compid>/<MESSAGE>` topics.

Only the channels of the message types ingest needs are decoded (SCALED_PRESSURE2 alone can
run at hundreds of Hz, and the firehose `mavlink/out` repeats everything): the topic decides
before any JSON is parsed. The decoded tables are the same columnar `MessageTable`s a tlog
gives, so one function (`mavlink_streams.mavlink_result`) picks positions, depth and
variables for both. `log_time` (ns) is kept at the tables' µs resolution.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np

from uwmarl_cli.ingest import _mcap
from uwmarl_cli.ingest.mavlink_streams import mavlink_result, wanted_types
from uwmarl_cli.ingest.mcap_writer import FIREHOSE_TOPIC
from uwmarl_cli.ingest.options import IngestOptions
from uwmarl_cli.ingest.registry import FileResult
from uwmarl_cli.mavlink.json_tables import table_from_json
from uwmarl_cli.mavlink.tlog import MessageTable

_TOPIC = re.compile(r"^mavlink/(\d+)/(\d+)/([A-Z0-9_]+)$")


def _parse_topic(topic: str) -> tuple[int, int, str] | None:
    match = _TOPIC.match(topic)
    return (int(match[1]), int(match[2]), match[3]) if match else None


def _tables(scan: _mcap.McapScan) -> tuple[dict[str, MessageTable], int]:
    """One table per wanted message type, rows from every sender, in log-time order; and how many
    messages were skipped because they are not mavlink2rest JSON."""
    by_type: dict[str, list[tuple[int, int, int, bytes]]] = {}
    for cid, rows in scan.messages.items():
        parsed = _parse_topic(scan.channels[cid].topic)
        if parsed is None:
            continue
        sysid, compid, name = parsed
        bucket = by_type.setdefault(name, [])
        bucket.extend((t, sysid, compid, data) for t, data in rows)
    tables: dict[str, MessageTable] = {}
    skipped = 0
    for name, found in by_type.items():
        found.sort(key=lambda r: r[0])
        kept, messages = [], []
        for row in found:
            message = _message(row[3])
            if message is None:
                skipped += 1
            else:
                kept.append(row)
                messages.append(message)
        tables[name] = table_from_json(
            name,
            np.array([r[0] // 1000 for r in kept], np.int64),
            np.array([r[1] for r in kept], np.uint8),
            np.array([r[2] for r in kept], np.uint8),
            messages,
        )
    return tables, skipped


def _message(data: bytes) -> dict[str, Any] | None:
    """The `message` object of a mavlink2rest payload, or None when the payload is not one."""
    try:
        message = json.loads(data)["message"]
    except (ValueError, KeyError, TypeError):
        return None
    return message if isinstance(message, dict) else None


class BlueosMcapAdapter:
    """MCAP files that BlueOS records, with MAVLink as mavlink2rest JSON."""

    name = "blueos-mcap"

    def sniff(self, path: Path, head: bytes) -> bool:
        """An MCAP whose first channels include a `mavlink/<sysid>/<compid>/<MESSAGE>` or the firehose topic."""
        if not head.startswith(_mcap.MAGIC):
            return False
        return any(c.topic == FIREHOSE_TOPIC or _parse_topic(c.topic) for c in _mcap.first_channels(path))

    def read(self, path: Path, options: IngestOptions) -> FileResult:
        """Decode the JSON of the needed message types only, then pick streams as for a tlog."""
        wanted = set(wanted_types(options))

        def needed(channel: _mcap.Channel) -> bool:
            parsed = _parse_topic(channel.topic)
            return parsed is not None and parsed[2] in wanted

        scan = _mcap.scan_mcap(path, needed)
        contents: dict[str, int] = {}
        for topic, n in scan.topic_counts().items():
            parsed = _parse_topic(topic)
            if parsed is not None:
                contents[parsed[2]] = contents.get(parsed[2], 0) + n
        tables, skipped = _tables(scan)
        warnings = [scan.truncated] if scan.truncated else []
        if skipped:
            warnings.append(f"{skipped} messages not decodable (not mavlink2rest JSON), skipped")
        report = {
            "messages": sum(scan.counts.values()),
            "topics": len(scan.channels),
            "decoded": sum(len(v) for v in scan.messages.values()) - skipped,
            "not_decodable": skipped,
            "warnings": warnings,
        }
        return mavlink_result(path, self.name, tables, contents, report, options)


ADAPTER = BlueosMcapAdapter()
