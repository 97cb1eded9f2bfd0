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
import io
from pathlib import Path

import numpy as np
import pandas as pd

from uwmarl_cli.errors import ConfigError, InputError
from uwmarl_cli.ingest.options import UTC_RANGE_S, IngestOptions
from uwmarl_cli.ingest.registry import FileResult
from uwmarl_cli.ingest.streams import DEPTH_COLUMNS, ENERGY_COLUMNS, Streams, empty_frame

CSV_KEYS = ("time", "lat", "lon", "depth", "vehicle")
_DEFAULT_NAMES = {
    "time": ("time_utc", "timestamp", "time", "datetime", "time_ns", "time_s"),
    "lat": ("lat_deg", "latitude", "lat"),
    "lon": ("lon_deg", "longitude", "lon", "lng", "long"),
    "depth": ("depth_m", "depth"),
    "vehicle": ("vehicle",),
}
_TEMPERATURE_NAMES = ("temperature_c", "temperature", "temp_c", "water_temp_c", "temp")
_DELIMITERS = ",;\t"
#: A survey header names a time, a latitude and a longitude, in some words.
_SNIFF_WORDS = (("time", "date", "stamp"), ("lat",), ("lon", "lng"))


def _find(header: list[str], names: tuple[str, ...]) -> str | None:
    lowered = {h.strip().lower(): h for h in header}
    return next((lowered[n] for n in names if n in lowered), None)


