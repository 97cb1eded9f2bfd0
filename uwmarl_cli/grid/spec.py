"""The grid's geometry: a projected CRS in metres and an M x N lattice of equal cells.

Orientation: row 0 is the north edge, column 0 the west edge; "Up" (north) is row - 1 and
"Right" (east) is column + 1. Every stage uses this one convention.
"""

from __future__ import annotations

import concurrent.futures
import functools
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from uwmarl_cli._fields import Fields
from uwmarl_cli.grid._kernels import Lattice, cell_index

if TYPE_CHECKING:
    from pyproj import Transformer

#: Samples within a micrometre outside the lattice still count as inside, so a grid spanning
#: exactly the samples' extent keeps the extreme samples despite rounding (UTM northings near
#: 10^7 m carry about 2e-9 m of rounding).
EDGE_TOLERANCE_M = 1e-6

_WGS84 = "EPSG:4326"


@dataclass(frozen=True)
class GridSpec:
    """An M x N lattice of equal cells in a projected CRS, row 0 north and column 0 west."""

    rows: int
    cols: int
    cell_width_m: float  # east-west extent of a cell
    cell_height_m: float  # north-south extent of a cell
    crs: str  # pyproj CRS: "EPSG:326zz"/"EPSG:327zz" (UTM) or an aeqd proj string
    west_m: float  # projected x of the west edge
    north_m: float  # projected y of the north edge

    @property
    def east_m(self) -> float:
        """Projected x of the east edge."""
        return self.west_m + self.cols * self.cell_width_m

    @property
    def south_m(self) -> float:
        """Projected y of the south edge."""
        return self.north_m - self.rows * self.cell_height_m

    def to_xy(self, lat_deg: Any, lon_deg: Any) -> tuple[np.ndarray, np.ndarray]:
        """Project WGS 84 latitude/longitude to this grid's (x east, y north) in metres."""
        return project(self.crs, lat_deg, lon_deg)

    def to_latlon(self, x_m: Any, y_m: Any) -> tuple[np.ndarray, np.ndarray]:
        """Unproject (x east, y north) metres to WGS 84 (latitude, longitude) in degrees."""
        x = np.asarray(x_m, dtype=np.float64)
        y = np.asarray(y_m, dtype=np.float64)
        _, inverse = _transformers(self.crs)
        lon, lat = _transform_runs(inverse, x, y)
        return lat, lon

    def cell_of(self, x_m: Any, y_m: Any) -> tuple[np.ndarray, np.ndarray]:
        """Return the (row, col) of each point; both are -1 for points outside the lattice.

        Cells are half-open towards the east and south, except that the east and south edges of
        the lattice belong to the last column and row, so every point of the closed rectangle
        lands in exactly one cell.
        """
        flat = self.cell_index(x_m, y_m)
        return np.where(flat >= 0, flat // self.cols, -1), np.where(flat >= 0, flat % self.cols, -1)

    def cell_index(self, x_m: Any, y_m: Any) -> np.ndarray:
        """Return the flat cell index row * cols + col of each point, -1 outside the lattice."""
        x, y = np.broadcast_arrays(np.asarray(x_m, dtype=np.float64), np.asarray(y_m, dtype=np.float64))
        flat = cell_index(
            np.ascontiguousarray(x).ravel(), np.ascontiguousarray(y).ravel(), self.lattice, EDGE_TOLERANCE_M
        )
        return flat.reshape(x.shape)

    @property
    def lattice(self) -> Lattice:
        """The cells as the compiled kernels take them."""
        return Lattice(
            float(self.west_m),
            float(self.north_m),
            float(self.cell_width_m),
            float(self.cell_height_m),
            int(self.rows),
            int(self.cols),
        )

    def cell_center_xy(self, row: Any, col: Any) -> tuple[np.ndarray, np.ndarray]:
        """Return the projected (x, y) of the centre of each (row, col)."""
        r = np.asarray(row, dtype=np.float64)
        c = np.asarray(col, dtype=np.float64)
        return self.west_m + (c + 0.5) * self.cell_width_m, self.north_m - (r + 0.5) * self.cell_height_m

    def cell_center_latlon(self, row: Any, col: Any) -> tuple[np.ndarray, np.ndarray]:
        """Return the (latitude, longitude) in degrees of the centre of each (row, col)."""
        return self.to_latlon(*self.cell_center_xy(row, col))

    @classmethod
    def from_dict(cls, data: object, source: Path | str, where: str = "spec") -> GridSpec:
        """Rebuild a spec from `to_dict`'s fields read from `source`, checking every type and the CRS.

        Raises `ArtifactError` naming `source` and the key (`where`.key) that is wrong.
        """
        fields = Fields(data, source, "rerun `uwmarl grid`", where)
        sizes = {}
        for key in ("cell_width_m", "cell_height_m"):
            sizes[key] = float(fields.number(key))
            if sizes[key] <= 0:
                raise fields.error(f"{where}.{key}", sizes[key], "a positive number of metres")
        crs = fields.text("crs")
        problem = _crs_problem(crs)
        if problem:
            raise fields.error(f"{where}.crs", crs, f"a projected CRS in metres ({problem})")
        return cls(
            rows=fields.whole("rows", minimum=1),
            cols=fields.whole("cols", minimum=1),
            crs=crs,
            west_m=float(fields.number("west_m")),
            north_m=float(fields.number("north_m")),
            **sizes,
        )

    def to_dict(self) -> dict[str, Any]:
        """Return the spec as JSON-ready fields."""
        return {
            "rows": self.rows,
            "cols": self.cols,
            "cell_width_m": self.cell_width_m,
            "cell_height_m": self.cell_height_m,
            "crs": self.crs,
            "west_m": self.west_m,
            "north_m": self.north_m,
        }


def project(crs: str, lat_deg: Any, lon_deg: Any) -> tuple[np.ndarray, np.ndarray]:
    """Project WGS 84 latitude/longitude to (x east, y north) metres in `crs`."""
    forward, _ = _transformers(crs)
    return _transform_runs(
        forward, np.asarray(lon_deg, dtype=np.float64), np.asarray(lat_deg, dtype=np.float64)
    )


def project_bounds(
    crs: str, south_deg: float, west_deg: float, north_deg: float, east_deg: float
) -> tuple[float, float, float, float]:
    """Return (x_min, y_min, x_max, y_max) in `crs` covering a whole latitude/longitude box."""
    forward, _ = _transformers(crs)
    x_min, y_min, x_max, y_max = forward.transform_bounds(
        west_deg, south_deg, east_deg, north_deg, densify_pts=21
    )
    return float(x_min), float(y_min), float(x_max), float(y_max)


def _crs_problem(crs: str) -> str:
    """Why `crs` cannot carry a grid (not a CRS pyproj knows, not projected, not in metres), or ""."""
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    try:
        parsed = CRS.from_user_input(crs)
    except CRSError as exc:
        return f"pyproj cannot read it: {exc}"
    if not parsed.is_projected:
        return "it is not projected"
    units = {axis.unit_name for axis in parsed.axis_info}
    if units != {"metre"}:
        return f"its axes are in {', '.join(sorted(units))}"
    return ""


def utm_crs(lat_deg: float, lon_deg: float) -> str:
    """Return the EPSG code of the UTM zone (standard 6-degree zones) that holds a point."""
    zone = min(math.floor((lon_deg + 180.0) / 6.0) + 1, 60)
    return f"EPSG:{(32600 if lat_deg >= 0 else 32700) + zone}"


def aeqd_crs(lat_deg: float, lon_deg: float) -> str:
    """Return an azimuthal-equidistant CRS on WGS 84 centred on a point."""
    return f"+proj=aeqd +lat_0={lat_deg:.7f} +lon_0={lon_deg:.7f} +datum=WGS84 +units=m +no_defs"


@functools.lru_cache(maxsize=16)
def _transformers(crs: str) -> tuple[Transformer, Transformer]:
    """Build the forward and inverse transformers of a CRS once (they are costly to create)."""
    from pyproj import Transformer

    forward = Transformer.from_crs(_WGS84, crs, always_xy=True)
    inverse = Transformer.from_crs(crs, _WGS84, always_xy=True)
    return forward, inverse


#: Below this many points one thread is quicker than starting more.
_THREADED_MIN_POINTS = 1 << 18


def _transform_threaded(
    transformer: Transformer, a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Transform long arrays in one chunk per core: PROJ releases the GIL, and pyproj's
    Transformer is thread-safe since 3.1 (each thread gets its own PROJ object)."""
    workers = min(os.cpu_count() or 1, a.size // _THREADED_MIN_POINTS)
    if workers < 2:
        pa, pb = transformer.transform(a, b)
        return np.asarray(pa, dtype=np.float64), np.asarray(pb, dtype=np.float64)
    bounds = np.linspace(0, a.size, workers + 1).astype(np.int64)
    out_a = np.empty(a.size)
    out_b = np.empty(a.size)

    def part(k: int) -> None:
        lo, hi = bounds[k], bounds[k + 1]
        out_a[lo:hi], out_b[lo:hi] = transformer.transform(a[lo:hi], b[lo:hi])

    with concurrent.futures.ThreadPoolExecutor(workers) as pool:
        list(pool.map(part, range(workers)))
    return out_a, out_b


def _transform_runs(transformer: Transformer, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Transform (a, b) pairs, projecting each run of consecutive repeated pairs only once.

    Samples are joined to the nearest position fix, so a sensor running faster than the fix
    repeats the same position many times in a row; projection dominates gridding time.
    """
    a, b = np.broadcast_arrays(a, b)
    shape = a.shape
    a = a.ravel()
    b = b.ravel()
    # NaN != NaN, so runs of unknown positions are split: harmless, they stay NaN.
    starts = np.ones(a.size, dtype=bool)
    starts[1:] = (a[1:] != a[:-1]) | (b[1:] != b[:-1])
    head = np.flatnonzero(starts)
    pa, pb = _transform_threaded(transformer, a[head], b[head])
    lengths = np.diff(head, append=a.size)
    return (
        np.repeat(np.asarray(pa, dtype=np.float64), lengths).reshape(shape),
        np.repeat(np.asarray(pb, dtype=np.float64), lengths).reshape(shape),
    )
