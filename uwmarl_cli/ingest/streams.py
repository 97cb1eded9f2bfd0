"""What an adapter hands over: one vehicle's time series from one file, before they are joined."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import pandas as pd

#: Columns of each stream frame; `time_ns` is int64 UTC ns since the Unix epoch.
POSITION_COLUMNS = ("time_ns", "lat_deg", "lon_deg", "position_source")
DEPTH_COLUMNS = ("time_ns", "depth_m", "depth_source")
ENERGY_COLUMNS = ("time_ns", "battery_remaining_pct", "energy_consumed_wh")


@dataclass(frozen=True)
class Streams:
    """One vehicle's streams from one log file.

    `positions` rows are valid fixes only (no-fix rows already removed), in order of the
    adapter's preference: `position_rank` 0 is the best source. `variables` has `time_ns`
    and one float column per variable. `depths` and `energy` may be empty.
    """

    vehicle: str
    source_file: str
    positions: pd.DataFrame
    variables: pd.DataFrame
    depths: pd.DataFrame
    energy: pd.DataFrame
    notes: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)


def empty_frame(columns: tuple[str, ...]) -> pd.DataFrame:
    """Return an empty stream frame with the given columns (time_ns typed int64)."""
    frame = pd.DataFrame({c: pd.Series(dtype="float64") for c in columns})
    frame["time_ns"] = frame["time_ns"].astype("int64")
    for c in columns:
        if c.endswith("_source"):
            frame[c] = frame[c].astype("string")
    return frame