def _to_utc_ns(values: pd.Series, path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Times as UTC ns and a mask of the rows that have one (a blank cell is no time, not an error).

    Raises:
        InputError: a time is neither ISO 8601 nor a number, or lies outside 1970–2100; names the
            file and the line.
    """
    present = (values.notna() & (values.str.strip() != "")).to_numpy()
    text = values.where(present)
    numeric = pd.to_numeric(text, errors="coerce")
    first, last = UTC_RANGE_S
    if present.any() and np.array_equal(numeric.notna().to_numpy(), present):
        x = numeric.to_numpy(np.float64)
        # Epoch numbers are told apart by size: s ~1e9, ms ~1e12, µs ~1e15, ns ~1e18 in this century.
        magnitude = np.median(np.abs(x[present]))
        scale = 1e9 if magnitude < 1e11 else 1e6 if magnitude < 1e14 else 1e3 if magnitude < 1e17 else 1.0
        seconds = np.where(present, x * scale / 1e9, first)
        _refuse_outside(values, present & ~((seconds >= first) & (seconds < last)), path)
        return np.where(present, np.round(np.nan_to_num(x) * scale), 0).astype(np.int64), present
    numbers = numeric.notna().to_numpy()
    if numbers.sum() * 2 > present.sum():
        odd = int(np.flatnonzero(present & ~numbers)[0])
        raise InputError(
            path,
            f"line {odd + 2}: time {values.iloc[odd]!r} is not a number since the Unix epoch as the others are",
        )
    try:
        stamps = pd.to_datetime(text, utc=True, format="ISO8601", errors="coerce")
    except (ValueError, TypeError):
        stamps = pd.Series(pd.NaT, index=values.index, dtype="datetime64[ns, UTC]")
    parsed = stamps.notna().to_numpy()
    bad = np.flatnonzero(present & ~parsed)
    if len(bad):
        raise InputError(
            path,
            f"line {int(bad[0]) + 2}: time {values.iloc[bad[0]]!r} is neither ISO 8601 "
            "nor a number since the Unix epoch",
        )
    earliest, latest = (pd.Timestamp(t, unit="s", tz="UTC") for t in UTC_RANGE_S)
    _refuse_outside(values, parsed & ~((stamps >= earliest) & (stamps < latest)).to_numpy(), path)
    ns = stamps.dt.as_unit("ns").astype("int64").to_numpy(np.int64)
    return np.where(parsed, ns, 0), parsed


def _refuse_outside(values: pd.Series, outside: np.ndarray, path: Path) -> None:
    if outside.any():
        line = int(np.flatnonzero(outside)[0])
        raise InputError(
            path,
            f"line {line + 2}: time {values.iloc[line]!r} lies outside 1970–2100 UTC: a damaged clock "
            "or a wrong unit",
        )


def _read_table(path: Path, text: str, delimiter: str) -> pd.DataFrame:
    """The CSV as strings; a row with more fields than the header is an `InputError` naming its line."""
    try:
        return pd.read_csv(io.StringIO(text), sep=delimiter, dtype=str, keep_default_na=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        lines = csv.reader(io.StringIO(text), delimiter=delimiter)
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
        text = path.read_text(encoding="utf-8-sig", errors="replace")
        first = text.splitlines()[0] if text else ""
        delimiter = max(_DELIMITERS, key=first.count)
        table = _read_table(path, text, delimiter)
        repeated = table.duplicated(keep="first").to_numpy()
        row_count = len(table)
        table = table[~repeated].reset_index(drop=True)  # a row written twice is one reading
        header = list(table.columns)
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
        missing = [k for k in ("time", "lat", "lon") if columns[k] is None]
        missing += [
            f"{c} (column {v.source!r})" if v.source else c
            for c, v in zip(variables, options.variables, strict=True)
            if variables[c] is None
        ]
        if missing:
            problem = (
                f"no column for {', '.join(missing)}; the header has {', '.join(header)}; "
                "map them with --csv-column KEY=NAME (time, lat, lon, depth, vehicle) and --variable COLUMN=NAME"
            )
            return FileResult(
                path=path, format=self.name, streams=(), report={"rows": row_count}, problems=(problem,)
            )
        t, timed = _to_utc_ns(table[columns["time"]], path)
        lat = pd.to_numeric(table[columns["lat"]], errors="coerce").to_numpy(np.float64)
        lon = pd.to_numeric(table[columns["lon"]], errors="coerce").to_numpy(np.float64)
        placed = np.isfinite(lat) & np.isfinite(lon) & ((lat != 0) | (lon != 0))
        values = np.column_stack(
            [
                pd.to_numeric(table[source], errors="coerce").to_numpy(np.float64)
                for source in variables.values()
            ]
        )
        valued = np.isfinite(values).any(axis=1)
        dropped = {
            "rows_without_time": int((~timed).sum()),
            "rows_without_position": int((timed & ~placed).sum()),
            "rows_without_value": int((timed & placed & ~valued).sum()),
        }
        lacking = [f"{n} without a {k.rpartition('_')[2]}" for k, n in dropped.items() if n]
        dropped["rows_repeated"] = int(repeated.sum())
        lacking += [f"{dropped['rows_repeated']} repeating an earlier row exactly"] if repeated.any() else []
        warnings = [f"rows dropped: {', '.join(lacking)}"] if lacking else []
        who = (
            table[columns["vehicle"]].fillna("csv").astype(str).to_numpy()
            if columns["vehicle"]
            else np.full(len(table), "csv")
        )
        streams = []
        for name in sorted(set(who[timed])):
            rows = (who == name) & timed
            good = rows & placed
            read = good & valued  # a row stands for itself: no neighbour lends it a position
            frame = {"time_ns": t[read]}
            for i, column in enumerate(variables):
                frame[column] = values[read, i]
            n = int(good.sum())
            depths = empty_frame(DEPTH_COLUMNS)
            if columns["depth"]:
                depth = pd.to_numeric(table[columns["depth"]], errors="coerce").to_numpy(np.float64)
                keep = rows & np.isfinite(depth)
                depths = pd.DataFrame(
                    {
                        "time_ns": t[keep],
                        "depth_m": depth[keep],
                        "depth_source": pd.array(["csv"] * int(keep.sum()), dtype="string"),
                    }
                )
            streams.append(
                Streams(
                    vehicle=f"{name}@{path.name}",
                    source_file=path.name,
                    positions=pd.DataFrame(
                        {
                            "time_ns": t[good],
                            "lat_deg": lat[good],
                            "lon_deg": lon[good],
                            "position_source": pd.array(["csv"] * n, dtype="string"),
                            "position_rank": np.zeros(n, np.int64),
                        }
                    ),
                    variables=pd.DataFrame(frame),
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
            contents={c: int(table[c].notna().sum()) for c in header},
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


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


ADAPTER = CsvAdapter()
