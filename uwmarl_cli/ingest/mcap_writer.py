"""Writing MCAP logs the way BlueOS and rosbag2 record them: test data and sample campaigns.

`write_blueos_mcap` lays MAVLink messages out as BlueOS 1.5+ does: one JSON channel per
`mavlink/<sysid>/<compid>/<MESSAGE>`, mavlink2rest payloads, and (optionally) every message
again on the firehose topic `mavlink/out`. `write_recorder_mcap` lays them out as the BlueOS
recorder does (see `encode_recorder_mcap`): the same JSON keys plus the raw frames on
`mavlink_raw/out`. `write_ros2_mcap` writes CDR `sensor_msgs` bags.
"""

from __future__ import annotations

import io
import json
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from uwmarl_cli._atomic import write_bytes
from uwmarl_cli.mavlink.json_tables import message_to_json
from uwmarl_cli.mavlink.writer import Message, encode_frames, extension_fields

FIREHOSE_TOPIC = "mavlink/out"
#: The key mavlink-server publishes every MAVLink frame of its hub on, one frame per sample.
RAW_TOPIC = "mavlink_raw/out"
#: The MCAP message encoding the BlueOS recorder gives a Zenoh `application/octet-stream` key.
RAW_ENCODING = "application/octet-stream"

#: rosbag2 message definitions (with their dependencies) of the sensor types ingest reads.
_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
_SEP = "=" * 80 + "\n"
ROS2_MSGDEFS: dict[str, str] = {
    "sensor_msgs/msg/NavSatFix": (
        "std_msgs/Header header\nNavSatStatus status\nfloat64 latitude\nfloat64 longitude\n"
        "float64 altitude\nfloat64[9] position_covariance\nuint8 position_covariance_type\n"
        f"{_SEP}{_HEADER}{_SEP}{_TIME}{_SEP}MSG: sensor_msgs/NavSatStatus\nint8 status\nuint16 service\n"
    ),
    "sensor_msgs/msg/Temperature": (
        f"std_msgs/Header header\nfloat64 temperature\nfloat64 variance\n{_SEP}{_HEADER}{_SEP}{_TIME}"
    ),
    "sensor_msgs/msg/FluidPressure": (
        f"std_msgs/Header header\nfloat64 fluid_pressure\nfloat64 variance\n{_SEP}{_HEADER}{_SEP}{_TIME}"
    ),
}


def encode_blueos_mcap(
    records: Iterable[tuple[int, Message]],
    firehose: bool = True,
    chunk_size: int = 256 * 1024,
) -> bytes:
    """Return the bytes of a BlueOS-style MCAP of `records` ((log_time ns, Message) pairs, time order)."""
    from mcap.writer import CompressionType, Writer

    buf = io.BytesIO()
    writer = Writer(buf, chunk_size=chunk_size, compression=CompressionType.ZSTD)
    writer.start(profile="", library="uwmarl")
    channels: dict[str, int] = {}
    sequence: dict[tuple[int, int], int] = {}

    def channel(topic: str) -> int:
        if topic not in channels:
            channels[topic] = writer.register_channel(topic=topic, message_encoding="json", schema_id=0)
        return channels[topic]

    for log_time_ns, message in records:
        key = (message.system_id, message.component_id)
        seq = sequence.get(key, 0)
        sequence[key] = (seq + 1) % 256
        name = message.name.upper()
        payload = message_to_json(name, message.fields, message.system_id, message.component_id, seq)
        data = json.dumps(payload, separators=(",", ":")).encode()
        topics = [f"mavlink/{message.system_id}/{message.component_id}/{name}"]
        if firehose:
            topics.append(FIREHOSE_TOPIC)
        for topic in topics:
            writer.add_message(
                channel_id=channel(topic),
                log_time=log_time_ns,
                data=data,
                publish_time=log_time_ns,
                sequence=seq,
            )
    writer.finish()
    return buf.getvalue()


def write_blueos_mcap(path: Path, records: Iterable[tuple[int, Message]], firehose: bool = True) -> None:
    """Write a BlueOS-style MCAP (see `encode_blueos_mcap`) to `path` atomically."""
    write_bytes(path, encode_blueos_mcap(records, firehose))


def _json_schema(value: Any) -> dict[str, Any]:
    """The JSON schema the BlueOS recorder derives from a channel's first payload."""
    if isinstance(value, dict):
        return {"type": "object", "properties": {k: _json_schema(v) for k, v in sorted(value.items())}}
    if isinstance(value, list):
        return {"type": "array", "items": _json_schema(value[0]) if value else {}}
    if isinstance(value, bool):
        return {"type": "boolean"}
    if isinstance(value, int):
        return {"type": "integer"}
    if isinstance(value, float):
        return {"type": "number"}
    return {"type": "string"} if isinstance(value, str) else {"type": "null"}


