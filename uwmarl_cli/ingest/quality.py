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

import numpy as np
import pandas as pd

from uwmarl_cli.ingest.streams import Streams

STATIC_S = 10.0
MOVING_DEPTH_M = 0.5
MOVING_M = 2.0
_M_PER_DEG = 111_320.0


def _runs(lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and (exclusive) ends of the runs of consecutive identical (lat, lon) pairs."""
    if len(lat) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    change = np.flatnonzero((np.diff(lat) != 0) | (np.diff(lon) != 0)) + 1
    bounds = np.concatenate(([0], change, [len(lat)]))
    return bounds[:-1], bounds[1:]


def _window(t: np.ndarray, start_ns: int, end_ns: int) -> slice:
    """The rows of sorted times `t` within [start_ns, end_ns]."""
    return slice(int(np.searchsorted(t, start_ns, "left")), int(np.searchsorted(t, end_ns, "right")))


class _Motion:
    """A vehicle's depths and position fixes in time order, to ask whether it moved in a time window."""

    def __init__(self, streams: Streams) -> None:
        depths = streams.depths.dropna(subset=["depth_m"]).sort_values("time_ns", kind="stable")
        self.depth_t = depths["time_ns"].to_numpy(np.int64)
        self.depth = depths["depth_m"].to_numpy(np.float64)
        fixes = streams.positions.sort_values("time_ns", kind="stable")
        self.fix_t = fixes["time_ns"].to_numpy(np.int64)
        self.source = fixes["position_source"].to_numpy(object)
        self.lat = fixes["lat_deg"].to_numpy(np.float64)
        self.lon = fixes["lon_deg"].to_numpy(np.float64)

    def moves(self, source: str, start_ns: int, end_ns: int) -> bool:
        """True when the depth changes by `MOVING_DEPTH_M`, or another source moves `MOVING_M`, in the window."""
        depth = self.depth[_window(self.depth_t, start_ns, end_ns)]
        if len(depth) and float(depth.max() - depth.min()) >= MOVING_DEPTH_M:
            return True
        rows = _window(self.fix_t, start_ns, end_ns)
        others = self.source[rows] != source
        if others.sum() < 2:
            return False
        lat, lon = self.lat[rows][others], self.lon[rows][others]
        north = (lat.max() - lat.min()) * _M_PER_DEG
        east = (lon.max() - lon.min()) * _M_PER_DEG * np.cos(np.radians(lat.mean()))
        return bool(np.hypot(north, east) >= MOVING_M)


def drop_frozen_fixes(streams: Streams) -> tuple[Streams, dict[str, int]]:
    """Remove frozen-fix runs while the vehicle moves; return the streams and the count per source."""
    positions = streams.positions
    drop = np.zeros(len(positions), np.bool_)
    dropped: dict[str, int] = {}
    min_ns = round(STATIC_S * 1e9)
    motion = _Motion(streams)
    for source, rows in positions.groupby("position_source", sort=True):
        rows = rows.sort_values("time_ns", kind="stable")
        t = rows["time_ns"].to_numpy(np.int64)
        where = positions.index.get_indexer(rows.index)
        starts, ends = _runs(rows["lat_deg"].to_numpy(), rows["lon_deg"].to_numpy())
        lasting = t[ends - 1] - t[starts] >= min_ns  # only runs this long can be frozen fixes
        for a, b in zip(starts[lasting].tolist(), ends[lasting].tolist(), strict=True):
            if motion.moves(str(source), int(t[a]), int(t[b - 1])):
                drop[where[a:b]] = True
                dropped[str(source)] = dropped.get(str(source), 0) + (b - a)
    if not dropped:
        return streams, {}
    kept = positions[~drop].reset_index(drop=True)
    return dataclasses.replace(streams, positions=pd.DataFrame(kept)), dropped
