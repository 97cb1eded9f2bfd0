"""DataFlash `.BIN` logs (the autopilot's own log): read through pymavlink's DFReader, and written for tests.

A log is self-describing: FMT records give each message's name, struct format and columns.
Time is `TimeUS` since boot; GPS records carry the GPS week and ms of week that put it on UTC.
"""

from __future__ import annotations

import contextlib
import io
import struct
import tempfile
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from uwmarl_cli._atomic import write_bytes
from uwmarl_cli.errors import ConfigError, InputError, LogFormatError

HEAD = b"\xa3\x95"
FMT_ID = 128
_GPS_EPOCH_S = 315_964_800  # 1980-01-06T00:00:00Z
_WEEK_S = 604_800
#: (first GPS second at which it applies, GPS − UTC in s): leap seconds since 2012.
_LEAP_SECONDS = ((1_025_136_015, 16), (1_119_744_016, 17), (1_167_264_017, 18))
_STRUCT = {
    "b": "b", "B": "B", "h": "h", "H": "H", "i": "i", "I": "I", "q": "q", "Q": "Q", "f": "f", "d": "d",
    "L": "i", "M": "B", "n": "4s", "N": "16s", "Z": "64s", "c": "h", "C": "H", "e": "i", "E": "I",
}  # fmt: skip
_SCALE = {"L": 1e7, "c": 100.0, "C": 100.0, "e": 100.0, "E": 100.0}


@dataclass(frozen=True)
class DataflashLog:
    """The wanted message types of one log, columnar (one array per column), and a count of every type."""

    path: Path
    counts: dict[str, int]
    tables: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    parameters: dict[str, float] = field(default_factory=dict)
    damage: str | None = None  # where reading stopped short of the end of the file, and why

    def get(self, name: str) -> dict[str, np.ndarray] | None:
        """The columns of a message type (`TimeUS` among them), or None when the log has none of it."""
        return self.tables.get(name)


def read_dataflash(path: Path, types: Iterable[str]) -> DataflashLog:
    """Read the message `types` (and every PARM) of a DataFlash log, as far as it is intact.

    A cut-off tail is simply the end. A damaged FMT record (DFReader refuses the whole file
    over one) ends the log where it lies: the records before it are read and `damage` says so.

    Raises:
        InputError: the file is missing; LogFormatError: it holds no readable DataFlash record.
    """
    if not path.is_file():
        raise InputError(path, "no such file")
    data = path.read_bytes()
    try:
        return _read(path, path, types, None)
    except _DFReaderFailure as exc:
        at = _first_bad_fmt(data)
        if not at:
            raise LogFormatError(path, f"not a readable DataFlash log ({exc})", offset=at) from None
    # Read the good head from a copy: DFReader maps a whole file and indexes it on opening.
    with tempfile.TemporaryDirectory() as tmp:
        head = Path(tmp) / path.name
        head.write_bytes(data[:at])
        try:
            return _read(path, head, types, (at, len(data) - at))
        except _DFReaderFailure as exc:
            raise LogFormatError(path, f"not a readable DataFlash log ({exc})", offset=at) from None


class _DFReaderFailure(Exception):
    """DFReader could not open or index a file (it raises bare `Exception`s)."""


def _read(path: Path, source: Path, types: Iterable[str], cut: tuple[int, int] | None) -> DataflashLog:
    """Read `source` (the log, or its intact head) for the log at `path`; `cut` is (offset, bytes) left unread."""
    from pymavlink import DFReader

    wanted = sorted(set(types))
    rows: dict[str, list[dict[str, Any]]] = {}
    parameters: dict[str, float] = {}
    damage = (
        f"damaged FMT record at byte {cut[0]}: read up to it, {cut[1]} bytes after it not read"
        if cut
        else None
    )
    # DFReader prints progress and damage notes; the report is ours to make.
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        try:
            log = DFReader.DFReader_binary(str(source), zero_time_base=True)
        except Exception as exc:  # DFReader raises bare Exception, struct.error, IndexError… on bad bytes
            raise _DFReaderFailure(f"{type(exc).__name__}: {exc}") from None
        read = 0
        while True:
            try:
                message = log.recv_match(type=[*wanted, "PARM"])
            except Exception as exc:  # as above: whatever DFReader trips on, the rest is the damaged tail
                damage = (
                    f"stopped at byte {log.offset} ({type(exc).__name__}: {exc}): read {read} records, "
                    f"{log.data_len - log.offset} bytes after it not read"
                )
                break
            if message is None:
                break
            read += 1
            name = message.get_type()
            if name == "PARM":
                parameters[str(message.Name)] = float(message.Value)
            else:
                rows.setdefault(name, []).append(message.to_dict())
    counts = {log.id_to_name[i]: int(c) for i, c in enumerate(log.counts) if c and i in log.id_to_name}
    if not counts:
        raise LogFormatError(path, "not a DataFlash log: no record found", offset=0)
    tables = {
        name: {col: np.array([r.get(col) for r in found]) for col in found[0] if col != "mavpackettype"}
        for name, found in rows.items()
    }
    return DataflashLog(path=path, counts=counts, tables=tables, parameters=parameters, damage=damage)


