"""The samples table (the contract between ingest and every later stage) and the time join."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from uwmarl_cli.ingest.streams import Streams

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
    """A string column holding `value` n times, without a Python list of n items on the way."""
    return pd.array(np.full(n, value, dtype=object), dtype="string")


def equal_rows(frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray]:
    """The rows of `frame` equal to another row (NaN equals NaN): their positions, and a group id per row.

    Rows are hashed first and only those whose hashes repeat are compared exactly, so memory
    stays at a few bytes per row when (as usual) nothing repeats.
    """
    hashes = pd.util.hash_pandas_object(frame, index=False).to_numpy()
    _, inverse, counts = np.unique(hashes, return_inverse=True, return_counts=True)
    candidates = np.flatnonzero(counts[inverse.reshape(-1)] > 1)
    if not len(candidates):
        return candidates, candidates
    sub = frame.iloc[candidates]
    group = sub.groupby(list(sub.columns), sort=False, dropna=False).ngroup().to_numpy()
    real = np.bincount(group)[group] > 1
    return candidates[real], group[real]


def _same_dtype(actual: str, expected: str) -> bool:
    return actual == expected or (expected == "string" and actual.startswith("string"))


def _nearest(left_time: np.ndarray, right: pd.DataFrame, tolerance_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """For each sorted `left_time`, the row of `right` nearest in time within tolerance (−1 if none)."""
    if right.empty:
        return np.full(left_time.shape, -1, np.int64), np.zeros(left_time.shape, np.int64)
    rtime = right["time_ns"].to_numpy(np.int64)
    hi = np.searchsorted(rtime, left_time, side="left")
    lo = np.clip(hi - 1, 0, len(rtime) - 1)
    hi = np.clip(hi, 0, len(rtime) - 1)
    dlo = np.abs(left_time - rtime[lo])
    dhi = np.abs(rtime[hi] - left_time)
    pick = np.where(dhi < dlo, hi, lo)
    dt = np.minimum(dlo, dhi)
    pick = np.where(dt <= tolerance_ns, pick, -1)
    return pick, dt


def join(streams: Streams, tolerance_ns: int) -> tuple[pd.DataFrame, JoinCounts]:
    """Join one vehicle's streams into samples: every variable reading gets the best position.

    Streams arrive at different rates, so they are joined by time, never by row order. For
    each reading the position comes from the best-ranked source with a fix within
    `tolerance_ns` (the nearest fix of that source); readings with no fix in tolerance are
    dropped and counted. Depth is the nearest within tolerance, NaN otherwise.
    """
    variables = [c for c in streams.variables.columns if c != "time_ns"]
    readings = streams.variables.sort_values("time_ns", kind="stable")
    n = len(readings)
    t = readings["time_ns"].to_numpy(np.int64)
    lat = np.full(n, np.nan)
    lon = np.full(n, np.nan)
    source = np.full(n, None, dtype=object)
    dt_used = np.zeros(n, np.int64)
    unplaced = np.ones(n, np.bool_)
    positions = streams.positions
    for _, fixes in positions.sort_values("position_rank", kind="stable").groupby("position_rank", sort=True):
        fixes = fixes.sort_values("time_ns", kind="stable")
        pick, dt = _nearest(t, fixes, tolerance_ns)
        take = unplaced & (pick >= 0)
        rows = pick[take]
        lat[take] = fixes["lat_deg"].to_numpy(np.float64)[rows]
        lon[take] = fixes["lon_deg"].to_numpy(np.float64)[rows]
        source[take] = fixes["position_source"].to_numpy(object)[rows]
        dt_used[take] = dt[take]
        unplaced &= ~take
    depths = streams.depths.sort_values("time_ns", kind="stable")
    dpick, _ = _nearest(t, depths, tolerance_ns)
    has_depth = dpick >= 0
    depth = np.full(n, np.nan)
    depth_source = np.full(n, None, dtype=object)
    if has_depth.any():
        depth[has_depth] = depths["depth_m"].to_numpy(np.float64)[dpick[has_depth]]
        depth_source[has_depth] = depths["depth_source"].to_numpy(object)[dpick[has_depth]]
    keep = ~unplaced
    out = pd.DataFrame(
        {
            "time_ns": t[keep],
            "vehicle": constant_strings(streams.vehicle, int(keep.sum())),
            "source_file": constant_strings(streams.source_file, int(keep.sum())),
            "lat_deg": lat[keep],
            "lon_deg": lon[keep],
            "depth_m": depth[keep],
            "position_source": pd.array(source[keep], dtype="string"),
            "depth_source": pd.array(depth_source[keep], dtype="string"),
            "position_dt_ns": dt_used[keep],
        }
    )
    for v in variables:
        out[v] = readings[v].to_numpy(np.float64)[keep]
    counts = JoinCounts(
        readings=n,
        samples=int(keep.sum()),
        no_position=int(unplaced.sum()),
        no_depth=int((keep & ~has_depth).sum()),
    )
    return out, counts
