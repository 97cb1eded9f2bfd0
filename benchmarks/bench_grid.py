"""Gridding throughput on 10 million samples (target: at least 5 M samples/s on 2 cores)."""

from __future__ import annotations

import functools

import numpy as np
import pandas as pd

from benchmarks._timing import best_of
from uwmarl_cli.grid import GridOptions, cell_stats, grid_samples

N = 10_000_000
#: Sensor samples per position fix: a 100 Hz sensor joined to the nearest 10 Hz fix.
REPEATS = 10


def _samples(distinct_positions: bool, seed: int) -> pd.DataFrame:
    """A 10 M-sample table over a 100 m x 100 m site, temperature around 28 degC."""
    rng = np.random.default_rng(seed)
    fixes = N if distinct_positions else N // REPEATS
    # A random walk so consecutive fixes are close, as a vehicle's are.
    lat = 40.7 + np.cumsum(rng.normal(0.0, 2e-6, fixes)) % 0.0009
    lon = -74.0 + np.cumsum(rng.normal(0.0, 2e-6, fixes)) % 0.0012
    if not distinct_positions:
        lat, lon = np.repeat(lat, REPEATS), np.repeat(lon, REPEATS)
    return pd.DataFrame(
        {
            "lat_deg": lat,
            "lon_deg": lon,
            "depth_m": rng.uniform(0.0, 5.0, N),
            "temperature_c": 28.0 + rng.normal(0.0, 0.2, N),
        }
    )


def run() -> None:
    """Print samples/s for per-cell statistics alone and for gridding from latitude/longitude."""
    rng = np.random.default_rng(0)
    cell = rng.integers(0, 16 * 16, N)
    values = 28.0 + rng.normal(0.0, 0.2, N)
    seconds = best_of(3, functools.partial(cell_stats, cell, values, 16 * 16, 1))
    print(
        f"cell statistics, 256 cells:                {N / seconds / 1e6:6.1f} M samples/s ({seconds:.2f} s)"
    )
    cases = [
        ("gridding, UTM, fix repeated x10 (typical)", False, GridOptions(rows=16, cols=16)),
        (
            "gridding, UTM, 3 depth layers, repeated x10",
            False,
            GridOptions(rows=16, cols=16, depth_layers=(0, 1, 2)),
        ),
        ("gridding, UTM, every position distinct", True, GridOptions(rows=16, cols=16)),
        ("gridding, aeqd, fix repeated x10", False, GridOptions(rows=16, cols=16, projection="aeqd")),
    ]
    for label, distinct, options in cases:
        samples = _samples(distinct, seed=1)
        seconds = best_of(2, functools.partial(grid_samples, samples, options))
        print(f"{label + ':':43s}{N / seconds / 1e6:6.1f} M samples/s ({seconds:.2f} s)")
