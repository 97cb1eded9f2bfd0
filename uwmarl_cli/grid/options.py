"""What the user chooses for gridding: shape or cell size, region, projection, variable, layers."""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

from uwmarl_cli.errors import Choice, OptionError, parse_choices

#: The paper's grid: 4 x 4 cells over the surveyed area.
DEFAULT_SHAPE = 4
#: Cells with fewer samples are unobserved; five keeps a variance from resting on two or three points.
DEFAULT_MIN_SAMPLES = 5
#: Sample variance (n - 1 in the denominator): the cell's samples estimate the water around them.
DEFAULT_DDOF = 1
DEFAULT_VARIABLE = "temperature_c"
class Projection(Choice):
    """The metric plane a grid lies on: the region's UTM zone, or an azimuthal equidistant plane centred on it."""

    UTM = "utm"
    AEQD = "aeqd"


PROJECTIONS = tuple(Projection)


@dataclass(frozen=True)
class GridOptions:
    """How to grid: shape or cell size, region, projection, variable and what counts as observed."""

    rows: int | None = None  # with cols: the number of cells; default 4 x 4 (the paper)
    cols: int | None = None
    cell_size_m: float | None = None  # square cells of this size instead of a cell count
    bbox: tuple[float, float, float, float] | None = None  # LAT1, LON1, LAT2, LON2
    region_file: str | None = None  # a GeoJSON (Multi)Polygon
    projection: Projection = Projection.UTM
    variable: str = DEFAULT_VARIABLE
    ddof: int = DEFAULT_DDOF
    min_samples: int = DEFAULT_MIN_SAMPLES
    depth_layers: tuple[float, ...] = ()  # bounds b0 < ... < bk: [b0, b1), ..., [bk, inf)

    def __post_init__(self) -> None:
        for name in ("rows", "cols"):
            value = getattr(self, name)
            if value is not None and value < 1:
                raise OptionError(name, str(value), "must be at least 1")
        if self.cell_size_m is not None:
            if self.rows is not None or self.cols is not None:
                raise OptionError("cell_size_m", str(self.cell_size_m), "cannot be combined with rows/cols")
            if not (math.isfinite(self.cell_size_m) and self.cell_size_m > 0):
                raise OptionError("cell_size_m", str(self.cell_size_m), "must be a positive number of metres")
        if self.bbox is not None and self.region_file is not None:
            raise OptionError(
                "bbox",
                ",".join(f"{v:g}" for v in self.bbox),
                "give one region: a box or a region file, not both",
            )
        parse_choices(self, {"projection": PROJECTIONS})
        if self.ddof < 0:
            raise OptionError("ddof", str(self.ddof), "must be 0 or more")
        if self.min_samples < max(1, self.ddof + 1):
            raise OptionError(
                "min_samples",
                str(self.min_samples),
                f"must exceed ddof {self.ddof} so every observed cell has a variance",
            )
        bounds = self.depth_layers
        if not all(math.isfinite(b) for b in bounds) or any(b >= a for b, a in itertools.pairwise(bounds)):
            raise OptionError(
                "depth_layers", ",".join(f"{b:g}" for b in bounds), "bounds must be finite and increasing"
            )

    @property
    def layers(self) -> tuple[tuple[float, float] | None, ...]:
        """The depth bounds of each layer in metres; one `None` layer (all depths) without layers."""
        bounds = self.depth_layers
        if not bounds:
            return (None,)
        return tuple(zip(bounds, (*bounds[1:], math.inf), strict=True))

    def parameters(self) -> dict[str, Any]:
        """The options as manifest parameters (JSON-ready)."""
        return {
            "rows": self.rows,
            "cols": self.cols,
            "cell_size_m": self.cell_size_m,
            "bbox": list(self.bbox) if self.bbox is not None else None,
            "region_file": self.region_file,
            "projection": self.projection,
            "variable": self.variable,
            "ddof": self.ddof,
            "min_samples": self.min_samples,
            "depth_layers": list(self.depth_layers),
        }
