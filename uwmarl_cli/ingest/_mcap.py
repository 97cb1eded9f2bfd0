"""Reading MCAP files for the MCAP adapters: channels for sniffing, and only the wanted messages.

Records are walked in file order with the `mcap` library's stream reader, so a file cut off
after a power loss (no footer, no summary, a partial last chunk) reads up to its last intact
record. Inside each chunk, messages are found by their fixed header and only those of wanted
channels are sliced out: nothing is decoded that the adapter does not ask for.
"""

from __future__ import annotations

import io
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uwmarl_cli.errors import LogFormatError

MAGIC = b"\x89MCAP0\r\n"
#: The magic after a text-mode copy or line-ending conversion turned its CR LF into LF.
MAGIC_LF = b"\x89MCAP0\n"
_MESSAGE = 0x05
_CHANNEL = 0x04
_SCHEMA = 0x03
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, body length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log_time, publish_time


@dataclass(frozen=True)
class Channel:
    """One MCAP channel with the schema its messages follow."""

    id: int
    topic: str
    message_encoding: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes


@dataclass
class McapScan:
    """What a pass over an MCAP found: every channel, message counts, and the wanted messages."""

    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)  # messages per channel id
    messages: dict[int, list[tuple[int, bytes]]] = field(default_factory=dict)  # (log_time ns, data)
    truncated: str | None = None  # why reading stopped before the footer, None for a whole file

    def topic_counts(self) -> dict[str, int]:
        """Messages per topic, for reports and refusals."""
        out: dict[str, int] = {}
        for cid, n in self.counts.items():
            topic = self.channels[cid].topic
            out[topic] = out.get(topic, 0) + n
        return out


def _records(path: Path, emit_chunks: bool) -> Iterator[Any]:
    from mcap.stream_reader import StreamReader

    fh = path.open("rb")
    try:
        yield from StreamReader(fh, emit_chunks=emit_chunks).records
    finally:
        fh.close()


def _damage_types() -> tuple[type[BaseException], ...]:
    from mcap.exceptions import McapError

    # A cut-off record surfaces as the library's EndOfFile, a struct error or a decompression error.
    return (McapError, struct.error, EOFError, ValueError, RuntimeError)


def summary_channels(path: Path) -> list[Channel]:
    """The channels an MCAP's summary lists: read from the end of the file, none when it has no summary."""
    from mcap.reader import make_reader

    try:
        with path.open("rb") as fh:
            summary = make_reader(fh).get_summary()
    except _damage_types():
        summary = None
    if summary is None:
        return []
    return [_channel(c, summary.schemas.get(c.schema_id)) for c in summary.channels.values()]


def list_channels(path: Path) -> list[Channel]:
    """The channels of an MCAP: from its summary, or (a cut-off file has none) from a pass over it."""
    # Writers register a channel when its first message comes, anywhere in the file.
    return summary_channels(path) or list(scan_mcap(path, lambda _c: False).channels.values())


def first_channels(path: Path) -> list[Channel]:
    """The channels an MCAP registers before its first message or in its first chunk: a cheap sniff.

    Only the head of the file is read (the first chunk at most), never the whole of it, so a
    cut-off file with no summary costs no more than a whole one. Damage yields what was found.
    """
    from mcap.records import Channel as ChannelRecord
    from mcap.records import Chunk, Message
    from mcap.records import Schema as SchemaRecord
    from mcap.stream_reader import get_chunk_data_stream

    schemas: dict[int, Any] = {}
    found: list[Channel] = []

    def add_channel(record: ChannelRecord) -> None:
        found.append(_channel(record, schemas.get(record.schema_id)))

    try:
        for record in _records(path, emit_chunks=True):
            if isinstance(record, SchemaRecord):
                schemas[record.id] = record
            elif isinstance(record, ChannelRecord):
                add_channel(record)
            elif isinstance(record, Chunk):
                stream, size = get_chunk_data_stream(record)
                _walk_chunk(stream.read(size), schemas, add_channel, lambda _c, _t, _d: None)
                break
            elif isinstance(record, Message):
                break
    except _damage_types():
        pass  # a damaged head: what was found is all a sniff can say
    return found


def _channel(record: Any, schema: Any) -> Channel:
    return Channel(
        id=int(record.id),
        topic=str(record.topic),
        message_encoding=str(record.message_encoding),
        schema_name=str(schema.name) if schema is not None else "",
        schema_encoding=str(schema.encoding) if schema is not None else "",
        schema_data=bytes(schema.data) if schema is not None else b"",
    )


def scan_mcap(path: Path, wanted: Callable[[Channel], bool]) -> McapScan:
    """Count every message and keep the raw data of those on channels `wanted` accepts.

    Raises:
        LogFormatError: the file is not an MCAP (bad magic).
    """
    from mcap.exceptions import InvalidMagic
    from mcap.records import Channel as ChannelRecord
    from mcap.records import Chunk, Message
    from mcap.records import Schema as SchemaRecord
    from mcap.stream_reader import get_chunk_data_stream

    scan = McapScan()
    schemas: dict[int, Any] = {}
    keep: dict[int, list[tuple[int, bytes]] | None] = {}

    def add_channel(record: ChannelRecord) -> None:
        channel = _channel(record, schemas.get(record.schema_id))
        scan.channels[channel.id] = channel
        scan.counts.setdefault(channel.id, 0)
        keep[channel.id] = scan.messages.setdefault(channel.id, []) if wanted(channel) else None

    def add_message(channel_id: int, log_time: int, data: bytes) -> None:
        scan.counts[channel_id] = scan.counts.get(channel_id, 0) + 1
        bucket = keep.get(channel_id)
        if bucket is not None:
            bucket.append((log_time, data))

    try:
        for record in _records(path, emit_chunks=True):
            if isinstance(record, SchemaRecord):
                schemas[record.id] = record
            elif isinstance(record, ChannelRecord):
                add_channel(record)
            elif isinstance(record, Message):
                add_message(record.channel_id, record.log_time, record.data)
            elif isinstance(record, Chunk):
                stream, size = get_chunk_data_stream(record)
                _walk_chunk(stream.read(size), schemas, add_channel, add_message)
    except InvalidMagic:
        raise LogFormatError(path, "not an MCAP file (bad magic)", offset=0) from None
    except _damage_types() as exc:
        scan.truncated = f"cut off before the end of the file ({type(exc).__name__}); read what was intact"
    return scan


def _walk_chunk(
    data: bytes,
    schemas: dict[int, Any],
    add_channel: Callable[[Any], None],
    add_message: Callable[[int, int, bytes], None],
) -> None:
    """Walk the records of one decompressed chunk; message bodies are sliced, never parsed."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel as ChannelRecord
    from mcap.records import Schema as SchemaRecord

    head = _RECORD_HEAD.size
    end = len(data)
    p = 0
    while p + head <= end:
        opcode, length = _RECORD_HEAD.unpack_from(data, p)
        body = p + head
        if body + length > end:
            raise EOFError("record runs past the end of its chunk")
        if opcode == _MESSAGE:
            channel_id, _seq, log_time, _pub = _MESSAGE_HEAD.unpack_from(data, body)
            add_message(channel_id, log_time, data[body + _MESSAGE_HEAD.size : body + length])
        elif opcode in (_CHANNEL, _SCHEMA):
            stream = ReadDataStream(io.BytesIO(data[body : body + length]))
            if opcode == _CHANNEL:
                add_channel(ChannelRecord.read(stream))
            else:
                schema = SchemaRecord.read(stream)
                schemas[schema.id] = schema
        p = body + length
