"""Writing tlogs: MAVLink frames of pymavlink's `ardupilotmega` dialect, each behind an 8-byte timestamp.

Two ways in. `write_tlog` encodes message by message with pymavlink itself (any message, raw
bytes in between, optional MAVLink 2 signing): the reference, for small files and tests.
`encode_streams` encodes whole columns at once (one numpy row per frame, layouts from the same
dialect) for logs of hundreds of thousands of frames; it gives pymavlink's bytes exactly.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from uwmarl_cli._atomic import write_bytes
from uwmarl_cli.errors import ConfigError
from uwmarl_cli.mavlink._dialect import MessageLayout, ardupilotmega
from uwmarl_cli.mavlink._scan import crc_rows

_STAMP = 8
_HEADER = {1: 6, 2: 10}  # bytes from the magic byte to the payload
_MAGIC = {1: 0xFE, 2: 0xFD}
_CRC = 2
# MAVLink 2 signing timestamps count 10 µs units from 2015-01-01T00:00:00Z.
_SIGNING_EPOCH_US = 1_420_070_400_000_000


@dataclass(frozen=True)
class Message:
    """One MAVLink message to encode: its name (e.g. `HEARTBEAT`) and field values; absent fields are 0."""

    name: str
    fields: Mapping[str, Any] = field(default_factory=dict)
    system_id: int = 1
    component_id: int = 1


#: A tlog record: ground-station time (µs since the Unix epoch) and a message, or raw bytes
#: written as they are (no timestamp added), e.g. garbage between records.
Record = tuple[int, Message | bytes]


@dataclass(frozen=True)
class Stream:
    """Many frames of one message type from one sender: a time and a column per field, a row per frame.

    A field is an array of one value per frame (an `(n, k)` array for a MAVLink array field,
    strings or bytes for a char field) or one scalar for every frame; absent fields are 0.
    """

    name: str
    time_us: np.ndarray
    fields: Mapping[str, Any]
    system_id: int = 1
    component_id: int = 1


@dataclass(frozen=True)
class EncodedTlog:
    """The bytes of a tlog and where each record lies in them, in file order."""

    data: bytes
    offset: np.ndarray  # int64: first byte of each record (its timestamp)
    length: np.ndarray  # int64: record length, timestamp included
    time_us: np.ndarray  # int64
    name: np.ndarray  # str: the message type of each record

    def frame_counts(self) -> dict[str, int]:
        """Return the number of frames of each message type."""
        names, counts = np.unique(self.name, return_counts=True)
        return {str(n): int(c) for n, c in zip(names, counts, strict=True)}


def _pymavlink_module(mavlink_version: int) -> Any:
    if mavlink_version == 2:
        from pymavlink.dialects.v20 import ardupilotmega as v20

        return v20
    if mavlink_version == 1:
        from pymavlink.dialects.v10 import ardupilotmega as v10

        return v10
    raise ConfigError(f"mavlink_version: {mavlink_version} is not 1 or 2")


def _message_class(name: str, mavlink_version: int) -> Any:
    module = _pymavlink_module(mavlink_version)
    msgid = getattr(module, f"MAVLINK_MSG_ID_{name.upper()}", None)
    if msgid is None:
        raise ConfigError(f"{name}: no such message in the MAVLink {mavlink_version} ardupilotmega dialect")
    return module.mavlink_map[msgid]


def _constructor_args(cls: Any, message: Message) -> dict[str, Any]:
    """Return every constructor argument of `cls`; fields only MAVLink 2 has are left out for MAVLink 1."""
    known = _message_class(message.name, 2).fieldnames
    unknown = set(message.fields) - set(known)
    if unknown:
        raise ConfigError(f"{message.name}: no field(s) {sorted(unknown)}; it has {list(known)}")
    args: dict[str, Any] = {}
    array_length = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    for fname, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = array_length[fname]
        if ftype == "char":
            default: Any = b""
        elif n:
            default = [0] * n
        else:
            default = 0
        value = message.fields.get(fname, default)
        args[fname] = value.encode("ascii") if isinstance(value, str) else value
    return args


class _Sender:
    """pymavlink encoders, one per (system, component), so each keeps its own sequence number."""

    def __init__(self, mavlink_version: int, signing_key: bytes | None) -> None:
        self.version = mavlink_version
        self.module = _pymavlink_module(mavlink_version)
        self.signing_key = signing_key
        self.links: dict[tuple[int, int], Any] = {}

    def pack(self, message: Message, time_us: int) -> bytes:
        key = (message.system_id, message.component_id)
        mav = self.links.get(key)
        if mav is None:
            mav = self.module.MAVLink(None, srcSystem=message.system_id, srcComponent=message.component_id)
            if self.signing_key is not None:
                mav.signing.secret_key = self.signing_key
                mav.signing.sign_outgoing = True
            self.links[key] = mav
        if self.signing_key is not None:
            mav.signing.timestamp = max(0, (time_us - _SIGNING_EPOCH_US) // 10)
        cls = _message_class(message.name, self.version)
        try:
            frame = bytes(cls(**_constructor_args(cls, message)).pack(mav))
        except Exception as exc:  # struct.error, TypeError, ValueError: a value that does not fit
            raise ConfigError(f"{message.name}: cannot encode {dict(message.fields)} ({exc})") from None
        mav.seq = (mav.seq + 1) % 256
        return frame


def encode_records(
    records: Iterable[Record], mavlink_version: int = 2, signing_key: bytes | None = None
) -> bytes:
    """Return tlog bytes for `records`, each message packed by pymavlink behind its 8-byte timestamp.

    Args:
        records: (time_us, Message) pairs, or (time_us, bytes) written verbatim.
        mavlink_version: 2 (default) or 1; MAVLink 1 frames carry no extension fields.
        signing_key: a 32-byte secret to sign every MAVLink 2 frame (signing timestamp from time_us).

    Raises:
        ConfigError: an unknown message or field, or a value the field cannot hold.
    """
    if signing_key is not None and (mavlink_version != 2 or len(signing_key) != 32):
        raise ConfigError("signing_key: signing needs MAVLink 2 and a 32-byte key")
    sender = _Sender(mavlink_version, signing_key)
    out = bytearray()
    for time_us, item in records:
        if isinstance(item, bytes | bytearray):
            out += item
        else:
            out += int(time_us).to_bytes(_STAMP, "big") + sender.pack(item, int(time_us))
    return bytes(out)


def encode_frames(records: Iterable[tuple[int, Message]], mavlink_version: int = 2) -> list[bytes]:
    """Return the frame pymavlink packs for each (time_us, Message), as `encode_records` writes it, without the timestamp."""
    sender = _Sender(mavlink_version, None)
    return [sender.pack(message, int(time_us)) for time_us, message in records]


def extension_fields(name: str) -> tuple[str, ...]:
    """The MAVLink 2 extension fields of message `name`: those its MAVLink 1 definition lacks.

    Raises:
        ConfigError: no such message in the dialect.
    """
    base = set(_message_class(name, 1).fieldnames)
    return tuple(f for f in _message_class(name, 2).fieldnames if f not in base)


def write_tlog(
    path: Path, records: Iterable[Record], mavlink_version: int = 2, signing_key: bytes | None = None
) -> None:
    """Write `records` (see `encode_records`) to a tlog at `path` atomically."""
    write_bytes(path, encode_records(records, mavlink_version, signing_key))


@functools.cache
def _mavlink1_payload_length(name: str) -> int:
    return int(_message_class(name, 1).unpacker.size)


def _layout(name: str) -> MessageLayout:
    try:
        return ardupilotmega().layout(name)
    except KeyError:
        raise ConfigError(f"{name}: no such message in the ardupilotmega dialect") from None


def _column(layout: MessageLayout, fname: str, value: Any, n: int) -> np.ndarray:
    """Return `value` as a column of the field's wire type, refusing values it cannot hold."""
    ftype = layout.dtype.fields[fname][0]  # type: ignore[index]
    base = ftype.base
    shape = (n, *ftype.shape)
    if base.kind == "S":
        raw = np.asarray(value)
        if raw.dtype.kind == "U":
            raw = np.char.encode(raw, "ascii")
        if raw.dtype.itemsize > base.itemsize:
            raise ConfigError(f"{layout.name}.{fname}: strings longer than {base.itemsize} characters")
        return np.broadcast_to(raw.astype(base), shape)
    arr = np.asarray(value)
    if base.kind in "iu":
        if arr.dtype.kind not in "iub":
            raise ConfigError(f"{layout.name}.{fname}: needs integers, got {arr.dtype}")
        info = np.iinfo(base)
        if arr.size and (arr.min() < info.min or arr.max() > info.max):
            raise ConfigError(f"{layout.name}.{fname}: values outside {base.name} range")
    try:
        return np.broadcast_to(arr.astype(base), shape)
    except ValueError:
        raise ConfigError(f"{layout.name}.{fname}: expected shape {shape}, got {arr.shape}") from None


