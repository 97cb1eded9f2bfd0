"""From a samples table to one set of per-cell maps per depth layer (docs/design.md §5)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from uwmarl_cli.errors import ConfigError, OptionError
from uwmarl_cli.grid._kernels import mark_crossed_cells
from uwmarl_cli.grid.options import DEFAULT_SHAPE, GridOptions, Projection
from uwmarl_cli.grid.region import Region
from uwmarl_cli.grid.spec import GridSpec, aeqd_crs, project, project_bounds, utm_crs
from uwmarl_cli.grid.stats import CellStats, cell_stats

if TYPE_CHECKING:
    import pandas as pd

#: A guard against a typo in the cell size allocating gigabytes.
MAX_CELLS = 1_000_000
#: A polygon's edges are straight in latitude/longitude, not in metres: cut into pieces this
#: short, an edge's projected image strays from the straight pieces by micrometres.
_EDGE_PIECE_M = 10.0


@dataclass(frozen=True)
class GridMaps:
    """One depth layer's per-cell maps, each (rows, cols); stats are NaN where unobserved."""

    spec: GridSpec
    variable: str
    ddof: int
    min_samples: int
    layer: tuple[float, float] | None  # depth bounds in m, None = all depths
    count: np.ndarray  # int64
    mean: np.ndarray
    var: np.ndarray
    std: np.ndarray
    min: np.ndarray
    max: np.ndarray
    observed: np.ndarray  # bool: count >= min_samples (and some of the cell is in the region)
    reward_raw: np.ndarray  # = var
    reward_expanded: np.ndarray  # = 100 ** sqrt(var)


@dataclass(frozen=True)
class GridResult:
    """The grid, its per-layer maps, which cells the region keeps, and where the samples went."""

    spec: GridSpec
    maps: tuple[GridMaps, ...]
    in_region: np.ndarray  # (rows, cols) bool: some of the cell lies in the region
    samples_total: int
    samples_inside: int
    samples_outside_region: int
    samples_no_position: int
    samples_no_value: int
    samples_no_layer: int
    warnings: tuple[str, ...] = ()  # what the data cannot support (cells finer than the positions)


def highest_variance_cell(maps: GridMaps) -> tuple[int, int] | None:
    """Return the (row, col) of the observed cell with the largest variance, or None."""
    if not maps.observed.any():
        return None
    flat = int(np.nanargmax(np.where(maps.observed, maps.var, -np.inf)))
    return divmod(flat, maps.spec.cols)


def expand_reward(var: np.ndarray) -> np.ndarray:
    """The paper's expanded reward 100 ** sqrt(var), which widens gaps between small variances."""
    with np.errstate(over="ignore"):
        return np.power(100.0, np.sqrt(var))


def grid_samples(samples: pd.DataFrame, options: GridOptions, region: Region | None = None) -> GridResult:
    """Put samples (the samples-table schema) on a metric grid and compute each cell's maps.

    Without a region the grid spans the samples' extent. With one, the cells keep the lattice's
    geometry (they may reach past the region's edge) but only the samples the region itself
    contains are used; the others are counted as outside it.
    """
    if options.variable not in samples.columns:
        raise ConfigError(f"samples have no column {options.variable!r}")
    lat = samples["lat_deg"].to_numpy(dtype=np.float64)
    lon = samples["lon_deg"].to_numpy(dtype=np.float64)
    values = samples[options.variable].to_numpy(dtype=np.float64, na_value=np.nan)
    has_position = np.isfinite(lat) & np.isfinite(lon)
    has_value = has_position & np.isfinite(values)
    if not has_value.any():
        raise ConfigError(
            f"no samples with a position and a {options.variable} value (of {len(samples)} samples)"
        )
    crs = grid_crs(options, region, lat[has_value], lon[has_value])
    x, y = project(crs, lat, lon)
    spec = make_spec(options, region, crs, x[has_value], y[has_value])
    in_region = region_mask(spec, region)
    n_cells = spec.rows * spec.cols
    cell = spec.cell_index(x, y)
    del x, y  # 160 MB per 10 M samples
    in_cell = has_value & (cell >= 0)
    if region is not None:
        in_cell[in_cell] = region.contains(lat[in_cell], lon[in_cell])
    layers = options.layers
    used = in_cell
    if options.depth_layers:
        depth = samples["depth_m"].to_numpy(dtype=np.float64, na_value=np.nan)
        layer = np.searchsorted(np.asarray(options.depth_layers), depth, side="right") - 1
        layer[~np.isfinite(depth)] = -1
        used = in_cell & (layer >= 0)
        cell += layer * n_cells  # layers are stacked one grid after another
    cell[~used] = -1
    stats = cell_stats(cell, values, n_cells * len(layers), options.ddof)
    maps = tuple(_layer_maps(spec, options, bounds, stats, i, in_region) for i, bounds in enumerate(layers))
    total = len(samples)
    result = GridResult(
        spec=spec,
        maps=maps,
        in_region=in_region,
        samples_total=total,
        samples_inside=int(used.sum()),
        samples_outside_region=int((has_value & ~in_cell).sum()),
        samples_no_position=int((~has_position).sum()),
        samples_no_value=int((has_position & ~has_value).sum()),
        samples_no_layer=int(in_cell.sum()) - int(used.sum()),
    )
    if result.samples_inside == 0:
        raise ConfigError(
            f"no samples inside the region (of {total} samples: {result.samples_outside_region} "
            f"outside it, {result.samples_no_layer} outside the depth layers)"
        )
    return result


