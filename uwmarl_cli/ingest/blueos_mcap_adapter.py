"""BlueOS MCAP recordings: MAVLink as raw frames on `mavlink_raw/out` and as mavlink2rest JSON on
`mavlink/<sysid>/<compid>/<MESSAGE>`.

Two writers make these files. BlueOS 1.5+ records the JSON only. The BlueOS recorder
(bluerobotics/blueos-recorder, in BlueOS core since mid-2025) writes one channel per Zenoh key:
the same JSON keys (`json`, with a JSON schema generated from the first payload) and the wire
frames mavlink-server publishes on `mavlink_raw/out` (an `application/octet-stream` channel
with no schema, one MAVLink frame per message); see `mcap_writer.encode_recorder_mcap`. It
records `mavlink/…` and `mavlink_raw/…` only while the vehicle is armed: its 2025 versions open
a file (`recorder_YYYYMMDD_HHMMSS.mcap`) each time the vehicle arms, so a day is several files,
which the timeline joins into one vehicle as it joins tlogs; later ones keep one file from
start to stop, other keys recorded while disarmed.

A message type is decoded from the raw frames when the file has them, through the tlog decoder
(each frame behind its log time as one tlog record), so its values are a tlog's bit for bit,
MAVLink 2 extension fields included, which the JSON has been seen to lack. A type the frames do
not carry, and every type of a file with no frames, is decoded from the JSON. Only the channels
of needed message types are kept (SCALED_PRESSURE2 alone can run at hundreds of Hz): the topic
decides before any byte is parsed, and the firehose `mavlink/out` and the per-field keys
`mavlink/<sysid>/<compid>/<MESSAGE>/<field>` are never decoded. The decoded tables are the same
columnar `MessageTable`s a tlog gives, so one function (`mavlink_streams.mavlink_result`) picks
positions, depth and variables for both. `log_time` (ns) is kept at the tables' µs resolution.
"""

from __future__ import annotations

import json
import re
import struct
from pathlib import Path
from typing import Any

import numpy as np

from uwmarl_cli.errors import LogFormatError
from uwmarl_cli.ingest import _mcap
from uwmarl_cli.ingest.mavlink_streams import mavlink_result, wanted_types
from uwmarl_cli.ingest.mcap_writer import FIREHOSE_TOPIC, RAW_TOPIC
from uwmarl_cli.ingest.options import IngestOptions
from uwmarl_cli.ingest.registry import FileResult
from uwmarl_cli.mavlink.json_tables import table_from_json
from uwmarl_cli.mavlink.tlog import MessageTable, decode_tlog

_TOPIC = re.compile(r"^mavlink/(\d+)/(\d+)/([A-Z0-9_]+)$")
_STAMP = struct.Struct(">Q")  # a tlog record's µs timestamp


def _parse_topic(topic: str) -> tuple[int, int, str] | None:
    match = _TOPIC.match(topic)
    return (int(match[1]), int(match[2]), match[3]) if match else None


def _raw_tables(
    path: Path, scan: _mcap.McapScan, wanted: set[str]
) -> tuple[dict[str, MessageTable], dict[str, int], list[str]]:
    """The wanted types decoded from the `mavlink_raw/out` frames, the frames of every type, and warnings."""
    rows = [
        row for cid, found in scan.messages.items() if scan.channels[cid].topic == RAW_TOPIC for row in found
    ]
    if not rows:
        return {}, {}, []
    rows.sort(key=lambda r: r[0])
    records = b"".join(_STAMP.pack(t // 1000) + data for t, data in rows)
    try:
        tlog = decode_tlog(np.frombuffer(records, np.uint8), path, wanted)
    except LogFormatError:
        return {}, {}, [f"no {RAW_TOPIC} message is a MAVLink frame; read the JSON instead"]
    skipped = len(rows) - tlog.report.frames
    warnings = [f"{skipped} {RAW_TOPIC} messages not a valid MAVLink frame, skipped"] if skipped else []
    return tlog.messages, tlog.report.frames_by_type, warnings


def _json_tables(scan: _mcap.McapScan, types: set[str]) -> tuple[dict[str, MessageTable], int]:
    """One table per message type of `types`, rows from every sender, in log-time order; and how many
    messages were skipped because they are not mavlink2rest JSON."""
    by_type: dict[str, list[tuple[int, int, int, bytes]]] = {}
    for cid, rows in scan.messages.items():
        parsed = _parse_topic(scan.channels[cid].topic)
        if parsed is None or parsed[2] not in types:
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


def _is_mavlink(topic: str) -> bool:
    return topic in (FIREHOSE_TOPIC, RAW_TOPIC) or _parse_topic(topic) is not None


class BlueosMcapAdapter:
    """MCAP files that BlueOS records: MAVLink as raw frames (the BlueOS recorder) and mavlink2rest JSON."""

    name = "blueos-mcap"

    def sniff(self, path: Path, head: bytes) -> bool:
        """An MCAP with a `mavlink/<sysid>/<compid>/<MESSAGE>`, `mavlink/out` or `mavlink_raw/out` channel.

        The channels of the file's head decide; when they do not, the summary's: the recorder
        writes MAVLink only while the vehicle is armed, so a file can begin with other keys.
        """
        if not head.startswith(_mcap.MAGIC):
            return False
        return any(_is_mavlink(c.topic) for c in _mcap.first_channels(path)) or any(
            _is_mavlink(c.topic) for c in _mcap.summary_channels(path)
        )

    def read(self, path: Path, options: IngestOptions) -> FileResult:
        """Decode the needed message types from the raw frames where the file has them, else from the JSON."""
        wanted = set(wanted_types(options))

        def needed(channel: _mcap.Channel) -> bool:
            parsed = _parse_topic(channel.topic)
            return channel.topic == RAW_TOPIC or (parsed is not None and parsed[2] in wanted)

        scan = _mcap.scan_mcap(path, needed)
        raw, raw_frames, warnings = _raw_tables(path, scan, wanted)
        from_json, skipped = _json_tables(scan, wanted - set(raw))
        tables = {**from_json, **raw}
        contents: dict[str, int] = {}
        for topic, n in scan.topic_counts().items():
            parsed = _parse_topic(topic)
            if parsed is not None:
                contents[parsed[2]] = contents.get(parsed[2], 0) + n
        contents.update(raw_frames)
        if scan.truncated:
            warnings.insert(0, scan.truncated)
        if skipped:
            warnings.append(f"{skipped} messages not decodable (not mavlink2rest JSON), skipped")
        report = {
            "messages": sum(scan.counts.values()),
            "topics": len(scan.channels),
            "decoded": sum(len(t) for t in tables.values()),
            "not_decodable": skipped,
            "decoded_from": {name: RAW_TOPIC if name in raw else "json" for name in sorted(tables)},
            "warnings": warnings,
        }
        return mavlink_result(path, self.name, tables, contents, report, options)


ADAPTER = BlueosMcapAdapter()
