"""The samples table (the contract between ingest and every later stage) and the time join."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd

from uwmarl_cli.ingest.streams import Streams

if TYPE_CHECKING:
    from uwmarl_cli.ingest.options import IngestOptions

#: Fixed leading columns of `samples.parquet`; one float64 column per variable follows, then
#: per variable its uint8 `<variable>_qc` QARTOD flag (`uwmarl_cli.ingest.qc`).
SCHEMA: dict[str, str] = {
    "time_ns": "int64",
    "vehicle": "string",
    "source_file": "string",
    "lat_deg": "float64",
    "lon_deg": "float64",
    "depth_m": "float64",
    "position_source": "string",
    "depth_source": "string",
    "position_dt_ns": "int64",
}
#: Rows of the one buffer a constant string column repeats: its memory, however long the column.
_SHARED_ROWS = 1 << 16
#: Rows joined (or hashed) at a time.
_JOIN_ROWS = 1 << 20


@dataclass(frozen=True)
class JoinCounts:
    """How many variable readings became samples, and why the others did not."""

    readings: int
    samples: int
    no_position: int
    no_depth: int


def qc_column(variable: str) -> str:
    """The column of a variable's QARTOD flags."""
    return f"{variable}_qc"


def empty_samples(variables: list[str]) -> pd.DataFrame:
    """Return an empty samples table with the schema's dtypes (without the flag columns QC adds)."""
    frame = pd.DataFrame({c: pd.Series(dtype=t) for c, t in SCHEMA.items()})
    for v in variables:
        frame[v] = pd.Series(dtype="float64")
    return frame


def check_schema(samples: pd.DataFrame, variables: list[str]) -> None:
    """Raise `ValueError` when a samples table does not follow the schema (a bug, not a user error)."""
    expected = {
        **SCHEMA,
        **dict.fromkeys(variables, "float64"),
        **dict.fromkeys((qc_column(v) for v in variables), "uint8"),
    }
    actual = {c: str(t) for c, t in samples.dtypes.items()}
    if list(actual) != list(expected) or any(not _same_dtype(actual[c], t) for c, t in expected.items()):
        raise ValueError(f"samples table does not follow the schema: {actual} != {expected}")


def constant_strings(value: str, n: int) -> pd.api.extensions.ExtensionArray:
    """A string column holding `value` n times whose chunks all view one buffer of at most `_SHARED_ROWS` values."""
    import pyarrow as pa

    block = pa.array(np.full(min(n, _SHARED_ROWS), value, dtype=object), pa.large_string())
    whole, rest = divmod(n, _SHARED_ROWS)
    chunks = [block] * whole + ([block.slice(0, rest)] if rest or not whole else [])
    return pd.array(pa.chunked_array(chunks, pa.large_string()), dtype="string")


def coded_strings(codes: np.ndarray, names: Sequence[str]) -> pd.api.extensions.ExtensionArray:
    """The string column of `codes` into `names` (−1 is missing); one name throughout is a `constant_strings`."""
    import pyarrow as pa

    if len(codes) and codes[0] >= 0 and bool((codes == codes[0]).all()):
        return constant_strings(names[int(codes[0])], len(codes))
    indices = pa.array(codes, mask=codes < 0)
    decoded = pa.DictionaryArray.from_arrays(
        indices, pa.array(list(names), pa.large_string())
    ).dictionary_decode()
    return pd.array(decoded, dtype="string")


