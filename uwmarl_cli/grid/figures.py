"""Heatmaps of a grid: mean, variance, expanded reward and sample count, with the vehicles' tracks."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from uwmarl_cli.figures import TRACK_STYLES, new_figure, outline, save_png
from uwmarl_cli.grid.maps import GridMaps, GridResult
from uwmarl_cli.grid.spec import GridSpec
from uwmarl_cli.units import cell_size

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

#: (GridMaps field, title, colour map); perceptually uniform maps that read in greyscale too.
KINDS = (
    ("mean", "mean", "viridis"),
    ("var", "variance", "cividis"),
    ("reward_expanded", "expanded reward 100^√var", "cividis"),
    ("count", "sample count", "viridis"),
)
_CMAPS = {field: cmap for field, _, cmap in KINDS}
#: Unit of a variable from the suffix of its column name (`temperature_c` is in degC).
_UNITS = {"_c": "°C", "_us_cm": "µS/cm", "_ntu": "NTU", "_mg_l": "mg/L", "_psu": "PSU", "_pct": "%"}
#: Tracks are drawn from at most this many points per vehicle: enough for the eye, fast to draw.
_TRACK_POINTS = 4000
_UNOBSERVED = "#d9d9d9"
#: A colour scale turns logarithmic only when its values span at least this ratio (a decade).
LOG_SCALE_RATIO = 10.0


def save_heatmaps(result: GridResult, samples: pd.DataFrame, folder: Path) -> list[dict[str, Any]]:
    """Write every heatmap of every layer into `folder`; return what was written, for grid.json."""
    written = []
    for h in heatmaps(result, samples):
        save_png(h.figure, folder / h.file)
        written.append({"layer": h.layer, "kind": h.kind, "file": h.file})
    return written


@dataclasses.dataclass(frozen=True)
class Heatmap:
    """One layer's map of one kind, and the file it is saved as."""

    layer: int
    kind: str
    file: str
    figure: Figure


def heatmaps(result: GridResult, samples: pd.DataFrame) -> Iterator[Heatmap]:
    """Every heatmap of every layer, drawn one at a time; the layers of one kind share one colour scale."""
    tracks = _tracks(result, samples)
    unobserved = any(bool((result.in_region & ~m.observed).any()) for m in result.maps)
    entries = len(tracks) + 2 * bool(tracks) + unobserved + (not result.in_region.all())
    longest = max(
        len(line) for m in result.maps for _, title, _ in KINDS for line in _title(m, title).split("\n")
    )
    layout = heatmap_layout(result.spec, entries, longest)
    for field, title, _ in KINDS:
        limits = color_limits([getattr(m, field) for m in result.maps], result.in_region)
        for index, maps in enumerate(result.maps):
            name = f"{field}.png" if len(result.maps) == 1 else f"{field}_layer{index}.png"
            shown = [t for t in (_in_layer(t, maps.layer) for t in tracks) if t is not None]
            yield Heatmap(
                index, field, name, heatmap(maps, field, title, shown, result.in_region, layout, limits)
            )


def color_limits(fields: list[np.ndarray], in_region: np.ndarray) -> tuple[float, float] | None:
    """The (lowest, highest) finite value inside the region over every layer's map of one kind."""
    values = np.concatenate([np.asarray(f, dtype=np.float64)[in_region] for f in fields])
    values = values[np.isfinite(values)]
    return (float(values.min()), float(values.max())) if values.size else None


def field_unit(field: str, variable: str, logarithmic: bool) -> str:
    """The colour bar's unit of a map kind: the variable's, its square, samples or none."""
    if field == "var":
        return variance_unit(variable)
    if field == "count":
        return "samples"
    if field == "reward_expanded":
        return "dimensionless, log scale" if logarithmic else "dimensionless"
    return variable_unit(variable)


@dataclasses.dataclass(frozen=True)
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
_LEFT_IN, _RIGHT_IN, _TOP_IN, _BOTTOM_IN = 1.0, 2.45, 1.1, 0.65
_LEGEND_ROW_IN = 0.22
#: Tick labels are 10 pt: a character is about 0.6 of that wide; labels keep this gap between them.
_CHAR_IN = 0.6 * 10 / 72
_TICK_GAP_IN = 0.2
_LINE_IN = 10 / 72 * 1.4
#: The title (12 pt) is at most this many characters on a line; the figure widens to fit it.
_TITLE_CHAR_IN = 0.6 * 12 / 72


