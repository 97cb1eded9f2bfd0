"""Heatmaps of a grid: mean, variance, expanded reward and sample count, with the vehicles' tracks."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from uwmarl_cli.figures import new_figure, save_png
from uwmarl_cli.grid.maps import GridMaps, GridResult
from uwmarl_cli.grid.spec import GridSpec

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

#: (GridMaps field, title, unit template); "{u}" is the variable's unit.
KINDS = (
    ("mean", "mean", "{u}"),
    ("var", "variance", "({u})²"),
    ("reward_expanded", "expanded reward 100^√var", "dimensionless, log scale"),
    ("count", "sample count", "samples"),
)
#: Unit of a variable from the suffix of its column name (`temperature_c` is in degC).
_UNITS = {"_c": "°C", "_us_cm": "µS/cm", "_ntu": "NTU", "_mg_l": "mg/L", "_psu": "PSU", "_pct": "%"}
#: Tracks are drawn from at most this many points per vehicle: enough for the eye, fast to draw.
_TRACK_POINTS = 4000
_UNOBSERVED = "#d9d9d9"


def save_heatmaps(result: GridResult, samples: pd.DataFrame, folder: Path) -> list[dict[str, Any]]:
    """Write every heatmap of every layer into `folder`; return what was written, for grid.json."""
    tracks = _tracks(result, samples)
    layout = heatmap_layout(result.spec, len(tracks) + 1 + (not result.in_region.all()))
    written = []
    for index, maps in enumerate(result.maps):
        for field, title, unit in KINDS:
            name = f"{field}.png" if len(result.maps) == 1 else f"{field}_layer{index}.png"
            unit_text = unit.format(u=variable_unit(maps.variable))
            save_png(heatmap(maps, field, title, unit_text, tracks, result.in_region, layout), folder / name)
            written.append({"layer": index, "kind": field, "file": name})
    return written


@dataclass(frozen=True)
class HeatmapLayout:
    """Where a grid's heatmaps put their parts, worked out once for all of them (inches and metres).

    A fixed layout draws each figure once; matplotlib's constrained layout measures every text's
    extent on each draw, which took most of a heatmap's time.
    """

    size_in: tuple[float, float]
    map_rect: tuple[float, float, float, float]  # figure fractions: left, bottom, width, height
    colorbar_rect: tuple[float, float, float, float]
    legend_anchor: tuple[float, float]  # figure fractions of the legend's upper-left corner
    lon_ticks: tuple[tuple[float, ...], tuple[str, ...]]  # x (m from the west edge), label
    lat_ticks: tuple[tuple[float, ...], tuple[str, ...]]  # y (m from the south edge), label


#: The map's longer side, and the margins around it for ticks, labels, title and colour bar (inches).
_MAP_IN = 4.6
_LEFT_IN, _RIGHT_IN, _TOP_IN, _BOTTOM_IN = 1.0, 2.45, 1.3, 0.65
_LEGEND_ROW_IN = 0.22


def heatmap_layout(spec: GridSpec, legend_entries: int) -> HeatmapLayout:
    """The layout of a grid's heatmaps with `legend_entries` legend entries in two columns (at most 12)."""
    from matplotlib.ticker import MaxNLocator

    width_m, height_m = spec.cols * spec.cell_width_m, spec.rows * spec.cell_height_m
    # Equal metres on both axes; a very elongated grid keeps a readable short side.
    scale = _MAP_IN / max(width_m, height_m)
    map_w, map_h = max(width_m * scale, 1.2), max(height_m * scale, 1.2)
    legend_h = (math.ceil(min(legend_entries, 12) / 2) + 0.6) * _LEGEND_ROW_IN
    fig_w = _LEFT_IN + map_w + _RIGHT_IN
    fig_h = _BOTTOM_IN + legend_h + map_h + _TOP_IN
    bottom = _BOTTOM_IN + legend_h
    # Round longitudes along the middle row and latitudes along the middle column, placed where
    # they fall in metres: one projection for all ticks instead of one per tick label per draw.
    mid_x, mid_y = spec.west_m + width_m / 2.0, spec.south_m + height_m / 2.0
    lat, lon = spec.to_latlon(
        [spec.west_m, spec.east_m, mid_x, mid_x], [mid_y, mid_y, spec.south_m, spec.north_m]
    )
    lons = np.asarray(MaxNLocator(4).tick_values(lon[0], lon[1]))
    lats = np.asarray(MaxNLocator(6).tick_values(lat[2], lat[3]))
    x, _ = spec.to_xy(np.full(lons.size, (lat[0] + lat[1]) / 2.0), lons)
    _, y = spec.to_xy(lats, np.full(lats.size, (lon[2] + lon[3]) / 2.0))
    return HeatmapLayout(
        size_in=(fig_w, fig_h),
        map_rect=(_LEFT_IN / fig_w, bottom / fig_h, map_w / fig_w, map_h / fig_h),
        colorbar_rect=((_LEFT_IN + map_w + 1.2) / fig_w, bottom / fig_h, 0.18 / fig_w, map_h / fig_h),
        legend_anchor=(_LEFT_IN / fig_w, (legend_h + 0.1) / fig_h),
        lon_ticks=_ticks(x - spec.west_m, lons, width_m),
        lat_ticks=_ticks(y - spec.south_m, lats, height_m),
    )


def _ticks(
    at_m: np.ndarray, degrees: np.ndarray, extent_m: float
) -> tuple[tuple[float, ...], tuple[str, ...]]:
    """The ticks that fall on the map (within [0, extent_m]) as positions and labels."""
    keep = (at_m >= 0.0) & (at_m <= extent_m)
    return tuple(at_m[keep].tolist()), tuple(f"{d:.6f}" for d in degrees[keep])