def _payloads(stream: Stream, layout: MessageLayout) -> np.ndarray:
    """Return the untruncated payloads of a stream, one `uint8` row per frame."""
    n = len(stream.time_us)
    unknown = set(stream.fields) - set(layout.fieldnames)
    if unknown:
        raise ConfigError(f"{stream.name}: no field(s) {sorted(unknown)}; it has {list(layout.fieldnames)}")
    rows = np.zeros(n, layout.dtype)
    for fname, value in stream.fields.items():
        rows[fname] = _column(layout, fname, value, n)
    return rows.view(np.uint8).reshape(n, layout.dtype.itemsize)


def _encode_stream(stream: Stream, seq: np.ndarray, mavlink_version: int) -> tuple[np.ndarray, np.ndarray]:
    """Return one padded row per record (timestamp + frame) and each row's used length."""
    layout = _layout(stream.name)
    payload = _payloads(stream, layout)
    n, width = payload.shape
    if mavlink_version == 2:
        # MAVLink 2 drops trailing zero bytes of the payload, keeping at least one.
        nonzero = payload != 0
        plen = np.where(nonzero.any(axis=1), width - np.argmax(nonzero[:, ::-1], axis=1), 1)
    else:
        if layout.msgid > 255:
            raise ConfigError(f"{stream.name}: message id {layout.msgid} does not exist in MAVLink 1")
        width = _mavlink1_payload_length(layout.name)
        payload = payload[:, :width]
        plen = np.full(n, width)
    header = _HEADER[mavlink_version]
    rows = np.zeros((n, _STAMP + header + width + _CRC), np.uint8)
    rows[:, :_STAMP] = np.asarray(stream.time_us, ">u8").reshape(n, 1).view(np.uint8)
    frame = rows[:, _STAMP:]
    frame[:, 0] = _MAGIC[mavlink_version]
    frame[:, 1] = plen
    if mavlink_version == 2:
        frame[:, 4] = seq
        frame[:, 5] = stream.system_id
        frame[:, 6] = stream.component_id
        frame[:, 7:10] = np.frombuffer(layout.msgid.to_bytes(3, "little"), np.uint8)
    else:
        frame[:, 2] = seq
        frame[:, 3] = stream.system_id
        frame[:, 4] = stream.component_id
        frame[:, 5] = layout.msgid
    frame[:, header : header + width] = payload
    end = header + plen
    crc = crc_rows(frame, end, layout.crc_extra)
    # Bytes past a truncated payload are zeros; the CRC overwrites the first two of them.
    index = np.arange(n)
    frame[index, end] = crc & 0xFF
    frame[index, end + 1] = crc >> 8
    return rows, _STAMP + end + _CRC