def heatmap_layout(spec: GridSpec, legend_entries: int, title_chars: int = 44) -> HeatmapLayout:
    """The layout of a grid's heatmaps with `legend_entries` legend entries in two columns (at most 12)."""
    width_m, height_m = spec.cols * spec.cell_width_m, spec.rows * spec.cell_height_m
    # Equal metres on both axes; a very elongated grid keeps a readable short side.
    scale = _MAP_IN / max(width_m, height_m)
    map_w, map_h = max(width_m * scale, 1.2), max(height_m * scale, 1.2)
    legend_h = (math.ceil(min(legend_entries, 12) / 2) + 0.6) * _LEGEND_ROW_IN
    fig_w = max(_LEFT_IN + map_w + _RIGHT_IN, title_chars * _TITLE_CHAR_IN + 0.4)
    left = _LEFT_IN + (fig_w - (_LEFT_IN + map_w + _RIGHT_IN)) / 2
    fig_h = _BOTTOM_IN + legend_h + map_h + _TOP_IN
    bottom = _BOTTOM_IN + legend_h
    # Round longitudes along the middle row and latitudes along the middle column, placed where
    # they fall in metres: one projection for all ticks instead of one per tick label per draw.
    mid_x, mid_y = spec.west_m + width_m / 2.0, spec.south_m + height_m / 2.0
    lat, lon = spec.to_latlon(
        [spec.west_m, spec.east_m, mid_x, mid_x], [mid_y, mid_y, spec.south_m, spec.north_m]
    )

    def lon_at(degrees: np.ndarray) -> np.ndarray:
        x, _ = spec.to_xy(np.full(degrees.size, (lat[0] + lat[1]) / 2.0), degrees)
        return np.asarray(x - spec.west_m)

    def lat_at(degrees: np.ndarray) -> np.ndarray:
        _, y = spec.to_xy(degrees, np.full(degrees.size, (lon[2] + lon[3]) / 2.0))
        return np.asarray(y - spec.south_m)

    return HeatmapLayout(
        size_in=(fig_w, fig_h),
        map_rect=(left / fig_w, bottom / fig_h, map_w / fig_w, map_h / fig_h),
        colorbar_rect=((left + map_w + 1.2) / fig_w, bottom / fig_h, 0.18 / fig_w, map_h / fig_h),
        legend_anchor=(left / fig_w, (legend_h + 0.1) / fig_h),
        lon_ticks=degree_ticks(float(lon[0]), float(lon[1]), lon_at, width_m, map_w / width_m, across=True),
        lat_ticks=degree_ticks(
            float(lat[2]), float(lat[3]), lat_at, height_m, map_h / height_m, across=False
        ),
    )


def degree_ticks(
    low: float, high: float, place: Any, extent_m: float, in_per_m: float, across: bool
) -> tuple[tuple[float, ...], tuple[str, ...]]:
    """As many round degree ticks on an axis as fit without their labels touching, and their labels.

    `place` turns degrees into metres along the axis; labels run `across` it (longitudes along the
    top) or stack along it (latitudes on the right). Each label has the decimals its step needs.
    """
    from matplotlib.ticker import MaxNLocator

    best: tuple[tuple[float, ...], tuple[str, ...]] = ((), ())
    for bins in (6, 5, 4, 3, 2, 1):
        degrees = np.asarray(MaxNLocator(bins).tick_values(low, high))
        at = place(degrees)
        keep = (at >= 0.0) & (at <= extent_m)
        degrees, at = degrees[keep], at[keep]
        labels = _degree_labels(degrees)
        size_in = (max(map(len, labels), default=0) * _CHAR_IN) if across else _LINE_IN
        if degrees.size <= 1 or np.diff(at).min() * in_per_m >= size_in + _TICK_GAP_IN:
            best = (tuple(at.tolist()), labels)
            break
    return best