def encode_recorder_mcap(
    records: Sequence[tuple[int, Message]],
    raw: bool = True,
    json_extensions: bool = True,
    chunk_size: int = 1024 * 1024,
) -> bytes:
    """Return the bytes of an MCAP of `records` ((log_time ns, Message) pairs) as the BlueOS recorder writes it.

    What bluerobotics/blueos-recorder's source says, and this follows: it subscribes to every
    Zenoh key and registers one channel per key when the key's first sample comes. A sample
    of encoding `application/json` makes a `json` channel whose schema (encoding `jsonschema`,
    named after the key with `/` turned into `.`) is generated from that first payload, and
    only JSON objects are recorded; `application/octet-stream` (mavlink-server's
    `mavlink_raw/out`, encoding `application/octet-stream;mavlink`) makes an
    `application/octet-stream` channel with no schema whose messages are the wire bytes of one
    MAVLink frame each. mavlink-server publishes every message as mavlink2rest JSON on
    `mavlink/out`, on `mavlink/<sysid>/<compid>/<MESSAGE>` and on one key per field
    (`…/<MESSAGE>/<field>`, kept here when the field's JSON is an object, as enums and bitmasks
    are). Log and publish time are the sample's time in ns; chunks are LZ4-compressed.

    Args:
        records: the messages in time order; each is packed by pymavlink (one sequence per sender).
        raw: write the frames on `mavlink_raw/out` (recorders that predate it do not).
        json_extensions: False leaves the MAVLink 2 extension fields out of the JSON, as
            mavlink-server's JSON has been seen to do.
        chunk_size: uncompressed bytes per chunk.
    """
    from mcap.writer import CompressionType, Writer

    buf = io.BytesIO()
    writer = Writer(buf, chunk_size=chunk_size, compression=CompressionType.LZ4)
    writer.start(profile="", library="uwmarl")
    channels: dict[str, int] = {}
    sequence: dict[int, int] = {}

    def add(topic: str, log_time_ns: int, data: bytes, payload: dict[str, Any] | None) -> None:
        if topic not in channels:
            if payload is None:
                channels[topic] = writer.register_channel(
                    topic=topic, message_encoding=RAW_ENCODING, schema_id=0
                )
            else:
                schema = json.dumps(_json_schema(payload), separators=(",", ":")).encode()
                schema_id = writer.register_schema(topic.replace("/", "."), "jsonschema", schema)
                channels[topic] = writer.register_channel(
                    topic=topic, message_encoding="json", schema_id=schema_id
                )
        cid = channels[topic]
        seq = sequence.get(cid, 0)
        sequence[cid] = seq + 1
        writer.add_message(
            channel_id=cid, log_time=log_time_ns, data=data, publish_time=log_time_ns, sequence=seq
        )

    frames = encode_frames((t // 1000, m) for t, m in records)
    for (log_time_ns, message), frame in zip(records, frames, strict=True):
        if raw:
            add(RAW_TOPIC, log_time_ns, frame, None)
        name = message.name.upper()
        # A MAVLink 2 frame: magic, length, incompat and compat flags, then the sequence number.
        payload = message_to_json(name, message.fields, message.system_id, message.component_id, frame[4])
        if not json_extensions:
            for absent in extension_fields(name):
                del payload["message"][absent]
        topic = f"mavlink/{message.system_id}/{message.component_id}/{name}"
        for key, part in [(FIREHOSE_TOPIC, payload), (topic, payload)] + [
            (f"{topic}/{k}", v) for k, v in payload["message"].items() if isinstance(v, dict)
        ]:
            add(key, log_time_ns, json.dumps(part, separators=(",", ":")).encode(), part)
    writer.finish()
    return buf.getvalue()


def write_recorder_mcap(
    path: Path, records: Sequence[tuple[int, Message]], raw: bool = True, json_extensions: bool = True
) -> None:
    """Write a BlueOS-recorder-style MCAP (see `encode_recorder_mcap`) to `path` atomically."""
    write_bytes(path, encode_recorder_mcap(records, raw, json_extensions))


def write_ros2_mcap(
    path: Path,
    topics: Mapping[str, tuple[str, Sequence[tuple[int, Mapping[str, Any]]]]],
    chunk_size: int = 1024 * 1024,
) -> None:
    """Write a rosbag2-style CDR MCAP: `topics` maps a topic to (datatype, [(log_time ns, message)]).

    A message is a dict of the type's fields; its `header.stamp` is taken from the log time.
    """
    from mcap_ros2.writer import Writer

    buf = io.BytesIO()
    writer = Writer(buf, chunk_size=chunk_size)
    schemas = {t: writer.register_msgdef(t, ROS2_MSGDEFS[t]) for t in sorted({d for d, _ in topics.values()})}
    merged = sorted(
        (log_time, topic, message) for topic, (_, rows) in topics.items() for log_time, message in rows
    )
    for seq, (log_time, topic, message) in enumerate(merged):
        stamp = {"sec": log_time // 1_000_000_000, "nanosec": log_time % 1_000_000_000}
        body = {"header": {"stamp": stamp, "frame_id": "base_link"}, **message}
        writer.write_message(
            topic, schemas[topics[topic][0]], body, log_time=log_time, publish_time=log_time, sequence=seq
        )
    writer.finish()
    write_bytes(path, buf.getvalue())
