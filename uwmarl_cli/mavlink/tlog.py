"""Fast, exact tlog reader: every frame CRC-checked, payloads decoded columnar through numpy.

Decoding follows pymavlink's `ardupilotmega` dialect (the correctness oracle) but never builds
one Python object per message: the frames of each wanted type are gathered into a zero-padded
byte matrix and viewed through a structured dtype generated from the dialect.
"""

from __future__ import annotations

from collections.abc import Iterable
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
        """Return the rows selected by a boolean mask."""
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


def read_tlog(path: str | Path, types: Iterable[str] | None = None) -> Tlog:
    """Read a tlog, decoding the message `types` given (all known types when None).

    Damage (garbage bytes, bad CRCs, unknown ids, a cut-off tail) is skipped and counted in
    the report. Raises `InputError` for a missing file, `LogFormatError` when no MAVLink
    frame at all is found.
    """
    path = Path(path)
    with reading(path):
        buf = np.fromfile(path, dtype=np.uint8)
    return decode_tlog(buf, path, types)


def decode_tlog(buf: np.ndarray, path: str | Path, types: Iterable[str] | None = None) -> Tlog:
    """Decode tlog bytes held in a uint8 array; `path` names the source in reports and errors."""
    dialect = ardupilotmega()
    if buf.size == 0:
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
    rec, stamp, ids, meta, counts, stats, quirks = _scan.scan(
        buf, dialect.known, dialect.crc_extra, dialect.full_length, wanted
    )
    good_bytes, bad_crc, unknown, tail, frames, bad_time = (int(x) for x in stats)
    if frames == 0:
        raise LogFormatError(path, "not a tlog: no valid MAVLink frame found")
    present = np.flatnonzero(counts)
    report = TlogReport(
        path=str(path),
        bytes_total=int(buf.size),
        frames=frames,
        frames_by_type={dialect.by_id[int(m)].name: int(counts[m]) for m in present},
        bytes_skipped=int(buf.size) - good_bytes - tail,
        bad_crc=bad_crc,
        bad_timestamps=bad_time,
        unknown_ids=unknown,
        truncated_tail_bytes=tail,
        sender_crc_quirk=_by_sender(quirks, dialect),
    )
    messages: dict[str, MessageTable] = {}
    if ids.size:
        order = np.argsort(ids, kind="stable")
        sorted_ids = ids[order]
        bounds = np.flatnonzero(np.diff(sorted_ids)) + 1
        for chunk in np.split(order, bounds):
            layout = dialect.by_id[int(ids[chunk[0]])]
            starts = rec[chunk] + 8 + meta[chunk, 2]
            raw = _scan.gather(buf, starts, meta[chunk, 3], layout.wire_length)
            messages[layout.name] = MessageTable(
                name=layout.name,
                time_us=stamp[chunk],
                sysid=meta[chunk, 0].astype(np.uint8),
                compid=meta[chunk, 1].astype(np.uint8),
                values=raw.view(layout.dtype).reshape(-1),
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
