"""The plan's figures and the final global map reconstructed from every sample."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from uwmarl_cli.figures import new_figure, save_png
from uwmarl_cli.grid import GridMaps
from uwmarl_cli.grid.figures import variable_unit
from uwmarl_cli.plan.fleet import Vehicle
from uwmarl_cli.plan.roi import Roi
from uwmarl_cli.plan.route import Route, layer_samples

if TYPE_CHECKING:
    import pandas as pd

#: Points of the final map along its longer side: fine next to a 4 x 4 grid, quick to interpolate.
FINAL_MAP_POINTS = 120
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


def save_final_map(surface: FinalMap, maps: GridMaps, path: Path) -> None:
    """The final global map as a figure, metres from the grid's south-west corner."""
    spec = maps.spec
    fig = new_figure(7.0, 6.0)
    ax = fig.add_subplot()
    image = ax.imshow(
        np.ma.masked_invalid(surface.value),
        extent=(0.0, spec.east_m - spec.west_m, 0.0, spec.north_m - spec.south_m),
        origin="upper",
        cmap="magma",
    )
    fig.colorbar(image, ax=ax, label=f"{maps.variable} ({variable_unit(maps.variable)})", shrink=0.85)
    ax.set_xlabel("east of the grid's west edge (m)")
    ax.set_ylabel("north of the grid's south edge (m)")
    ax.set_title(f"Final global map of {maps.variable}\nlinear interpolation of every sample")
    save_png(fig, path)


def save_plan_map(
    maps: GridMaps,
    reward: np.ndarray,
    reward_kind: str,
    rois: Sequence[Roi],
    routes: Sequence[Route],
    vehicles: Sequence[Vehicle],
    start_x: np.ndarray,
    start_y: np.ndarray,
    path: Path,
) -> None:
    """The reward map with the regions outlined, each vehicle's start and route."""
    from matplotlib.colors import LogNorm

    spec = maps.spec
    width, height = spec.east_m - spec.west_m, spec.north_m - spec.south_m
    fig = new_figure(7.5, 6.5)
    ax = fig.add_subplot()
    finite = reward[np.isfinite(reward)]
    norm: Any = None
    if reward_kind == "expanded" and finite.size and finite.max() > finite.min() > 0:
        norm = LogNorm(vmin=float(finite.min()), vmax=float(finite.max()))
    image = ax.imshow(
        np.ma.masked_invalid(reward),
        extent=(0.0, width, 0.0, height),
        origin="upper",
        cmap="magma",
        norm=norm,
        interpolation="nearest",
        alpha=0.85,
    )
    unit = f"({variable_unit(maps.variable)})²"
    label = f"raw reward: variance {unit}" if reward_kind == "raw" else "expanded reward 100^√var (log scale)"
    fig.colorbar(image, ax=ax, label=label, shrink=0.85)
    for roi in rois:
        member = np.zeros(reward.shape, dtype=float)
        for r, c in roi.cells:
            member[r, c] = 1.0
        # Contour at 0.5 of the membership mask, upsampled so the outline follows cell edges and
        # padded with a ring of zeros so regions on the grid's edge are closed too.
        fine = np.pad(np.kron(member, np.ones((8, 8))), 1)
        fx = (np.arange(-1, fine.shape[1] - 1) + 0.5) * width / (fine.shape[1] - 2)
        fy = height - (np.arange(-1, fine.shape[0] - 1) + 0.5) * height / (fine.shape[0] - 2)
        ax.contour(fx, fy, fine, levels=[0.5], colors="cyan", linewidths=1.5)
        r, c = roi.cells[0]
        ax.annotate(
            f"RoI {roi.id}",
            ((c + 0.5) * spec.cell_width_m, height - (r + 0.5) * spec.cell_height_m),
            color="cyan",
            fontsize="small",
        )
    colours = {v.id: f"C{k % 10}" for k, v in enumerate(vehicles)}
    for route in routes:
        x0 = float(start_x[[v.id for v in vehicles].index(route.vehicle)]) - spec.west_m
        y0 = float(start_y[[v.id for v in vehicles].index(route.vehicle)]) - spec.south_m
        xs = [x0, *(x - spec.west_m for x in route.x_m), x0]
        ys = [y0, *(y - spec.south_m for y in route.y_m), y0]
        ax.plot(
            xs,
            ys,
            "-o",
            color=colours[route.vehicle],
            markersize=2.5,
            linewidth=1.0,
            label=f"{route.vehicle} → RoI {route.roi} ({len(route.cells)} cells)",
        )
    for k, v in enumerate(vehicles):
        ax.plot(
            start_x[k] - spec.west_m,
            start_y[k] - spec.south_m,
            marker="^",
            markersize=9,
            color=colours[v.id],
            markeredgecolor="black",
            linestyle="none",
            label=f"{v.id} start",
        )
    ax.set_xlabel("east of the grid's west edge (m)")
    ax.set_ylabel("north of the grid's south edge (m)")
    ax.set_xlim(0.0, width)
    ax.set_ylim(0.0, height)
    ax.set_aspect("equal")
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.1), fontsize="small", ncols=2)
    ax.set_title(
        f"Plan: regions of interest and routes over the {reward_kind} reward\n"
        f"{spec.rows} × {spec.cols} cells of {spec.cell_width_m:.2f} m × {spec.cell_height_m:.2f} m"
    )
    save_png(fig, path)
