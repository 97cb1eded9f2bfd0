"""Plausibility at the boundary: what no water survey can hold is dropped and counted, or refused.

- Positions outside latitude −90…90 or longitude −180…180 are no fixes: dropped from the
  position streams before the join, so a reading takes the next source or is counted unplaced.
- Depths outside `DEPTH_RANGE_M` drop the sample: deeper than the deepest ocean, or higher than
  any log's vehicle flies over water (an aerial vehicle's log keeps its track; a pressure read
  against a wrong surface, giving −1e7 m, does not).
- Values beyond ±`VALUE_ABS_MAX` (a glitch such as 1e300, whose square overflows the variance)
  drop the sample. A quantity with a physical range (`physical_range`: water temperature, the
  altimeter's distances, and any column whose unit suffix is a water-quality unit such as
  `_mg_l`, `_ph` or `_psu`) must lie in it: a few readings outside are dropped, a file mostly
  outside is refused (a wrong unit, °F taken for °C most often).
- A sample far from the survey's robust centre (the median position of every sample of the
  ingest) is dropped: farther than `FAR_MIN_M` and `FAR_FACTOR` times the median distance, as
  long as such samples are a few (at most `FAR_SHARE_MAX` of all): many far samples are a
  second site ingested alongside, not bad fixes.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from uwmarl_cli.errors import InputError
from uwmarl_cli.ingest.options import WATER_TEMPERATURE
from uwmarl_cli.ingest.streams import Streams

DEPTH_RANGE_M = (-1_000.0, 11_000.0)
VALUE_ABS_MAX = 1e9
WATER_TEMPERATURE_RANGE_C = (-5.0, 45.0)
#: (low, high, unit) of quantities a water survey measures, by column.
NAMED_RANGES: dict[str, tuple[float, float, str]] = {
    WATER_TEMPERATURE.column: (*WATER_TEMPERATURE_RANGE_C, "°C"),
    "altitude_m": (0.0, 11_000.0, "m"),  # to the bottom: never negative, never below the deepest ocean
    "water_depth_m": (0.0, 11_000.0, "m"),
}
#: The same by a column's unit suffix (`do_mg_l`, `ph`, `salinity_psu`): the unit's physical range in water.
SUFFIX_RANGES: dict[str, tuple[float, float, str]] = {
    "pct": (0.0, 100.0, "%"),
    "mg_l": (0.0, 50.0, "mg/L"),  # dissolved oxygen: saturation is 7–15 mg/L, supersaturation stays far below
    "ph": (0.0, 14.0, "pH"),
    "psu": (0.0, 50.0, "PSU"),
    "us_cm": (0.0, 200_000.0, "µS/cm"),
    "ntu": (0.0, 10_000.0, "NTU"),
}
FAR_MIN_M = 50_000.0
FAR_FACTOR = 20.0
FAR_SHARE_MAX = 0.1
_EARTH_RADIUS_M = 6_371_000.0
_BLOCK_ROWS = 1 << 20


def positions_in_range(streams: Streams) -> tuple[Streams, int]:
    """Drop fixes outside the globe's latitude/longitude ranges; return the streams and how many went."""
    lat = streams.positions["lat_deg"].to_numpy(np.float64)
    lon = streams.positions["lon_deg"].to_numpy(np.float64)
    ok = (np.abs(lat) <= 90.0) & (np.abs(lon) <= 180.0)
    if ok.all():
        return streams, 0
    kept = streams.positions[ok].reset_index(drop=True)
    return dataclasses.replace(streams, positions=kept), int((~ok).sum())


