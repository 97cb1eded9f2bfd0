"""Heatmaps of a grid: mean, variance, expanded reward and sample count, with the vehicles' tracks."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from uwmarl_cli.figures import new_figure, save_png
from uwmarl_cli.grid.maps import GridMaps, GridResult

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
    written = []
    for index, maps in enumerate(result.maps):
        for field, title, unit in KINDS:
            name = f"{field}.png" if len(result.maps) == 1 else f"{field}_layer{index}.png"
            fig = heatmap(
                maps, field, title, unit.format(u=variable_unit(maps.variable)), tracks, result.in_region
            )
            save_png(fig, folder / name)
            written.append({"layer": index, "kind": field, "file": name})
    return written


def variable_unit(variable: str) -> str:
    """The unit of a samples column, read from its name's suffix."""
    for suffix, unit in _UNITS.items():
        if variable.endswith(suffix):
            return unit
    return f"units of {variable}"


def heatmap(
    maps: GridMaps,
    field: str,
    title: str,
    unit: str,
    tracks: list[tuple[str, np.ndarray, np.ndarray]],
    in_region: np.ndarray,
) -> Figure:
    """One map as a figure: metre axes from the grid's south-west corner, lat/lon on the far axes."""
    from matplotlib.collections import PolyCollection
    from matplotlib.colors import LogNorm
    from matplotlib.patches import Patch
    from matplotlib.ticker import FuncFormatter, MaxNLocator

    spec = maps.spec
    width = spec.cols * spec.cell_width_m
    height = spec.rows * spec.cell_height_m
    data = getattr(maps, field).astype(np.float64)
    data = np.where(in_region, data, np.nan)
    finite = data[np.isfinite(data)]
    norm = None
    if field == "reward_expanded" and finite.size and finite.max() > finite.min():
        norm = LogNorm(vmin=float(finite.min()), vmax=float(finite.max()))
    fig = new_figure(7.0, 6.0)
    ax = fig.add_subplot()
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
    fig.colorbar(image, ax=ax, label=f"{title} ({unit})", shrink=0.85)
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
    ax.legend(handles=handles[-12:], loc="upper left", bbox_to_anchor=(0.0, -0.12), fontsize="small", ncols=2)
    ax.set_xlim(0.0, width)
    ax.set_ylim(0.0, height)
    ax.set_aspect("equal")
    ax.set_xlabel("east of the grid's west edge (m)")
    ax.set_ylabel("north of the grid's south edge (m)")
    mid_x = spec.west_m + width / 2.0
    mid_y = spec.south_m + height / 2.0
    top = ax.secondary_xaxis("top")
    top.xaxis.set_major_formatter(
        FuncFormatter(lambda v, _: f"{float(spec.to_latlon(spec.west_m + v, mid_y)[1]):.5f}")
    )
    top.xaxis.set_major_locator(MaxNLocator(4))
    top.tick_params(axis="x", labelrotation=20)
    top.set_xlabel("longitude (°E, along the middle row)")
    right = ax.secondary_yaxis("right")
    right.yaxis.set_major_formatter(
        FuncFormatter(lambda v, _: f"{float(spec.to_latlon(mid_x, spec.south_m + v)[0]):.5f}")
    )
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
