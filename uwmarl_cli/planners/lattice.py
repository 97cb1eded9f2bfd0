"""The planners' lattice: about `cells` equal cells over the region, and the samples' statistics per cell."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uwmarl_cli.planners.model import PlannerInput, Region

#: Cells a planner's lattice has, about: 16 x 16 on a square region.
DEFAULT_CELLS = 256
#: Samples a cell needs for its variance to count as observed.
MIN_SAMPLES = 3


@dataclass(frozen=True, eq=False)
class Lattice:
    """Square-ish cells over the region, row-major from the south-west; per cell the samples' count, mean, variance."""

    region: Region
    rows: int
    cols: int
    count: np.ndarray  # (rows * cols,) int
    mean: np.ndarray  # NaN where empty
    var: np.ndarray  # ddof 1, NaN below MIN_SAMPLES

    @property
    def cell_w_m(self) -> float:
        """East-west side of a cell."""
        return self.region.width_m / self.cols

    @property
    def cell_h_m(self) -> float:
        """North-south side of a cell."""
        return self.region.height_m / self.rows

    def centres(self) -> np.ndarray:
        """(rows * cols, 2) cell centres, row-major from the south-west."""
        r, c = np.divmod(np.arange(self.rows * self.cols), self.cols)
        return np.column_stack(
            [self.region.west_m + (c + 0.5) * self.cell_w_m, self.region.south_m + (r + 0.5) * self.cell_h_m]
        )

    def index(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """Flat cell index of each point, clipped onto the lattice."""
        c = np.clip(((np.asarray(x_m) - self.region.west_m) / self.cell_w_m).astype(np.int64), 0, self.cols - 1)
        r = np.clip(((np.asarray(y_m) - self.region.south_m) / self.cell_h_m).astype(np.int64), 0, self.rows - 1)
        return r * self.cols + c


def lattice(inp: PlannerInput, cells: int = DEFAULT_CELLS) -> Lattice:
    """Lay about `cells` cells over the input's region and put its samples in them."""
    region = inp.region
    side = math.sqrt(region.width_m * region.height_m / cells)
    cols = max(1, round(region.width_m / side))
    rows = max(1, round(region.height_m / side))
    empty = Lattice(region, rows, cols, np.zeros(0, np.int64), np.zeros(0), np.zeros(0))
    inside = (
        (inp.x_m >= region.west_m) & (inp.x_m <= region.east_m)
        & (inp.y_m >= region.south_m) & (inp.y_m <= region.north_m)
        & np.isfinite(inp.value)
    )
    k = empty.index(inp.x_m[inside], inp.y_m[inside])
    v = inp.value[inside]
    n = np.bincount(k, minlength=rows * cols)
    s1 = np.bincount(k, v, minlength=rows * cols)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = s1 / n
        dev = v - mean[k]
        var = np.bincount(k, dev * dev, minlength=rows * cols) / (n - 1)
    var = np.where(n >= MIN_SAMPLES, var, np.nan)
    return Lattice(region, rows, cols, n, np.where(n > 0, mean, np.nan), var)