def _first_bad_fmt(data: bytes) -> int | None:
    """The offset of the first FMT record whose format string DFReader cannot read, or None."""
    from pymavlink.DFReader import FORMAT_TO_STRUCT

    fmt = HEAD + bytes([FMT_ID])
    at = data.find(fmt)
    while at >= 0:
        # FMT body: type (B), length (B), name (4s), format (16s), columns (64s).
        chars = data[at + 9 : at + 25].rstrip(b"\x00").decode("latin-1")
        if len(data) >= at + 89 and any(c not in FORMAT_TO_STRUCT for c in chars):
            return at
        at = data.find(fmt, at + 1)
    return None


def gps_to_unix_ns(week: np.ndarray, ms_of_week: np.ndarray) -> np.ndarray:
    """UTC ns since the Unix epoch of GPS (week, ms of week), leap seconds removed."""
    gps_s = np.asarray(week, np.int64) * _WEEK_S + np.asarray(ms_of_week, np.int64) // 1000
    leap = np.full(gps_s.shape, 15, np.int64)  # GPS − UTC was 15 s from 2009 to mid-2012
    for start, seconds in _LEAP_SECONDS:
        leap[gps_s >= start] = seconds
    ns = (np.asarray(week, np.int64) * _WEEK_S + _GPS_EPOCH_S - leap) * 1_000_000_000
    return ns + np.asarray(ms_of_week, np.int64) * 1_000_000


def boot_to_utc_ns(gps: Mapping[str, np.ndarray] | None) -> int | None:
    """The UTC time (ns) of boot from GPS records with a 3D fix and a week number, or None."""
    if gps is None or "GWk" not in gps or "GMS" not in gps:
        return None
    good = (gps["Status"].astype(np.int64) >= 3) & (gps["GWk"].astype(np.int64) > 0)
    if not good.any():
        return None
    utc = gps_to_unix_ns(gps["GWk"][good], gps["GMS"][good])
    return int(np.median(utc - gps["TimeUS"][good].astype(np.int64) * 1000))


@dataclass(frozen=True)
class Format:
    """One message type of a log to write: id, name (≤ 4 chars), DataFlash format string, column names."""

    type_id: int
    name: str
    format: str
    columns: tuple[str, ...]

    @property
    def struct(self) -> struct.Struct:
        """The little-endian struct of the record body."""
        try:
            return struct.Struct("<" + "".join(_STRUCT[c] for c in self.format))
        except KeyError as exc:
            raise ConfigError(
                f"DataFlash format {self.format!r} of {self.name}: unknown type {exc}"
            ) from None


def encode_dataflash(formats: Sequence[Format], records: Iterable[tuple[str, Mapping[str, Any]]]) -> bytes:
    """Return the bytes of a DataFlash log: the FMT records, then `records` ((name, values) in order).

    Values are in the units DFReader gives back (degrees for `L`, the unscaled value for `c`/`e`).
    """
    out = bytearray()
    fmt = Format(FMT_ID, "FMT", "BBnNZ", ("Type", "Length", "Name", "Format", "Columns"))
    by_name = {f.name: f for f in formats}
    for f in (fmt, *formats):
        described = (
            f.type_id,
            3 + f.struct.size,
            f.name.encode(),
            f.format.encode(),
            ",".join(f.columns).encode(),
        )
        out += HEAD + bytes([FMT_ID]) + fmt.struct.pack(*described)
    for name, values in records:
        f = by_name[name]
        packed: list[Any] = []
        for code, column in zip(f.format, f.columns, strict=True):
            value = values.get(column, 0)
            if code in _SCALE:
                value = round(float(value) * _SCALE[code])
            elif code in "nNZ":
                value = str(value).encode()
            packed.append(value)
        out += HEAD + bytes([f.type_id]) + f.struct.pack(*packed)
    return bytes(out)


def write_dataflash(
    path: Path, formats: Sequence[Format], records: Iterable[tuple[str, Mapping[str, Any]]]
) -> None:
    """Write a DataFlash log (see `encode_dataflash`) to `path` atomically."""
    write_bytes(path, encode_dataflash(formats, records))