def _degree_labels(degrees: np.ndarray) -> tuple[str, ...]:
    """Degrees written with the fewest decimals (at least four) that keep each tick exact."""
    step = float(np.diff(degrees).min()) if degrees.size > 1 else 1e-4
    decimals = next(d for d in range(4, 10) if np.all(np.abs(np.round(degrees, d) - degrees) < step * 1e-3))
    return tuple(f"{d:.{decimals}f}" for d in degrees)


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
    tracks: list[Track],
    in_region: np.ndarray,
    layout: HeatmapLayout | None = None,
    limits: tuple[float, float] | None = None,
) -> Figure:
    """One map as a figure: north up, metre axes from the grid's south-west corner, lat/lon on the far axes.

    `limits` fixes the colour scale (shared by the panels compared with this one); the scale is
    logarithmic only for an expanded reward spanning a decade or more.
    """
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import LogNorm, Normalize
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    spec = maps.spec
    unobserved = in_region & ~maps.observed
    entries = len(tracks) + 2 * bool(tracks) + bool(unobserved.any()) + (not in_region.all())
    layout = layout or heatmap_layout(spec, entries)
    width = spec.cols * spec.cell_width_m
    height = spec.rows * spec.cell_height_m
    data = np.where(in_region, getattr(maps, field).astype(np.float64), np.nan)
    low, high = limits or color_limits([data], in_region) or (0.0, 1.0)
    logarithmic = field == "reward_expanded" and low > 0 and high / low >= LOG_SCALE_RATIO
    norm = LogNorm(low, high) if logarithmic else Normalize(low, high)
    fig = new_figure(*layout.size_in)
    fig.set_layout_engine("none")  # the layout is fixed: see HeatmapLayout
    ax = fig.add_axes(layout.map_rect)
    ax.set_facecolor(_UNOBSERVED)
    image = ax.imshow(
        np.ma.masked_invalid(data),
        extent=(0.0, width, 0.0, height),
        origin="upper",  # row 0 is the north edge
        cmap=_CMAPS.get(field, "viridis"),
        norm=norm,
        interpolation="nearest",
    )
    unit = field_unit(field, maps.variable, logarithmic)
    fig.colorbar(image, cax=fig.add_axes(layout.colorbar_rect), label=f"{title} ({unit})")
    ax.add_collection(
        PolyCollection(
            _cell_boxes(maps, unobserved), facecolors="none", edgecolors="#737373", hatch="///", linewidths=0
        )
    )
    ax.add_collection(PolyCollection(_cell_boxes(maps, ~in_region), facecolors="white", edgecolors="none"))
    handles: list[Any] = []
    for track in tracks:
        vehicle, x, y = track.vehicle, track.x_m, track.y_m
        color, style = TRACK_STYLES[track.style % len(TRACK_STYLES)]
        placed = np.flatnonzero(np.isfinite(x))
        (line,) = ax.plot(
            x, y, color=color, linestyle=style, linewidth=0.9, label=vehicle, path_effects=outline(1.8)
        )
        for end, marker in ((placed[0], "^"), (placed[-1], "s")):
            ax.plot(x[end], y[end], marker=marker, markersize=6, color=color, markeredgecolor="black")
        handles.append(line)
    if tracks:
        handles += [
            Line2D([], [], marker=marker, markersize=6, color="white", markeredgecolor="black", linestyle="none",
                   label=f"where each track {what}")
            for marker, what in (("^", "starts"), ("s", "ends"))
        ]  # fmt: skip
    if unobserved.any():
        handles.append(
            Patch(facecolor=_UNOBSERVED, edgecolor="#737373", hatch="///",
                  label=f"unobserved (< {maps.min_samples} samples)")
        )  # fmt: skip
    if not in_region.all():
        handles.append(Patch(facecolor="white", edgecolor="#737373", label="outside the region"))
    if handles:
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
    ax.annotate(
        "N", xy=(0.07, 0.97), xytext=(0.07, 0.82), xycoords="axes fraction", ha="center", va="center",
        fontsize=11, fontweight="bold", color="white", path_effects=outline(),
        arrowprops={"arrowstyle": "-|>", "color": "white", "path_effects": outline()},
    )  # fmt: skip
    top = ax.secondary_xaxis("top")
    top.set_xticks(*layout.lon_ticks)
    top.set_xlabel("longitude (°E, along the middle row)")
    right = ax.secondary_yaxis("right")
    right.set_yticks(*layout.lat_ticks)
    right.set_ylabel("latitude (°N, along the middle column)")
    fig.suptitle(_title(maps, title), y=1 - 0.08 / layout.size_in[1], va="top")
    return fig


def _title(maps: GridMaps, title: str) -> str:
    """A heatmap's two-line title: what it maps at which depth, then the grid."""
    spec = maps.spec
    if maps.layer is None:
        layer = "all depths"
    elif math.isinf(maps.layer[1]):
        layer = f"depth {maps.layer[0]:g} m and deeper"
    else:
        layer = f"depth {maps.layer[0]:g}–{maps.layer[1]:g} m"
    return (
        f"{maps.variable}: {title}, {layer}\n"
        f"{spec.rows} × {spec.cols} cells of {cell_size(spec.cell_width_m, spec.cell_height_m)}"
    )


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


@dataclasses.dataclass(frozen=True)
class Track:
    """A vehicle's path in figure metres, NaN where it leaves the layer drawn; `style` indexes TRACK_STYLES."""

    vehicle: str
    x_m: np.ndarray
    y_m: np.ndarray
    depth_m: np.ndarray
    style: int


def _tracks(result: GridResult, samples: pd.DataFrame) -> list[Track]:
    """Each vehicle's path in figure metres, time-ordered and thinned to a drawable size."""
    spec = result.spec
    tracks = []
    for style, (vehicle, group) in enumerate(samples.groupby("vehicle", sort=True)):
        ordered = group.sort_values("time_ns", kind="stable")
        step = max(1, len(ordered) // _TRACK_POINTS)
        lat = ordered["lat_deg"].to_numpy(dtype=np.float64)[::step]
        lon = ordered["lon_deg"].to_numpy(dtype=np.float64)[::step]
        depth = ordered["depth_m"].to_numpy(dtype=np.float64, na_value=np.nan)[::step]
        placed = np.isfinite(lat) & np.isfinite(lon)
        if not placed.any():
            continue
        x, y = spec.to_xy(lat[placed], lon[placed])
        tracks.append(Track(str(vehicle), x - spec.west_m, y - spec.south_m, depth[placed], style))
    return tracks


def _in_layer(track: Track, layer: tuple[float, float] | None) -> Track | None:
    """The part of a track within a depth layer (the line breaks where it leaves); None if it never enters."""
    if layer is None:
        return track
    inside = (track.depth_m >= layer[0]) & (track.depth_m < layer[1])
    if not inside.any():
        return None
    return dataclasses.replace(
        track, x_m=np.where(inside, track.x_m, np.nan), y_m=np.where(inside, track.y_m, np.nan)
    )
