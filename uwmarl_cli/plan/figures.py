"""The plan's figures and the final global map reconstructed from every sample."""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from uwmarl_cli.figures import new_figure
from uwmarl_cli.grid import GridMaps, GridSpec
from uwmarl_cli.grid.figures import heatmap_layout, variable_unit
from uwmarl_cli.marl.params import RewardKind
from uwmarl_cli.plan.fleet import Vehicle
from uwmarl_cli.plan.roi import Roi
from uwmarl_cli.plan.route import Route, layer_samples
from uwmarl_cli.plan.survey import WHOLE_GRID

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

#: Points of the final map along its longer side: fine next to a 4 x 4 grid, quick to interpolate.
FINAL_MAP_POINTS = 120
#: Colour-blind-safe line colours (Okabe–Ito) that read on the cividis and viridis maps.
_TRACK_COLOURS = ("#E69F00", "#CC79A7", "#D55E00", "#56B4E9", "#F0E442", "#009E73")
#: At most this many waypoint numbers per route (the first, the last and evenly between).
_WAYPOINT_LABELS = 25
#: Samples at the same spot (a fast sensor on a slow position fix) are averaged first; 1 cm.
_SPOT_M = 0.01


@dataclass(frozen=True)
class FinalMap:
    """The variable interpolated (linear, inside the samples' convex hull) on a regular mesh."""

    variable: str
    x_m: np.ndarray  # (ny, nx) projected metres
    y_m: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    value: np.ndarray  # NaN outside the samples' hull

    def parquet(self) -> bytes:
        """One row per mesh point: x_m, y_m, lat_deg, lon_deg and the variable."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.table(
            {
                "x_m": self.x_m.ravel(),
                "y_m": self.y_m.ravel(),
                "lat_deg": self.lat_deg.ravel(),
                "lon_deg": self.lon_deg.ravel(),
                self.variable: self.value.ravel(),
            }
        )
        sink = pa.BufferOutputStream()
        pq.write_table(table, sink)
        return bytes(sink.getvalue().to_pybytes())


def final_map(samples: pd.DataFrame, maps: GridMaps) -> FinalMap:
    """Interpolate every sample of the grid's variable (and layer) over the grid's extent."""
    from scipy.interpolate import griddata

    spec = maps.spec
    x, y, values = layer_samples(samples, maps)
    keep = np.isfinite(x) & np.isfinite(y) & np.isfinite(values)
    spot = np.stack([np.round(x[keep] / _SPOT_M), np.round(y[keep] / _SPOT_M)], axis=1)
    unique, inverse = np.unique(spot, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    mean = np.bincount(inverse, weights=values[keep]) / np.bincount(inverse)
    width, height = spec.east_m - spec.west_m, spec.north_m - spec.south_m
    step = max(width, height) / FINAL_MAP_POINTS
    xs = np.linspace(spec.west_m, spec.east_m, max(2, round(width / step) + 1))
    ys = np.linspace(spec.north_m, spec.south_m, max(2, round(height / step) + 1))
    mesh_x, mesh_y = np.meshgrid(xs, ys)
    if len(unique) >= 3:
        value = griddata(unique * _SPOT_M, mean, (mesh_x, mesh_y), method="linear")
    else:
        value = np.full(mesh_x.shape, np.nan)
    lat, lon = spec.to_latlon(mesh_x, mesh_y)
    return FinalMap(maps.variable, mesh_x, mesh_y, lat, lon, np.asarray(value, dtype=np.float64))


def _latlon_axes(ax: Any, spec: GridSpec) -> None:
    """Longitude on the top axis and latitude on the right one, as the grid maps show them."""
    layout = heatmap_layout(spec, 1)
    top = ax.secondary_xaxis("top")
    top.set_xticks(*layout.lon_ticks)
    top.tick_params(axis="x", labelrotation=20, labelsize="small")
    top.set_xlabel("longitude (°E, along the middle row)")
    right = ax.secondary_yaxis("right")
    right.set_yticks(*layout.lat_ticks)
    right.tick_params(axis="y", labelsize="small")
    right.set_ylabel("latitude (°N, along the middle column)")


def _outlined(colour: str = "black") -> list[Any]:
    """A stroke around text or lines so they read on any colour of the map beneath."""
    from matplotlib import patheffects

    return [patheffects.withStroke(linewidth=3, foreground=colour)]


def final_map_figure(surface: FinalMap, maps: GridMaps, samples: pd.DataFrame) -> Figure:
    """The final global map as a figure: metres from the grid's south-west corner, lat/lon, the tracks."""
    from matplotlib.patches import Patch

    spec = maps.spec
    fig = new_figure(7.0, 7.2)
    ax = fig.add_subplot()
    ax.set_facecolor("white")
    image = ax.imshow(
        np.ma.masked_invalid(surface.value),
        extent=(0.0, spec.east_m - spec.west_m, 0.0, spec.north_m - spec.south_m),
        origin="upper",
        cmap="viridis",
    )
    fig.colorbar(
        image, ax=ax, label=f"{maps.variable} ({variable_unit(maps.variable)})", shrink=0.8, pad=0.14
    )
    for k, (vehicle, group) in enumerate(samples.groupby("vehicle", sort=True)):
        ordered = group.sort_values("time_ns", kind="stable")
        x, y = spec.to_xy(ordered["lat_deg"].to_numpy(np.float64), ordered["lon_deg"].to_numpy(np.float64))
        ax.plot(x - spec.west_m, y - spec.south_m, color=_TRACK_COLOURS[k % len(_TRACK_COLOURS)], linewidth=0.6,
                alpha=0.8, label=f"track of {str(vehicle).split('@', 1)[0]}")  # fmt: skip
    handles, _ = ax.get_legend_handles_labels()
    handles.append(Patch(facecolor="white", edgecolor="#737373", label="blank: outside the samples' hull"))
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.0, -0.1), fontsize="small", ncols=2)
    ax.set_xlim(0.0, spec.east_m - spec.west_m)
    ax.set_ylim(0.0, spec.north_m - spec.south_m)
    ax.set_aspect("equal")
    ax.set_xlabel("east of the grid's west edge (m)")
    ax.set_ylabel("north of the grid's south edge (m)")
    _latlon_axes(ax, spec)
    ax.set_title(
        f"Final global map of {maps.variable}, north up\n"
        "linear between samples: the facets are its triangles",
        fontsize="medium",
    )
    return fig


