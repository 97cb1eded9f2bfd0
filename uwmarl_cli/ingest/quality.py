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

from uwmarl_cli.ingest.samples import in_time_order, increasing, selected, sorted_codes
from uwmarl_cli.ingest.streams import Streams

STATIC_S = 10.0
MOVING_DEPTH_M = 0.5
MOVING_M = 2.0
_M_PER_DEG = 111_320.0
_BLOCK_ROWS = 1 << 20


def _runs(lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Starts and (exclusive) ends of the runs of consecutive identical (lat, lon) pairs."""
    if len(lat) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    changes = [np.zeros(0, np.int64)]
    for start in range(0, len(lat) - 1, _BLOCK_ROWS):  # a block at a time, each overlapping the next by one
        rows = slice(start, start + _BLOCK_ROWS + 1)
        changes.append(start + 1 + np.flatnonzero((np.diff(lat[rows]) != 0) | (np.diff(lon[rows]) != 0)))
    change = np.concatenate(changes)
    bounds = np.concatenate(([0], change, [len(lat)]))
    return bounds[:-1], bounds[1:]


def _window(t: np.ndarray, start_ns: int, end_ns: int) -> slice:
    """The rows of sorted times `t` within [start_ns, end_ns]."""
    return slice(int(np.searchsorted(t, start_ns, "left")), int(np.searchsorted(t, end_ns, "right")))


class _Motion:
    """A vehicle's depths and position fixes in time order, to ask whether it moved in a time window."""

    def __init__(self, streams: Streams) -> None:
        depths = in_time_order(streams.depths)
        measured = ~np.isnan(depths["depth_m"].to_numpy(np.float64))
        self.depth_t = selected(depths["time_ns"].to_numpy(np.int64), measured)
        self.depth = selected(depths["depth_m"].to_numpy(np.float64), measured)
        fixes = in_time_order(streams.positions)
        self.fix_t = fixes["time_ns"].to_numpy(np.int64)
        self.source = fixes["position_source"].array
        self.lat = fixes["lat_deg"].to_numpy(np.float64)
        self.lon = fixes["lon_deg"].to_numpy(np.float64)

    def moves(self, source: str, start_ns: int, end_ns: int) -> bool:
        """True when the depth changes by `MOVING_DEPTH_M`, or another source moves `MOVING_M`, in the window."""
        depth = self.depth[_window(self.depth_t, start_ns, end_ns)]
        if len(depth) and float(depth.max() - depth.min()) >= MOVING_DEPTH_M:
            return True
        rows = _window(self.fix_t, start_ns, end_ns)
        others = (self.source[rows] != source).to_numpy(np.bool_, na_value=True)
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
    codes, sources = sorted_codes(positions["position_source"])
    time_ns = positions["time_ns"].to_numpy(np.int64)
    lat_deg = positions["lat_deg"].to_numpy(np.float64)
    lon_deg = positions["lon_deg"].to_numpy(np.float64)
    alone = len(sources) == 1 and bool((codes == 0).all())
    for code, source in enumerate(sources):
        # The source's rows of `positions` in time order; None: all of them, as they stand (no copy).
        where = None if alone else np.flatnonzero(codes == code)
        t = time_ns if where is None else time_ns[where]
        if not increasing(t):
            order = np.argsort(t, kind="stable")
            where = order if where is None else where[order]
            t = time_ns[where]
        lat, lon = (lat_deg, lon_deg) if where is None else (lat_deg[where], lon_deg[where])
        starts, ends = _runs(lat, lon)
        lasting = t[ends - 1] - t[starts] >= min_ns  # only runs this long can be frozen fixes
        for a, b in zip(starts[lasting].tolist(), ends[lasting].tolist(), strict=True):
            if motion.moves(str(source), int(t[a]), int(t[b - 1])):
                drop[slice(a, b) if where is None else where[a:b]] = True
                dropped[str(source)] = dropped.get(str(source), 0) + (b - a)
    if not dropped:
        return streams, {}
    kept = positions[~drop].reset_index(drop=True)
    return dataclasses.replace(streams, positions=pd.DataFrame(kept)), dropped