def variable_unit(variable: str) -> str:
    """The unit of a samples column, read from its name's suffix."""
    for suffix, unit in _UNITS.items():
        if variable.endswith(suffix):
            return unit
    return f"units of {variable}"


def variance_unit(variable: str) -> str:
    """The unit of a column's variance: °C², (µS/cm)², (units of x)²."""
    unit = variable_unit(variable)
    return f"{unit}²" if unit.isalnum() or unit in ("°C", "%") else f"({unit})²"


def heatmap(
    maps: GridMaps,
    field: str,
    title: str,
    unit: str,
    tracks: list[tuple[str, np.ndarray, np.ndarray]],
    in_region: np.ndarray,
    layout: HeatmapLayout | None = None,
) -> Figure:
    """One map as a figure: metre axes from the grid's south-west corner, lat/lon on the far axes."""
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import LogNorm
    from matplotlib.patches import Patch

    spec = maps.spec
    layout = layout or heatmap_layout(spec, len(tracks) + 1 + (not in_region.all()))
    width = spec.cols * spec.cell_width_m
    height = spec.rows * spec.cell_height_m
    data = getattr(maps, field).astype(np.float64)
    data = np.where(in_region, data, np.nan)
    finite = data[np.isfinite(data)]
    norm = None
    if field == "reward_expanded" and finite.size and finite.max() > finite.min():
        norm = LogNorm(vmin=float(finite.min()), vmax=float(finite.max()))
    fig = new_figure(*layout.size_in)
    fig.set_layout_engine("none")  # the layout is fixed: see HeatmapLayout
    ax = fig.add_axes(layout.map_rect)
    ax.set_facecolor(_UNOBSERVED)
    cmap = "viridis" if field == "count" else "magma"
    image = ax.imshow(
        np.ma.masked_invalid(data),
        extent=(0.0, width, 0.0, height),
        origin="upper",  # row 0 is the north edge
        cmap=cmap,
        norm=norm,
        interpolation="nearest",
    )
    fig.colorbar(image, cax=fig.add_axes(layout.colorbar_rect), label=f"{title} ({unit})")
    unobserved = in_region & ~maps.observed
    ax.add_collection(
        PolyCollection(
            _cell_boxes(maps, unobserved), facecolors="none", edgecolors="#737373", hatch="///", linewidths=0
        )
    )
    ax.add_collection(PolyCollection(_cell_boxes(maps, ~in_region), facecolors="white", edgecolors="none"))
    for vehicle, x, y in tracks:
        ax.plot(x, y, linewidth=0.8, alpha=0.9, label=vehicle)
    handles, _ = ax.get_legend_handles_labels()
    handles.append(
        Patch(
            facecolor=_UNOBSERVED,
            edgecolor="#737373",
            hatch="///",
            label=f"unobserved (< {maps.min_samples} samples)",
        )
    )
    if not in_region.all():
        handles.append(Patch(facecolor="white", edgecolor="#737373", label="outside the region"))
    fig.legend(
        handles=handles[-12:],
        loc="upper left",
        bbox_to_anchor=layout.legend_anchor,
        fontsize="small",
        ncols=2,
    )
    ax.set_xlim(0.0, width)
    ax.set_ylim(0.0, height)
    ax.set_aspect("equal")
    ax.set_xlabel("east of the grid's west edge (m)")
    ax.set_ylabel("north of the grid's south edge (m)")
    top = ax.secondary_xaxis("top")
    top.set_xticks(*layout.lon_ticks)
    top.tick_params(axis="x", labelrotation=20)
    top.set_xlabel("longitude (°E, along the middle row)")
    right = ax.secondary_yaxis("right")
    right.set_yticks(*layout.lat_ticks)
    right.set_ylabel("latitude (°N, along the middle column)")
    layer = "all depths" if maps.layer is None else f"depth {maps.layer[0]:g}–{maps.layer[1]:g} m"
    ax.set_title(
        f"{maps.variable}: {title}, {layer}\n{spec.rows} × {spec.cols} cells of "
        f"{spec.cell_width_m:.2f} m × {spec.cell_height_m:.2f} m"
    )
    return fig


def _cell_boxes(maps: GridMaps, mask: np.ndarray) -> list[np.ndarray]:
    """The (4, 2) corner boxes, in figure metres, of the cells where `mask` is true."""
    spec = maps.spec
    row, col = np.nonzero(mask)
    x0 = col * spec.cell_width_m
    y0 = (spec.rows - row - 1) * spec.cell_height_m
    x1 = x0 + spec.cell_width_m
    y1 = y0 + spec.cell_height_m
    corners = np.stack([np.stack(p, axis=1) for p in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))], axis=1)
    return list(corners)


def _tracks(result: GridResult, samples: pd.DataFrame) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Each vehicle's path in figure metres, time-ordered and thinned to a drawable size."""
    spec = result.spec
    tracks = []
    for vehicle, group in samples.groupby("vehicle", sort=True):
        ordered = group.sort_values("time_ns", kind="stable")
        step = max(1, len(ordered) // _TRACK_POINTS)
        lat = ordered["lat_deg"].to_numpy(dtype=np.float64)[::step]
        lon = ordered["lon_deg"].to_numpy(dtype=np.float64)[::step]
        x, y = spec.to_xy(lat, lon)
        tracks.append((str(vehicle), x - spec.west_m, y - spec.south_m))
    return tracks
