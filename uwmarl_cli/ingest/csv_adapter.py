"""Survey CSVs: one row per reading with time, lat, lon, (depth) and the variable, columns mapped by name.

Columns are found by common names (`time`/`timestamp`/`time_utc`, `lat`/`latitude`/`lat_deg`,
`lon`/`lng`/`longitude`/`lon_deg`, `depth`/`depth_m`, `vehicle`) or mapped by the user
(`--csv-column time=GPS Time`, or `[csv]` in campaign.toml); a variable's source is its
column (`--variable do_mg_l=DO (mg/L)`); the water temperature's default is `temperature_c`,
`temperature`, `temp_c`, `water_temp_c` or `temp`. Time is ISO 8601 (UTC when no zone is
given) or a number of seconds, ms, µs or ns since the Unix epoch (told apart by size).
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NoReturn

import numpy as np
import pandas as pd

from uwmarl_cli.errors import ConfigError, InputError, reading
from uwmarl_cli.ingest.options import UTC_RANGE_S, IngestOptions
from uwmarl_cli.ingest.registry import FileResult, read_head
from uwmarl_cli.ingest.samples import constant_strings, equal_rows, selected
from uwmarl_cli.ingest.streams import DEPTH_COLUMNS, ENERGY_COLUMNS, Streams, empty_frame

CSV_KEYS = ("time", "date", "lat", "lon", "depth", "vehicle")
_DEFAULT_NAMES = {
    "time": ("time_utc", "timestamp", "time", "datetime", "time_ns", "time_s"),
    "date": ("date",),  # with a time-of-day column: the two together are the time
    "lat": ("lat_deg", "latitude", "lat"),
    "lon": ("lon_deg", "longitude", "lon", "lng", "long"),
    "depth": ("depth_m", "depth"),
    "vehicle": ("vehicle",),
}
_TEMPERATURE_NAMES = ("temperature_c", "temperature", "temp_c", "water_temp_c", "temp")
_DELIMITERS = ",;\t"
#: Lines of the file's head whose field counts choose the delimiter.
_SNIFF_LINES = 20
#: Bytes of CSV parsed at a time: big enough to be fast, small enough that memory holds the data kept
#: (pyarrow's streaming reader reads up to 32 blocks ahead).
_BLOCK_BYTES = 2 << 20
#: Bytes of a `_Column` segment: glibc serves an allocation this big by mmap, whatever its threshold.
_SEGMENT_BYTES = 32 << 20
#: A survey header names a time, a latitude and a longitude, in some words.
_SNIFF_WORDS = (("time", "date", "stamp"), ("lat",), ("lon", "lng"))


def _find(header: list[str], names: tuple[str, ...]) -> str | None:
    lowered = {h.strip().lower(): h for h in header}
    return next((lowered[n] for n in names if n in lowered), None)


def _to_utc_ns(
    values: pd.Series, path: Path, line0: int = 2, time_format: str | None = None, timezone: str = "UTC"
) -> tuple[np.ndarray, np.ndarray]:
    """Times as UTC ns and a mask of the rows that have one (a blank cell is no time, not an error).

    Text times follow `time_format` (strftime form) or ISO 8601; those without a zone are in
    `timezone`. Epoch numbers are UTC by definition.

    Raises:
        InputError: a time is neither in the format nor a number, or lies outside 1970–2100;
            names the file and the line (`values` starts at line `line0`).
    """
    present = (values.notna() & (values.str.strip() != "")).to_numpy()
    text = values.where(present)
    numeric = pd.to_numeric(text, errors="coerce")
    first, last = UTC_RANGE_S
    if time_format is None and present.any() and np.array_equal(numeric.notna().to_numpy(), present):
        x = numeric.to_numpy(np.float64)
        # Epoch numbers are told apart by size: s ~1e9, ms ~1e12, µs ~1e15, ns ~1e18 in this century.
        magnitude = np.median(np.abs(x[present]))
        scale = 1e9 if magnitude < 1e11 else 1e6 if magnitude < 1e14 else 1e3 if magnitude < 1e17 else 1.0
        seconds = np.where(present, x * scale / 1e9, first)
        _refuse_outside(values, present & ~((seconds >= first) & (seconds < last)), path, line0)
        return np.where(present, np.round(np.nan_to_num(x) * scale), 0).astype(np.int64), present
    numbers = numeric.notna().to_numpy()
    if time_format is None and numbers.sum() * 2 > present.sum():
        odd = int(np.flatnonzero(present & ~numbers)[0])
        raise InputError(
            path,
            f"line {odd + line0}: time {values.iloc[odd]!r} is not a number since the Unix epoch as the others are",
        )
    stamps = _text_times(text, time_format, timezone)
    parsed = stamps.notna().to_numpy()
    bad = np.flatnonzero(present & ~parsed)
    if len(bad):
        expected = (
            f"in `csv_time_format` {time_format!r}"
            if time_format
            else "ISO 8601 nor a number since the Unix epoch"
        )
        raise InputError(
            path,
            f"line {int(bad[0]) + line0}: time {values.iloc[bad[0]]!r} is "
            + (f"not {expected}" if time_format else f"neither {expected}")
            + (f" (or does not exist in {timezone})" if timezone != "UTC" else ""),
        )
    earliest, latest = (pd.Timestamp(t, unit="s", tz="UTC") for t in UTC_RANGE_S)
    _refuse_outside(values, parsed & ~((stamps >= earliest) & (stamps < latest)).to_numpy(), path, line0)
    ns = stamps.dt.as_unit("ns").astype("int64").to_numpy(np.int64)
    return np.where(parsed, ns, 0), parsed


def _text_times(text: pd.Series, time_format: str | None, timezone: str) -> pd.Series:
    """Parse text times to UTC; a time without a zone is in `timezone` (one a clock change skips or repeats: none)."""
    try:
        stamps = pd.to_datetime(text, format=time_format or "ISO8601", errors="coerce")
    except (ValueError, TypeError):
        try:  # times with different UTC offsets: each is placed by its own
            stamps = pd.to_datetime(text, utc=True, format=time_format or "ISO8601", errors="coerce")
        except (ValueError, TypeError):
            return pd.Series(pd.NaT, index=text.index, dtype="datetime64[ns, UTC]")
    if not isinstance(stamps.dtype, pd.DatetimeTZDtype):
        stamps = stamps.dt.tz_localize(timezone, ambiguous="NaT", nonexistent="NaT")
    return stamps.dt.tz_convert("UTC")


def _refuse_outside(values: pd.Series, outside: np.ndarray, path: Path, line0: int) -> None:
    if outside.any():
        line = int(np.flatnonzero(outside)[0])
        raise InputError(
            path,
            f"line {line + line0}: time {values.iloc[line]!r} lies outside 1970–2100 UTC: a damaged clock "
            "or a wrong unit",
        )


def _header(path: Path, given: str | None) -> tuple[str, list[str]]:
    """The delimiter and the header's names.

    The delimiter is the one given, else the one of `,;\\t` that splits the first lines into the
    same number of fields (the most fields wins a tie), else the most frequent on the first line:
    a tab-separated export whose names hold `;` (`LATITUDE;DEG`) is read by its tabs.
    """
    lines = read_head(path).decode("utf-8", "replace").lstrip("\ufeff").splitlines()
    complete = lines[:-1] if len(lines) > 1 else lines  # the head may end inside a line
    sample = [line for line in complete[:_SNIFF_LINES] if line.strip()]
    first = sample[0] if sample else ""
    if given is not None:
        delimiter = given
    else:
        widths = {d: {len(next(csv.reader([line], delimiter=d))) for line in sample} for d in _DELIMITERS}
        steady = [d for d in _DELIMITERS if len(widths[d]) == 1 and widths[d] != {1}]
        if steady:
            delimiter = max(steady, key=lambda d: next(iter(widths[d])))
        else:
            delimiter = max(_DELIMITERS, key=first.count)
    return delimiter, next(csv.reader([first], delimiter=delimiter), [])


def _batches(
    path: Path, delimiter: str, header: list[str], short: list[int]
) -> Iterator[tuple[int, pd.DataFrame]]:
    """The CSV as string columns, a block at a time (so memory holds one block, not the file), with each
    block's first line number. A row with fewer fields than the header is skipped and its line put in
    `short`; one with more is an `InputError` naming its line.
    """
    import pyarrow as pa
    import pyarrow.csv as pacsv

    def handle(row: Any) -> str:
        if row.actual_columns < row.expected_columns:
            short.append(row.number or 0)
            return "skip"
        return "error"

    convert = pacsv.ConvertOptions(column_types=dict.fromkeys(header, pa.string()), strings_can_be_null=True)
    parse = pacsv.ParseOptions(delimiter=delimiter, invalid_row_handler=handle)
    rows = 0
    for encoding in ("utf8", "latin1"):  # a file that is not UTF-8 at all is read byte for byte
        try:
            # An open file, not the path: pyarrow cannot take a name that is not UTF-8.
            with reading(path), path.open("rb") as fh:
                options = pacsv.ReadOptions(block_size=_BLOCK_BYTES, encoding=encoding, use_threads=False)
                for batch in pacsv.open_csv(fh, options, parse, convert):
                    frame = batch.to_pandas()
                    # Rows skipped before this block's rows shift their line numbers.
                    yield 2 + rows + sum(1 for n in short if n <= 2 + rows), frame
                    rows += len(frame)
            return
        except pa.ArrowInvalid as exc:
            if "UTF8" not in str(exc):
                _refuse_wide_row(path, delimiter, exc)
            if rows:
                raise InputError(path, f"not UTF-8 text after line {rows + 1}") from None
    raise InputError(path, "not readable as UTF-8 or Latin-1 text")


def _refuse_wide_row(path: Path, delimiter: str, exc: Exception) -> NoReturn:
    """Find the first row with more fields than the header, for an error that names its line."""
    with path.open(encoding="utf-8-sig", errors="replace", newline="") as fh:
        lines = csv.reader(fh, delimiter=delimiter)
        width = len(next(lines, []))
        for number, row in enumerate(lines, start=2):
            if len(row) > width:
                raise InputError(
                    path, f"line {number}: {len(row)} fields where the header has {width}"
                ) from None
    raise InputError(path, f"not a readable CSV ({exc})") from None


class CsvAdapter:
    """Text tables with a header row, as survey tools and spreadsheets export them."""

    name = "csv"

    def sniff(self, path: Path, head: bytes) -> bool:
        """Text whose first line is a header of ≥ 3 names split by `,`, `;` or a tab, naming a time, lat and lon.

        The names need only look the part (`GPS Time`, `Latitude N`): tables of other tools
        (a learning curve, a parameter sweep) are not survey data and are left alone.
        """
        if b"\x00" in head:
            return False
        try:
            first = head.decode("utf-8").lstrip("\ufeff").splitlines()[0]
        except (UnicodeDecodeError, IndexError):
            return False
        for delimiter in _DELIMITERS:
            fields = [f.strip() for f in next(csv.reader([first], delimiter=delimiter))]
            if len(fields) >= 3 and all(f and not _is_number(f) for f in fields):
                lowered = [f.lower() for f in fields]
                return all(any(w in f for f in lowered for w in words) for words in _SNIFF_WORDS)
        return False

    def read(self, path: Path, options: IngestOptions) -> FileResult:
        """Read the mapped columns; rows without a position or a time are dropped and counted."""
        delimiter, header = _header(path, options.csv_delimiter)
        mapped = dict(options.csv_columns)
        unknown = set(mapped) - set(CSV_KEYS)
        if unknown:
            raise ConfigError(f"csv column key(s) {sorted(unknown)}: expected {', '.join(CSV_KEYS)}")
        columns: dict[str, str | None] = {}
        for key in CSV_KEYS:
            given = mapped.get(key)
            if given is not None and given not in header:
                raise ConfigError(
                    f"{path}: csv column {key}={given!r} is not in the header ({', '.join(header)})"
                )
            columns[key] = given if given is not None else _find(header, _DEFAULT_NAMES[key])
        variables: dict[str, str | None] = {}
        for v in options.variables:
            source = v.source if v.source is not None else _find(header, _TEMPERATURE_NAMES)
            variables[v.column] = source if source in header else None
        columns["time"] = columns["time"] or columns["date"]  # a date column alone holds the whole time
        missing = [k for k in ("time", "lat", "lon") if columns[k] is None]
        missing += [
            f"{c} (column {v.source!r})" if v.source else c
            for c, v in zip(variables, options.variables, strict=True)
            if variables[c] is None
        ]
        if missing:
            problem = (
                f"no column for {', '.join(missing)}; the header has {', '.join(header)}; "
                "map them with `csv_columns` KEY=NAME (time, date, lat, lon, depth, vehicle) and `variables` COLUMN=NAME"
            )
            rows = sum(len(frame) for _, frame in _batches(path, delimiter, header, []))
            return FileResult(
                path=path, format=self.name, streams=(), report={"rows": rows}, problems=(problem,)
            )
        sources = [columns["lat"], columns["lon"], columns["depth"], *variables.values()]
        parts = {k: _Column(dtype) for k, dtype in (("t", np.int64), ("timed", np.bool_), ("who", np.int64))}
        numeric = [_Column(np.float64) for _ in sources]
        names: dict[str, int] = {}
        present = dict.fromkeys(header, 0)
        short: list[int] = []
        for line0, frame in _batches(path, delimiter, header, short):
            times = frame[columns["time"]]
            if columns["date"] is not None and columns["date"] != columns["time"]:
                times = frame[columns["date"]].str.strip() + " " + times.str.strip()
            t, timed = _to_utc_ns(times, path, line0, options.csv_time_format, options.csv_timezone)
            parts["t"].append(t)
            parts["timed"].append(timed)
            for column, c in zip(numeric, sources, strict=True):
                column.append(
                    pd.to_numeric(frame[c], errors="coerce").to_numpy(np.float64)
                    if c is not None
                    else np.full(len(frame), np.nan)
                )
            who = (
                frame[columns["vehicle"]].fillna("csv")
                if columns["vehicle"]
                else pd.Series("csv", frame.index)
            )
            for name in who.unique():
                names.setdefault(str(name), len(names))
            parts["who"].append(who.map(names).to_numpy(np.int64))
            for c in header:
                present[c] += int(frame[c].notna().sum())
        t, timed, who_code = (parts[k].finish() for k in ("t", "timed", "who"))
        lat, lon, depth, *values = (column.finish() for column in numeric)
        row_count = len(t) + len(short)
        # A row written twice is one reading: the same vehicle, time, position, depth and values.
        content = pd.DataFrame(
            {
                **{str(i): c for i, c in enumerate([lat, lon, depth, *values])},
                "t": t,
                "timed": timed,
                "who": who_code,
            },
            copy=False,
        )
        equal, group = equal_rows(content)
        del content
        repeated = np.zeros(len(t), np.bool_)
        repeated[equal] = pd.Series(equal).groupby(group).transform("min").to_numpy() != equal
        timed &= ~repeated
        placed = np.isfinite(lat) & np.isfinite(lon) & ((lat != 0) | (lon != 0))
        valued = np.zeros(len(t), np.bool_)
        for value_column in values:
            valued |= np.isfinite(value_column)
        dropped = {
            "rows_without_time": int((~timed & ~repeated).sum()),
            "rows_without_position": int((timed & ~placed).sum()),
            "rows_without_value": int((timed & placed & ~valued).sum()),
        }
        lacking = [f"{n} without a {k.rpartition('_')[2]}" for k, n in dropped.items() if n]
        dropped["rows_repeated"] = int(repeated.sum())
        lacking += [f"{dropped['rows_repeated']} repeating an earlier row exactly"] if repeated.any() else []
        dropped["rows_short"] = len(short)
        lacking += (
            [f"{len(short)} with fewer fields than the header (first: line {short[0]})"] if short else []
        )
        warnings = [f"rows dropped: {', '.join(lacking)}"] if lacking else []
        label = {code: name for name, code in names.items()}
        streams = []
        for name in sorted({label[int(c)] for c in np.unique(who_code[timed])}):
            rows = (who_code == names[name]) & timed
            good = rows & placed
            read = good & valued  # a row stands for itself: no neighbour lends it a position
            n = int(good.sum())
            depths = empty_frame(DEPTH_COLUMNS)
            if columns["depth"]:
                keep = rows & np.isfinite(depth)
                depths = pd.DataFrame(
                    {
                        "time_ns": selected(t, keep),
                        "depth_m": selected(depth, keep),
                        "depth_source": constant_strings("csv", int(keep.sum())),
                    },
                    copy=False,
                )
            streams.append(
                Streams(
                    vehicle=f"{name}@{path.name}",
                    source_file=path.name,
                    positions=pd.DataFrame(
                        {
                            "time_ns": selected(t, good),
                            "lat_deg": selected(lat, good),
                            "lon_deg": selected(lon, good),
                            "position_source": constant_strings("csv", n),
                            "position_rank": np.zeros(n, np.int64),
                        },
                        copy=False,
                    ),
                    variables=pd.DataFrame(
                        {
                            "time_ns": selected(t, read),
                            **{c: selected(v, read) for c, v in zip(variables, values, strict=True)},
                        },
                        copy=False,
                    ),
                    depths=depths,
                    energy=empty_frame(ENERGY_COLUMNS),
                )
            )
        usable = timed & placed
        return FileResult(
            path=path,
            format=self.name,
            streams=tuple(s for s in streams if len(s.positions) and len(s.variables)),
            report={"rows": row_count, **dropped, "warnings": warnings},
            contents=present,
            problems=() if usable.any() else ("no row has a time and a position (lat/lon empty or 0,0)",),
            span_ns=(int(t[timed].min()), int(t[timed].max())) if timed.any() else None,
        )


def write_survey_csv(path: Path, samples: pd.DataFrame, variables: list[str]) -> None:
    """Write samples as a survey CSV this adapter reads back: ISO 8601 UTC times (ns), lat, lon, depth."""
    from uwmarl_cli._atomic import write_text

    stamps = np.datetime_as_string(samples["time_ns"].to_numpy(np.int64).astype("datetime64[ns]"), unit="ns")
    out = pd.DataFrame(
        {
            "time_utc": np.char.add(stamps.astype(str), "Z"),
            "lat_deg": samples["lat_deg"].map(repr),
            "lon_deg": samples["lon_deg"].map(repr),
            "depth_m": samples["depth_m"].map(repr),
            **{v: samples[v].map(repr) for v in variables},
        }
    )
    write_text(path, out.to_csv(index=False, lineterminator="\n"))


class _Column:
    """A column filled a block at a time into segments of `_SEGMENT_BYTES`.

    Each segment is a memory map of its own, not heap memory between the blocks' scratch
    arrays, which would keep the heap from shrinking once those are freed.
    """

    def __init__(self, dtype: type) -> None:
        self.dtype = np.dtype(dtype)
        self.rows = _SEGMENT_BYTES // self.dtype.itemsize
        self.segments: list[np.ndarray] = []
        self.filled = self.rows  # rows used in the last segment

    def append(self, values: np.ndarray) -> None:
        """Add `values` after those appended before."""
        done = 0
        while done < len(values):
            if self.filled == self.rows:
                self.segments.append(np.empty(self.rows, self.dtype))
                self.filled = 0
            n = min(len(values) - done, self.rows - self.filled)
            self.segments[-1][self.filled : self.filled + n] = values[done : done + n]
            self.filled += n
            done += n

    def finish(self) -> np.ndarray:
        """Every value appended, as one array; the column is emptied."""
        if not self.segments:
            return np.zeros(0, self.dtype)
        last = self.segments.pop()[: self.filled]
        if not self.segments:
            return last  # the rest of its segment is never written, so it takes no memory
        whole = np.concatenate([*self.segments, last])
        self.segments.clear()
        return whole


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


ADAPTER = CsvAdapter()
