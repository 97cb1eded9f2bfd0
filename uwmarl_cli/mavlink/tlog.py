"""Fast, exact tlog reader: every frame CRC-checked, payloads decoded columnar through numpy.

Decoding follows pymavlink's `ardupilotmega` dialect (the correctness oracle) but never builds
one Python object per message: the frames of each wanted type are gathered into a zero-padded
byte matrix and viewed through a structured dtype generated from the dialect.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from uwmarl_cli.errors import InputError, LogFormatError, reading
from uwmarl_cli.mavlink import _scan
from uwmarl_cli.mavlink._dialect import Dialect, ardupilotmega


@dataclass(frozen=True)
class TlogReport:
    """What the reader found in one tlog, damage included."""

    path: str
    bytes_total: int
    frames: int
    frames_by_type: dict[str, int]
    bytes_skipped: int
    bad_crc: int
    bad_timestamps: int
    unknown_ids: int
    truncated_tail_bytes: int
    #: Frames valid only by the sender's CRC quirk (CRC over the untruncated payload), per
    #: sender `sys<id>/comp<id>` and message type: intact data, so not damage.
    sender_crc_quirk: dict[str, dict[str, int]] = field(default_factory=dict)

    @property
    def damaged(self) -> bool:
        """True when anything in the file was not a valid frame."""
        return bool(self.bytes_skipped or self.truncated_tail_bytes)


@dataclass(frozen=True)
class MessageTable:
    """All frames of one message type, columnar: one array per field, in file order."""

    name: str
    time_us: np.ndarray  # int64, the ground station's clock, µs since the Unix epoch
    sysid: np.ndarray  # uint8
    compid: np.ndarray  # uint8
    values: np.ndarray  # structured array, one field per MAVLink field

    def __len__(self) -> int:
        return int(self.time_us.shape[0])

    def __getitem__(self, field_name: str) -> np.ndarray:
        return self.values[field_name]

    def where(self, mask: np.ndarray) -> MessageTable:
        """Return the rows selected by a boolean mask (the table itself when it selects every row)."""
        if mask.all():
            return self
        return MessageTable(
            self.name, self.time_us[mask], self.sysid[mask], self.compid[mask], self.values[mask]
        )


@dataclass(frozen=True)
class Tlog:
    """A decoded tlog: the wanted message types as tables, and the report of the whole file."""

    report: TlogReport
    messages: dict[str, MessageTable] = field(default_factory=dict)

    def get(self, name: str) -> MessageTable | None:
        """Return the table of a message type, or None when the log holds none of it."""
        return self.messages.get(name)


#: Bytes of a tlog judged per window: its memory is about this, whatever the file's size.
WINDOW_BYTES = 8 << 20

#: `window(start, end)` gives a file's bytes [start, end) as a uint8 array.
Window = Callable[[int, int], np.ndarray]


def read_tlog(path: str | Path, types: Iterable[str] | None = None) -> Tlog:
    """Read a tlog, decoding the message `types` given (all known types when None).

    The file is read window by window, so a long log never sits in memory whole. Damage (garbage
    bytes, bad CRCs, unknown ids, a cut-off tail) is skipped and counted in the report. Raises
    `InputError` for a missing file, `LogFormatError` when no MAVLink frame at all is found.
    """
    path = Path(path)
    with reading(path), path.open("rb") as fh:

        def window(start: int, end: int) -> np.ndarray:
            fh.seek(start)
            return np.frombuffer(fh.read(end - start), np.uint8)

        return _decode(window, os.fstat(fh.fileno()).st_size, path, types)


def decode_tlog(buf: np.ndarray, path: str | Path, types: Iterable[str] | None = None) -> Tlog:
    """Decode tlog bytes held in a uint8 array; `path` names the source in reports and errors."""
    buf = np.ascontiguousarray(buf, np.uint8)
    return _decode(lambda start, end: buf[start:end], int(buf.size), path, types)


@dataclass
class _Parts:
    """One message type's frames, window by window."""

    stamp: list[np.ndarray] = field(default_factory=list)
    sender: list[np.ndarray] = field(default_factory=list)  # uint8 rows (sysid, compid)
    raw: list[np.ndarray] = field(default_factory=list)