def plan_figure(
    maps: GridMaps,
    reward: np.ndarray,
    reward_kind: RewardKind,
    rois: Sequence[Roi],
    routes: Sequence[Route],
    vehicles: Sequence[Vehicle],
    unassigned: Mapping[int, str],
) -> Figure:
    """The reward map with the regions outlined, each route's waypoints in order and the regions left out."""
    from matplotlib.patches import Patch

    spec = maps.spec
    width, height = spec.east_m - spec.west_m, spec.north_m - spec.south_m
    fig = new_figure(8.0, 8.0)
    ax = fig.add_subplot()
    image = ax.imshow(
        np.ma.masked_invalid(reward),
        extent=(0.0, width, 0.0, height),
        origin="upper",
        cmap="cividis",
        interpolation="nearest",
    )
    unit = f"({variable_unit(maps.variable)})²"
    label = f"raw reward: variance {unit}" if reward_kind == RewardKind.RAW else "expanded reward 100^√variance"
    fig.colorbar(image, ax=ax, label=label, shrink=0.8, pad=0.14)
    for roi in rois:
        member = np.zeros(reward.shape, dtype=float)
        for r, c in roi.cells:
            member[r, c] = 1.0
        # Contour at 0.5 of the membership mask, upsampled so the outline follows cell edges and
        # padded with a ring of zeros so regions on the grid's edge are closed too.
        fine = np.pad(np.kron(member, np.ones((8, 8))), 1)
        fx = (np.arange(-1, fine.shape[1] - 1) + 0.5) * width / (fine.shape[1] - 2)
        fy = height - (np.arange(-1, fine.shape[0] - 1) + 0.5) * height / (fine.shape[0] - 2)
        left_out = roi.id in unassigned
        ax.contour(
            fx, fy, fine, levels=[0.5], colors="white", linewidths=2.0, linestyles="--" if left_out else "-"
        )
        if left_out:
            ax.contourf(fx, fy, fine, levels=[0.5, 1.5], colors="none", hatches=["xx"])
        r, c = roi.cells[0]
        ax.annotate(
            f"RoI {roi.id}" + (" (no vehicle)" if left_out else ""),
            ((c + 0.08) * spec.cell_width_m, height - (r + 0.2) * spec.cell_height_m),
            color="white",
            fontsize="small",
            fontweight="bold",
            path_effects=_outlined(),
        )
    colours = {v.id: _TRACK_COLOURS[k % len(_TRACK_COLOURS)] for k, v in enumerate(vehicles)}
    start_x, start_y = spec.to_xy([v.start_lat_deg for v in vehicles], [v.start_lon_deg for v in vehicles])
    where = {
        v.id: (float(start_x[k]) - spec.west_m, float(start_y[k]) - spec.south_m)
        for k, v in enumerate(vehicles)
    }
    for route in routes:
        if not route.cells:
            continue
        x0, y0 = where[route.vehicle]
        xs = np.array([x0, *(x - spec.west_m for x in route.x_m), x0])
        ys = np.array([y0, *(y - spec.south_m for y in route.y_m), y0])
        colour = colours[route.vehicle]
        target = f"RoI {route.roi}" if route.roi != WHOLE_GRID else "the whole grid"
        ax.plot(xs, ys, "-", color=colour, linewidth=1.2, path_effects=_outlined(), label=f"{route.vehicle} → {target} "
                f"({len(route.cells)} waypoints, numbered in order)")  # fmt: skip
        # One arrow head at the middle of each leg shows the direction of travel; a leg flown again
        # (a long route revisits its cells) already has its arrow.
        legs = dict.fromkeys(zip(xs[:-1].tolist(), ys[:-1].tolist(), xs[1:].tolist(), ys[1:].tolist(), strict=True))
        for xa, ya, xb, yb in legs:
            if math.hypot(xb - xa, yb - ya) > 1e-9:
                ax.annotate("", xy=((xa + 1.02 * xb) / 2.02, (ya + 1.02 * yb) / 2.02), xytext=((xa + xb) / 2, (ya + yb) / 2),
                            arrowprops={"arrowstyle": "-|>", "color": colour, "mutation_scale": 16, "lw": 0})  # fmt: skip
        every = max(1, len(route.cells) // _WAYPOINT_LABELS)
        for n, (x, y) in enumerate(zip(xs[1:-1], ys[1:-1], strict=True), start=1):
            if n == 1 or n % every == 0 or n == len(route.cells):
                ax.annotate(str(n), (x, y), xytext=(2, 2), textcoords="offset points", fontsize=6.5, color="white",
                            path_effects=_outlined())  # fmt: skip
    for v in vehicles:
        ax.plot(*where[v.id], marker="^", markersize=10, color=colours[v.id], markeredgecolor="white",
                linestyle="none", label=f"{v.id} start and end")  # fmt: skip
    handles, _ = ax.get_legend_handles_labels()
    if unassigned:
        handles.append(
            Patch(facecolor="none", edgecolor="black", hatch="xx", label="region without a vehicle")
        )
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(0.0, -0.1), fontsize="small", ncols=2)
    if unassigned:
        why = "\n".join(
            textwrap.fill(f"RoI {i} has no vehicle: {reason}", 125)
            for i, reason in sorted(unassigned.items())
        )
        fig.text(0.02, 0.01, why, fontsize="x-small", va="bottom")
    ax.set_xlabel("east of the grid's west edge (m)")
    ax.set_ylabel("north of the grid's south edge (m)")
    ax.set_xlim(
        min(0.0, *(x for x, _ in where.values())) - 0.2, max(width, *(x for x, _ in where.values())) + 0.2
    )
    ax.set_ylim(
        min(0.0, *(y for _, y in where.values())) - 0.2, max(height, *(y for _, y in where.values())) + 0.2
    )
    ax.set_aspect("equal")
    _latlon_axes(ax, spec)
    ax.set_title(
        f"Plan over the {reward_kind} reward, north up: regions, routes, waypoint order\n"
        f"{spec.rows} × {spec.cols} cells of {spec.cell_width_m:.2f} m × {spec.cell_height_m:.2f} m",
        fontsize="medium",
    )
    return fig