def equal_rows(frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """The rows of `frame` equal to another row (NaN equals NaN): their positions, and a group id per row.

    Rows are hashed first and only those whose hashes repeat are compared exactly, so memory
    stays at a few bytes per row when (as usual) nothing repeats.
    """
    hashes = np.empty(len(frame), np.uint64)
    for start in range(0, len(frame), _JOIN_ROWS):  # a row's hash is its own: a block at a time
        rows = slice(start, start + _JOIN_ROWS)
        hashes[rows] = pd.util.hash_pandas_object(frame.iloc[rows], index=False).to_numpy()
    ordered = np.sort(hashes)
    repeated = np.unique(ordered[1:][ordered[1:] == ordered[:-1]])
    del ordered
    if not len(repeated):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    at = np.minimum(np.searchsorted(repeated, hashes), len(repeated) - 1)
    candidates = np.flatnonzero(repeated[at] == hashes)
    del at, hashes
    sub = frame.iloc[candidates]
    group = sub.groupby(list(sub.columns), sort=False, dropna=False).ngroup().to_numpy()
    real = np.bincount(group)[group] > 1
    return candidates[real], group[real]


def vehicle_runs(samples: pd.DataFrame) -> list[tuple[str, int, int]]:
    """Each run of consecutive rows of one vehicle: (vehicle, first row, row after the last); in a sorted table, one per vehicle."""
    names: list[str] = []
    codes = string_codes(samples["vehicle"], names)
    bounds = [0, *(np.flatnonzero(codes[1:] != codes[:-1]) + 1).tolist(), len(samples)]
    return [(names[codes[a]], a, b) for a, b in itertools.pairwise(bounds) if b > a]


def sort_samples(samples: pd.DataFrame) -> pd.DataFrame:
    """Samples in order of vehicle, then time (stable); a table already in that order is returned as it is."""
    codes, _ = sorted_codes(samples["vehicle"])
    t = samples["time_ns"].to_numpy(np.int64)
    for start in range(0, len(samples) - 1, _JOIN_ROWS):
        rows = slice(start, start + _JOIN_ROWS + 1)  # each block overlaps the next by one row
        c, tt = codes[rows], t[rows]
        if not bool(((c[1:] > c[:-1]) | ((c[1:] == c[:-1]) & (tt[1:] >= tt[:-1]))).all()):
            return samples.take(np.lexsort((t, codes))).reset_index(drop=True)
    return samples


def string_codes(strings: pd.Series, names: list[str]) -> np.ndarray:
    """Each string's index in `names` (int32, −1 for a missing one), adding the names not there yet.

    Coded a block at a time, so that the scratch of a long column stays small.
    """
    index = {name: i for i, name in enumerate(names)}
    out = np.empty(len(strings), np.int32)
    for start in range(0, len(strings), _JOIN_ROWS):
        rows = slice(start, start + _JOIN_ROWS)
        codes, found = pd.factorize(strings.iloc[rows])
        lookup = np.array([index.setdefault(str(name), len(index)) for name in found] + [-1], np.int32)
        out[rows] = lookup[codes]
    names[:] = list(index)
    return out


def sorted_codes(strings: pd.Series) -> tuple[np.ndarray, list[str]]:
    """Each string's index (int32, −1 for a missing one) into the distinct strings sorted, and those strings."""
    names: list[str] = []
    codes = string_codes(strings, names)
    order = sorted(range(len(names)), key=names.__getitem__)
    rank = np.full(len(names) + 1, -1, np.int32)
    rank[order] = np.arange(len(names), dtype=np.int32)
    return rank[codes], [names[i] for i in order]


def increasing(values: np.ndarray, strict: bool = False) -> bool:
    """True when `values` never decrease (`strict`: always increase); checked a block at a time."""
    for start in range(0, len(values) - 1, _JOIN_ROWS):
        block = values[start : start + _JOIN_ROWS + 1]
        if not bool((block[1:] > block[:-1] if strict else block[1:] >= block[:-1]).all()):
            return False
    return True


def _same_dtype(actual: str, expected: str) -> bool:
    return actual == expected or (expected == "string" and actual.startswith("string"))


def in_time_order(frame: pd.DataFrame) -> pd.DataFrame:
    """The frame stably sorted by `time_ns`, or the frame itself when it already is (no copy)."""
    if frame["time_ns"].is_monotonic_increasing:
        return frame
    return frame.sort_values("time_ns", kind="stable")


def _nearest(
    left_time: np.ndarray, right_time: np.ndarray, tolerance_ns: int, rows: slice
) -> tuple[np.ndarray, np.ndarray]:
    """For the sorted `left_time[rows]`, the index into sorted `right_time` nearest in time within tolerance
    (−1 if none), and the time between them."""
    left = left_time[rows]
    if not len(right_time):
        return np.full(left.shape, -1, np.int64), np.zeros(left.shape, np.int64)
    hi = np.searchsorted(right_time, left, side="left")
    lo = np.clip(hi - 1, 0, len(right_time) - 1)
    hi = np.clip(hi, 0, len(right_time) - 1)
    dlo = np.abs(left - right_time[lo])
    dhi = np.abs(right_time[hi] - left)
    pick = np.where(dhi < dlo, hi, lo)
    dt = np.minimum(dlo, dhi)
    return np.where(dt <= tolerance_ns, pick, -1), dt


def _blocks(n: int) -> list[slice]:
    """Consecutive row ranges of at most `_JOIN_ROWS` covering n rows, so that a join's scratch stays small."""
    return [slice(a, min(a + _JOIN_ROWS, n)) for a in range(0, n, _JOIN_ROWS)]


def selected(values: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """`values[keep]`, or `values` itself (no copy) when every row is kept."""
    return values if bool(keep.all()) else values[keep]


def selected_rows(frame: pd.DataFrame, keep: np.ndarray) -> pd.DataFrame:
    """`frame[keep]`, or `frame` itself (no copy) when every row is kept."""
    return frame if bool(keep.all()) else frame[keep]


def _own_rows(t: np.ndarray, other: np.ndarray, tolerance_ns: int) -> bool:
    """True when a stream's times are the readings' own, strictly increasing: each reading's nearest row is its own."""
    return (
        tolerance_ns >= 0
        and len(t) == len(other)
        and (t is other or np.array_equal(t, other))
        and increasing(t, strict=True)
    )


def _place(
    t: np.ndarray, positions: pd.DataFrame, tolerance_ns: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str], np.ndarray, np.ndarray]:
    """Each reading's position from the best-ranked source in tolerance: lat, lon, source codes into the
    source names, the time to the fix, and which readings have none."""
    names: list[str] = []
    ranks = positions["position_rank"].to_numpy(np.int64)
    each = np.unique(ranks)
    best = in_time_order(positions if len(each) == 1 else positions[ranks == each[0]]) if len(each) else None
    if best is not None and _own_rows(t, best["time_ns"].to_numpy(np.int64), tolerance_ns):
        # The readings and the best fixes are the same rows (a CSV row holds both): each reading's fix is its own.
        n = len(t)
        lat, lon = best["lat_deg"].to_numpy(np.float64), best["lon_deg"].to_numpy(np.float64)
        return (
            lat,
            lon,
            string_codes(best["position_source"], names),
            names,
            np.zeros(n, np.int64),
            np.zeros(n, np.bool_),
        )
    n = len(t)
    lat = np.full(n, np.nan)
    lon = np.full(n, np.nan)
    source = np.full(n, -1, np.int32)
    dt_used = np.zeros(n, np.int64)
    unplaced = np.ones(n, np.bool_)
    for rank in each:
        fixes = in_time_order(positions if len(each) == 1 else positions[ranks == rank])
        fix_time = fixes["time_ns"].to_numpy(np.int64)
        fix_lat = fixes["lat_deg"].to_numpy(np.float64)
        fix_lon = fixes["lon_deg"].to_numpy(np.float64)
        fix_source = string_codes(fixes["position_source"], names)
        for rows in _blocks(n):
            pick, dt = _nearest(t, fix_time, tolerance_ns, rows)
            take = unplaced[rows] & (pick >= 0)
            chosen = pick[take]
            lat[rows][take] = fix_lat[chosen]
            lon[rows][take] = fix_lon[chosen]
            source[rows][take] = fix_source[chosen]
            dt_used[rows][take] = dt[take]
            unplaced[rows] &= ~take
    return lat, lon, source, names, dt_used, unplaced


def _depth_at(
    t: np.ndarray, depths: pd.DataFrame, tolerance_ns: int
) -> tuple[np.ndarray, np.ndarray, list[str], np.ndarray]:
    """Each reading's nearest depth in tolerance (NaN if none): depth, source codes into the names, which have one."""
    depths = in_time_order(depths)
    names: list[str] = []
    depth_time = depths["time_ns"].to_numpy(np.int64)
    depth_m = depths["depth_m"].to_numpy(np.float64)
    codes = string_codes(depths["depth_source"], names)
    n = len(t)
    if _own_rows(t, depth_time, tolerance_ns):
        return depth_m, codes, names, np.ones(n, np.bool_)
    depth = np.full(n, np.nan)
    depth_source = np.full(n, -1, np.int32)
    has_depth = np.zeros(n, np.bool_)
    for rows in _blocks(n):
        pick, _ = _nearest(t, depth_time, tolerance_ns, rows)
        found = pick >= 0
        has_depth[rows] = found
        depth[rows][found] = depth_m[pick[found]]
        depth_source[rows][found] = codes[pick[found]]
    return depth, depth_source, names, has_depth


def join(streams: Streams, tolerance_ns: int) -> tuple[pd.DataFrame, JoinCounts]:
    """Join one vehicle's streams into samples: every variable reading gets the best position.

    Streams arrive at different rates, so they are joined by time, never by row order. For
    each reading the position comes from the best-ranked source with a fix within
    `tolerance_ns` (the nearest fix of that source); readings with no fix in tolerance are
    dropped and counted. Depth is the nearest within tolerance, NaN otherwise. Columns are
    the streams' own arrays where nothing is dropped or reordered.
    """
    variables = [c for c in streams.variables.columns if c != "time_ns"]
    readings = in_time_order(streams.variables)
    n = len(readings)
    t = readings["time_ns"].to_numpy(np.int64)
    lat, lon, source, source_names, dt_used, unplaced = _place(t, streams.positions, tolerance_ns)
    depth, depth_source, depth_names, has_depth = _depth_at(t, streams.depths, tolerance_ns)
    keep = ~unplaced
    placed = int(keep.sum())
    out = pd.DataFrame(
        {
            "time_ns": selected(t, keep),
            "vehicle": constant_strings(streams.vehicle, placed),
            "source_file": constant_strings(streams.source_file, placed),
            "lat_deg": selected(lat, keep),
            "lon_deg": selected(lon, keep),
            "depth_m": selected(depth, keep),
            "position_source": coded_strings(selected(source, keep), source_names),
            "depth_source": coded_strings(selected(depth_source, keep), depth_names),
            "position_dt_ns": selected(dt_used, keep),
            **{v: selected(readings[v].to_numpy(np.float64), keep) for v in variables},
        },
        copy=False,
    )
    counts = JoinCounts(
        readings=n,
        samples=placed,
        no_position=int(unplaced.sum()),
        no_depth=int((keep & ~has_depth).sum()),
    )
    return out, counts

GRAVITY_M_S2 = 9.80665


def surface_hpa(press_abs_hpa: np.ndarray, options: IngestOptions) -> float:
    """The surface pressure depth is measured from: the one given, else the log's lowest reading."""
    if options.surface_pressure_hpa is not None:
        return options.surface_pressure_hpa
    # Without a given surface pressure, the dive's lowest reading stands for the surface.
    return float(np.min(press_abs_hpa))


def depth_from_pressure_m(press_abs_hpa: np.ndarray, surface_hpa: float, density_kg_m3: float) -> np.ndarray:
    """Depth (m, positive down) from absolute pressure: (p − p_surface) / (ρ g)."""
    return (np.asarray(press_abs_hpa, np.float64) - surface_hpa) * 100.0 / (density_kg_m3 * GRAVITY_M_S2)