def _decode(window: Window, size: int, path: str | Path, types: Iterable[str] | None) -> Tlog:
    """Scan a tlog of `size` bytes window by window and gather the wanted frames' payloads."""
    dialect = ardupilotmega()
    if size == 0:
        raise LogFormatError(path, "empty file")
    wanted = np.zeros_like(dialect.known)
    if types is None:
        wanted[:] = dialect.known
    else:
        for name in types:
            try:
                wanted[dialect.layout(name).msgid] = True
            except KeyError:
                raise InputError(path, f"unknown MAVLink message type {name!r}") from None
    state = _scan.new_state()
    counts = np.zeros(len(dialect.known), np.int64)
    stats = np.zeros(6, np.int64)
    quirks: list[np.ndarray] = []
    parts: dict[int, _Parts] = {}
    while True:
        origin = max(0, int(state[0]) - _scan.LOOKAHEAD)
        stop = int(state[0]) + WINDOW_BYTES
        if stop + _scan.LOOKAHEAD >= size:
            stop = size  # the last window: it holds the rest of the file
        end = min(stop + _scan.LOOKAHEAD, size)
        buf = window(origin, end)
        if buf.size < end - origin:  # the file shrank while it was read: what is left is all of it
            size = stop = origin + int(buf.size)
        rec, stamp, ids, meta, n, s, q = _scan.scan(
            buf, dialect.known, dialect.crc_extra, dialect.full_length, wanted, origin, stop, state
        )
        counts += n
        stats += s
        quirks.append(q)
        if ids.size:
            order = np.argsort(ids, kind="stable")
            bounds = np.flatnonzero(np.diff(ids[order])) + 1
            for chunk in np.split(order, bounds):
                msgid = int(ids[chunk[0]])
                one = parts.setdefault(msgid, _Parts())
                one.stamp.append(stamp[chunk])
                one.sender.append(meta[chunk, :2].astype(np.uint8))
                starts = rec[chunk] + 8 + meta[chunk, 2]
                one.raw.append(_scan.gather(buf, starts, meta[chunk, 3], dialect.by_id[msgid].wire_length))
        if stop == size:
            break
    good_bytes, bad_crc, unknown, tail, frames, bad_time = (int(x) for x in stats)
    if frames == 0:
        raise LogFormatError(path, "not a tlog: no valid MAVLink frame found")
    present = np.flatnonzero(counts)
    report = TlogReport(
        path=str(path),
        bytes_total=size,
        frames=frames,
        frames_by_type={dialect.by_id[int(m)].name: int(counts[m]) for m in present},
        bytes_skipped=size - good_bytes - tail,
        bad_crc=bad_crc,
        bad_timestamps=bad_time,
        unknown_ids=unknown,
        truncated_tail_bytes=tail,
        sender_crc_quirk=_by_sender(np.concatenate(quirks), dialect),
    )
    messages: dict[str, MessageTable] = {}
    for msgid in sorted(parts):
        layout = dialect.by_id[msgid]
        one = parts.pop(msgid)
        sender = np.concatenate(one.sender)
        messages[layout.name] = MessageTable(
            name=layout.name,
            time_us=np.concatenate(one.stamp),
            sysid=np.ascontiguousarray(sender[:, 0]),
            compid=np.ascontiguousarray(sender[:, 1]),
            values=np.concatenate(one.raw).view(layout.dtype).reshape(-1),
        )
    return Tlog(report=report, messages=messages)


def _by_sender(quirks: np.ndarray, dialect: Dialect) -> dict[str, dict[str, int]]:
    """Count (sysid, compid, msgid) rows per sender and message type."""
    out: dict[str, dict[str, int]] = {}
    if not len(quirks):
        return out
    rows, counts = np.unique(quirks, axis=0, return_counts=True)
    for (sysid, compid, msgid), n in zip(rows.tolist(), counts.tolist(), strict=True):
        out.setdefault(f"sys{sysid}/comp{compid}", {})[dialect.by_id[msgid].name] = int(n)
    return out