def grid_crs(options: GridOptions, region: Region | None, lat_deg: np.ndarray, lon_deg: np.ndarray) -> str:
    """The projected CRS: UTM zone or aeqd centred on the region, or on the samples' extent."""
    if region is not None:
        center_lat, center_lon = region.center_latlon
    else:
        center_lat = (float(lat_deg.min()) + float(lat_deg.max())) / 2.0
        center_lon = (float(lon_deg.min()) + float(lon_deg.max())) / 2.0
    return (
        utm_crs(center_lat, center_lon) if options.projection == Projection.UTM else aeqd_crs(center_lat, center_lon)
    )


def make_spec(
    options: GridOptions, region: Region | None, crs: str, x_m: np.ndarray, y_m: np.ndarray
) -> GridSpec:
    """Lay the grid over the region, or over the extent of the samples' projected (x, y)."""
    if region is not None:
        x_min, y_min, x_max, y_max = project_bounds(
            crs, region.south_deg, region.west_deg, region.north_deg, region.east_deg
        )
        what = "the region"
    else:
        x_min, x_max, y_min, y_max = float(x_m.min()), float(x_m.max()), float(y_m.min()), float(y_m.max())
        what = "the samples' extent"
    width, height = x_max - x_min, y_max - y_min
    if not (width > 0 and height > 0):
        raise ConfigError(
            f"empty region: {what} is {width:.3f} m x {height:.3f} m; give a region (a box or a region file)"
        )
    if options.cell_size_m is not None:
        size = options.cell_size_m
        if width < size and height < size:
            raise OptionError(
                "cell_size_m",
                f"{size:g}",
                f"{what} ({width:.2f} m x {height:.2f} m) is smaller than one {size:g} m cell; choose smaller cells",
            )
        # The grid starts at the north-west corner and grows east and south to cover the region.
        cols = max(1, math.ceil(width / size - 1e-9))
        rows = max(1, math.ceil(height / size - 1e-9))
        cell_width = cell_height = size
    else:
        rows = options.rows or DEFAULT_SHAPE
        cols = options.cols or DEFAULT_SHAPE
        cell_width, cell_height = width / cols, height / rows
    if rows * cols > MAX_CELLS:
        raise ConfigError(f"a {rows} x {cols} grid has more than {MAX_CELLS} cells; choose larger cells")
    return GridSpec(rows, cols, cell_width, cell_height, crs, x_min, y_max)


def region_mask(spec: GridSpec, region: Region | None) -> np.ndarray:
    """Return (rows, cols) bool: the cells with any part inside the region's polygons (all for a box).

    A cell the polygons' boundary does not pass through lies wholly inside or wholly outside
    them, and its centre says which; a cell the boundary passes through is partly inside.
    """
    if region is None or not region.polygons:
        return np.ones((spec.rows, spec.cols), dtype=bool)
    row, col = np.indices((spec.rows, spec.cols))
    mask = region.contains(*spec.cell_center_latlon(row, col)).ravel()
    for ring in (ring for polygon in region.polygons for ring in polygon):
        x, y = _edges_xy(spec, ring)
        mark_crossed_cells(x, y, spec.lattice, mask)
    return mask.reshape(spec.rows, spec.cols)


def _edges_xy(spec: GridSpec, ring: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A closed (lon, lat) ring in projected metres, each edge cut into pieces of at most `_EDGE_PIECE_M`."""
    x, y = spec.to_xy(ring[:, 1], ring[:, 0])
    pieces = np.maximum(np.ceil(np.hypot(np.diff(x), np.diff(y)) / _EDGE_PIECE_M), 1).astype(np.int64)
    edge = np.repeat(np.arange(pieces.size), pieces)
    step = (np.arange(edge.size) - np.repeat(np.cumsum(pieces) - pieces, pieces)) / pieces[edge]
    lon = np.append(ring[edge, 0] + step * (ring[edge + 1, 0] - ring[edge, 0]), ring[-1, 0])
    lat = np.append(ring[edge, 1] + step * (ring[edge + 1, 1] - ring[edge, 1]), ring[-1, 1])
    return spec.to_xy(lat, lon)


def _layer_maps(
    spec: GridSpec,
    options: GridOptions,
    layer: tuple[float, float] | None,
    stats: CellStats,
    index: int,
    in_region: np.ndarray,
) -> GridMaps:
    """Slice layer `index` out of the flat per-(layer, cell) statistics and mask unobserved cells."""
    n = spec.rows * spec.cols
    part = slice(index * n, (index + 1) * n)
    shape = (spec.rows, spec.cols)
    count = stats.count[part].reshape(shape)
    observed = (count >= options.min_samples) & in_region

    def masked(a: np.ndarray) -> np.ndarray:
        return np.where(observed, a[part].reshape(shape), np.nan)

    var = masked(stats.var)
    return GridMaps(
        spec=spec,
        variable=options.variable,
        ddof=options.ddof,
        min_samples=options.min_samples,
        layer=layer,
        count=count,
        mean=masked(stats.mean),
        var=var,
        std=np.sqrt(var),
        min=masked(stats.min),
        max=masked(stats.max),
        observed=observed,
        reward_raw=var.copy(),
        reward_expanded=expand_reward(var),
    )