def _sequence_numbers(senders: np.ndarray, order: np.ndarray) -> np.ndarray:
    """Return each frame's sequence number: its rank among its sender's frames in file order, mod 256."""
    seq = np.empty(len(senders), np.uint8)
    in_order = senders[order]
    for sender in np.unique(in_order):
        mine = order[in_order == sender]
        seq[mine] = np.arange(len(mine)) % 256
    return seq


def encode_streams(streams: Sequence[Stream], mavlink_version: int = 2) -> EncodedTlog:
    """Encode whole streams at once into one tlog, records in time order (ties keep stream order).

    Each sender's sequence numbers count its frames in file order, as pymavlink's would.

    Raises:
        ConfigError: an unknown message or field, a value the field cannot hold, or a message
            MAVLink 1 cannot carry.
    """
    _pymavlink_module(mavlink_version)
    sizes = [len(s.time_us) for s in streams]
    time_us = np.concatenate([np.asarray(s.time_us, np.int64) for s in streams] or [np.zeros(0, np.int64)])
    if time_us.size and time_us.min() < 0:
        raise ConfigError("time_us: negative timestamps cannot be written")
    order = np.argsort(time_us, kind="stable")
    senders = np.repeat([s.system_id * 256 + s.component_id for s in streams], sizes)
    seq = _sequence_numbers(senders, order)

    pieces, lengths = [], []
    start = 0
    for stream, size in zip(streams, sizes, strict=True):
        rows, used = _encode_stream(stream, seq[start : start + size], mavlink_version)
        pieces.append(rows[np.arange(rows.shape[1]) < used[:, None]])
        lengths.append(used)
        start += size
    blob = np.concatenate(pieces or [np.zeros(0, np.uint8)])
    length = np.concatenate(lengths or [np.zeros(0, np.int64)]).astype(np.int64)
    source = np.cumsum(length) - length
    # Gather the records into time order: each output byte comes from its record's source offset.
    length_out = length[order]
    offset_out = np.cumsum(length_out) - length_out
    index = np.repeat(source[order] - offset_out, length_out) + np.arange(int(length_out.sum()))
    names = np.repeat(np.array([s.name.upper() for s in streams], dtype=np.str_), sizes)
    return EncodedTlog(
        data=blob[index].tobytes(),
        offset=offset_out,
        length=length_out,
        time_us=time_us[order],
        name=names[order],
    )
