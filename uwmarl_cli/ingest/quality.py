"""Position quality: the frozen fix an underwater GPS (UGPS) keeps reporting when it has lost its lock.

Real BlueROV2 dives show it: GLOBAL_POSITION_INT repeats one lat/lon to the last digit for
minutes while the vehicle dives and travels. A run of bit-identical fixes from one source is
dropped when it lasts at least `STATIC_S` and the vehicle visibly moves meanwhile — its depth
changes by `MOVING_DEPTH_M` or more, or another position source moves `MOVING_M` or more.
A vehicle that truly sits still keeps its fixes. Readings then take the next-ranked source
(`position_source` says which), or are dropped for lack of a position and counted.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pandas as pd

from uwmarl_cli.ingest.streams import Streams

STATIC_S = 10.0
MOVING_DEPTH_M = 0.5
MOVING_M = 2.0
_M_PER_DEG = 111_320.0


def _runs(lat: np.ndarray, lon: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges of consecutive identical (lat, lon) pairs."""
    if len(lat) == 0:
        return []
    change = np.flatnonzero((np.diff(lat) != 0) | (np.diff(lon) != 0)) + 1
    bounds = np.concatenate(([0], change, [len(lat)]))
    return [(int(a), int(b)) for a, b in itertools.pairwise(bounds)]


def _moves(streams: Streams, source: str, start_ns: int, end_ns: int) -> bool:
    depths = streams.depths
    window = depths[(depths["time_ns"] >= start_ns) & (depths["time_ns"] <= end_ns)]["depth_m"].dropna()
    if len(window) and float(window.max() - window.min()) >= MOVING_DEPTH_M:
        return True
    others = streams.positions
    others = others[
        (others["position_source"] != source)
        & (others["time_ns"] >= start_ns)
        & (others["time_ns"] <= end_ns)
    ]
    if len(others) < 2:
        return False
    lat = others["lat_deg"].to_numpy(np.float64)
    lon = others["lon_deg"].to_numpy(np.float64)
    north = (lat.max() - lat.min()) * _M_PER_DEG
    east = (lon.max() - lon.min()) * _M_PER_DEG * np.cos(np.radians(lat.mean()))
    return bool(np.hypot(north, east) >= MOVING_M)


def drop_frozen_fixes(streams: Streams) -> tuple[Streams, dict[str, int]]:
    """Remove frozen-fix runs while the vehicle moves; return the streams and the count per source."""
    positions = streams.positions
    drop = np.zeros(len(positions), np.bool_)
    dropped: dict[str, int] = {}
    min_ns = round(STATIC_S * 1e9)
    for source, rows in positions.groupby("position_source", sort=True):
        rows = rows.sort_values("time_ns", kind="stable")
        t = rows["time_ns"].to_numpy(np.int64)
        where = positions.index.get_indexer(rows.index)
        for a, b in _runs(rows["lat_deg"].to_numpy(), rows["lon_deg"].to_numpy()):
            if t[b - 1] - t[a] >= min_ns and _moves(streams, str(source), int(t[a]), int(t[b - 1])):
                drop[where[a:b]] = True
                dropped[str(source)] = dropped.get(str(source), 0) + (b - a)
    if not dropped:
        return streams, {}
    kept = positions[~drop].reset_index(drop=True)
    return dataclasses.replace(streams, positions=pd.DataFrame(kept)), dropped
