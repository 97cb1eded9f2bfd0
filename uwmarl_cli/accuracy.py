"""What cell size the positions in a samples table support, given how well each vehicle knew where it was.

A sample's position is off by about the vehicle's horizontal accuracy, so a cell narrower than
twice that holds samples that belong to its neighbours as much as to itself. The accuracy of
each sample comes from its vehicle's `position_accuracy_m` in the fleet file when one is given,
else from its `position_source`: a global position (GPS on the surface) is taken as 2.5 m, a
local position from the EKF origin (DVL or UGPS submerged) as 1 m, the BlueROV2 defaults.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import pandas as pd

#: Horizontal accuracy (m) by the samples table's `position_source`, when the fleet gives none.
SOURCE_ACCURACY_M: dict[str, float] = {
    "global_position_int": 2.5,
    "gps_raw_int": 2.5,
    "local_ned+origin": 1.0,
}
#: Any other source (a CSV's positions, say) is taken as a consumer GPS.
OTHER_ACCURACY_M = 2.5
#: A cell side must be at least this many times the position accuracy.
CELLS_PER_ACCURACY = 2.0


@dataclass(frozen=True)
class Resolution:
    """How well the samples are located and the smallest cell side that supports."""

    accuracy_m: float  # the worst accuracy among the samples' vehicles or sources
    limited_by: str  # the vehicle or position source that sets it
    supported_cell_m: float  # CELLS_PER_ACCURACY × accuracy_m

    @classmethod
    def of(cls, accuracy_m: float, limited_by: str) -> Resolution:
        """The resolution that an accuracy of `accuracy_m` (set by `limited_by`) supports."""
        return cls(accuracy_m, limited_by, CELLS_PER_ACCURACY * accuracy_m)

    def warning(self, cell_width_m: float, cell_height_m: float, what: str = "cells") -> str | None:
        """A one-line warning when a cell of the given size is finer than the positions support, else None."""
        side = min(cell_width_m, cell_height_m)
        # An accuracy is a rough figure: a cell within 1 % of the size it supports (a 2 m grid fitted
        # to a 7.99 m survey) is not worth a warning.
        if side >= 0.99 * self.supported_cell_m:
            return None
        return (
            f"{what} of {cell_width_m:.2f} m x {cell_height_m:.2f} m are finer than the positions support: "
            f"{self.limited_by} is located to about {self.accuracy_m:g} m, so cells of at least "
            f"{self.supported_cell_m:g} m are needed"
        )


def resolution(samples: pd.DataFrame, vehicle_accuracy_m: Mapping[str, float] | None = None) -> Resolution:
    """The position accuracy of `samples` (columns `vehicle`, `position_source`) and the cell size it supports.

    `vehicle_accuracy_m` maps `vehicle` labels to the fleet's `position_accuracy_m`; other
    samples take the accuracy of their position source.
    """
    given = vehicle_accuracy_m or {}
    worst, by = 0.0, "no sample"
    located = samples[samples["lat_deg"].notna() & samples["lon_deg"].notna()]
    pairs = located[["vehicle", "position_source"]].astype(str).drop_duplicates()
    for label, source in pairs.itertuples(index=False):
        if label in given:
            accuracy, name = given[label], f"vehicle {label.split('@', 1)[0]}"
        else:
            accuracy, name = SOURCE_ACCURACY_M.get(source, OTHER_ACCURACY_M), f"position source {source}"
        if accuracy > worst:
            worst, by = accuracy, name
    return Resolution.of(worst, by)