def plausible_samples(
    samples: pd.DataFrame, variables: list[str], path: Path
) -> tuple[pd.DataFrame, dict[str, int]]:
    """Drop samples with an impossible depth or value; return them and the count per reason.

    Raises:
        InputError: most of the file's water temperatures lie outside the range (°F read as °C?).
    """
    drop = np.zeros(len(samples), np.bool_)
    counts: dict[str, int] = {}
    depth = samples["depth_m"].to_numpy(np.float64)
    low, high = DEPTH_RANGE_M
    bad = ~np.isnan(depth) & ~((depth >= low) & (depth <= high))
    if bad.any():
        counts["depth_m"] = int(bad.sum())
        drop |= bad
    for column in variables:
        values = samples[column].to_numpy(np.float64)
        bad = np.abs(values) > VALUE_ABS_MAX
        allowed = physical_range(column)
        if allowed is not None:
            low, high, unit = allowed
            present = ~np.isnan(values)
            bad = present & ~((values >= low) & (values <= high))
            if present.any() and bad.sum() * 2 > present.sum():
                hint = (
                    "water temperature must be in °C; °F values would need converting (°C = (°F − 32) / 1.8)"
                    if column == WATER_TEMPERATURE.column
                    else f"{column} must be in {unit}; check the unit the sensor logs in"
                )
                raise InputError(
                    path,
                    f"{int(bad.sum())} of {int(present.sum())} {column} readings lie outside "
                    f"{low:g}…{high:g} {unit} (median {float(np.median(values[present])):.4g}): {hint}",
                )
        if bad.any():
            counts[column] = int(bad.sum())
            drop |= bad
    if not drop.any():
        return samples, counts
    return samples[~drop].reset_index(drop=True), counts


def physical_range(column: str) -> tuple[float, float, str] | None:
    """(low, high, unit) a column's readings must lie in: by its name, else by its unit suffix; None if unknown."""
    if column in NAMED_RANGES:
        return NAMED_RANGES[column]
    for suffix in sorted(SUFFIX_RANGES, key=len, reverse=True):
        if column == suffix or column.endswith(f"_{suffix}"):
            return SUFFIX_RANGES[suffix]
    return None


@dataclass(frozen=True)
class FarPositions:
    """Samples dropped for lying far from the survey: how many, where the survey and they are."""

    dropped: int
    total: int
    centre: tuple[float, float]
    around: tuple[float, float]  # the median position of the dropped samples
    nearest_km: float
    files: tuple[str, ...]

    def warning(self) -> str:
        """The line the user reads."""
        return (
            f"{self.dropped} of {self.total} samples dropped: their positions lie {self.nearest_km:,.0f} km or more "
            f"from the survey's centre ({self.centre[0]:.5f}, {self.centre[1]:.5f}), around "
            f"({self.around[0]:.5f}, {self.around[1]:.5f}); from {', '.join(self.files)}"
        )


def drop_far_positions(samples: pd.DataFrame) -> tuple[pd.DataFrame, FarPositions | None]:
    """Drop samples far from the robust centre of all of them (see the module's rules)."""
    if len(samples) < 3:
        return samples, None
    lat = samples["lat_deg"].to_numpy(np.float64)
    lon = samples["lon_deg"].to_numpy(np.float64)
    centre = (float(np.median(lat)), float(np.median(lon)))
    distance = np.empty(len(samples))
    for start in range(0, len(samples), _BLOCK_ROWS):  # a block at a time: the formula's scratch stays small
        rows = slice(start, start + _BLOCK_ROWS)
        distance[rows] = distance_m(lat[rows], lon[rows], *centre)
    radius = max(FAR_MIN_M, FAR_FACTOR * float(np.median(distance)))
    far = distance > radius
    if not far.any() or far.sum() > FAR_SHARE_MAX * len(samples):
        return samples, None
    found = FarPositions(
        dropped=int(far.sum()),
        total=len(samples),
        centre=centre,
        around=(float(np.median(lat[far])), float(np.median(lon[far]))),
        nearest_km=float(distance[far].min()) / 1000.0,
        files=tuple(sorted(set(samples["source_file"][far].astype(str)))),
    )
    return samples[~far].reset_index(drop=True), found


def distance_m(
    lat1: np.ndarray, lon1: np.ndarray, lat2: np.ndarray | float, lon2: np.ndarray | float
) -> np.ndarray:
    """Great-circle distance (m) between points given in degrees, on a spherical Earth (haversine)."""
    p1, p2 = np.radians(lat1), np.radians(lat2)
    a = (
        np.sin((p2 - p1) / 2) ** 2
        + np.cos(p1) * np.cos(p2) * np.sin(np.radians(np.subtract(lon2, lon1)) / 2) ** 2
    )
    return np.asarray(2 * _EARTH_RADIUS_M * np.arcsin(np.sqrt(np.clip(a, 0.0, 1.0))))
