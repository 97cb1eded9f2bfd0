"""The `plan` stage: grid + fleet → regions, assignment, routes and missions in `CAMPAIGN/plan/`.

Phase 1 on the whole grid (`CAMPAIGN/train/`, when it learned on the same reward, layer and
grid) gives each region the share of all agents' visits it drew: recorded for the reader, not
used by any decision, so without `train/` it is left out rather than learned here. Each region
learns on its own refined grid with its vehicles as agents (seed S + region id, start cells = each vehicle's entry cell), and the routes are the
greedy rollouts of those policies. Learning and the routes' time and energy follow the comms mode
(`--comms`, `marl.comms`): the vehicles of one region are one team on the mission clock. Distances d_ij run from the vehicle's start to the nearest
cell centre of the region, in the grid's projected metres.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from uwmarl_cli import layout, manifest
from uwmarl_cli._atomic import replace_dir, write_bytes, write_text
from uwmarl_cli.errors import ArtifactError, ConfigError
from uwmarl_cli.grid import GridMaps, GridSpec, load_grid
from uwmarl_cli.ingest import read_samples
from uwmarl_cli.marl.comms import Comms
from uwmarl_cli.marl.engine import run_batch
from uwmarl_cli.marl.params import REWARD_KINDS, RunSpec
from uwmarl_cli.marl.train import CELLS as TRAIN_CELLS
from uwmarl_cli.marl.train import grid_inputs, require_current_grid
from uwmarl_cli.mission import Mission, validate_ardusub, waypoint, write_plan, write_waypoints
from uwmarl_cli.plan.assign import ASSIGN_MODES, AssignmentReport, AssignMode, assign_vehicles
from uwmarl_cli.plan.fleet import Vehicle, load_fleet, resolve_fleet
from uwmarl_cli.plan.roi import Roi, criterion_mask, detect_rois, parse_criterion
from uwmarl_cli.plan.route import (
    Route,
    RouteTime,
    SearchedCells,
    TeamTime,
    fit_routes,
    greedy_routes,
    layer_samples,
    refine_roi,
    roi_survey,
)

ASSIGNMENT = "assignment.json"
ROIS = "rois.geojson"
FINAL_MAP = "final_map.parquet"
#: The paper's pick for both half-lives (DESIGN §6).
HALF_LIFE = 200.0


@dataclass(frozen=True)
class PlanOptions:
    """How to plan: the region criterion, priority and cost weights, refinement, mode and seed."""

    roi: str = "variance>p75"
    mu: float = 0.5
    beta: float = 0.5
    psi: float = -0.5  # < 0: prefer vehicles with more energy
    refine: int = 2
    assign: AssignMode = "paper"
    seed: int = 0
    connectivity: Literal[4, 8] = 4
    reward: str = "expanded"
    steps: int = 3000  # Phase-1 steps per run
    layer: int = 0
    comms: str = "ideal"
    surface_every_s: float | None = None  # underwater: None = one survey slot of the region's grid

    def __post_init__(self) -> None:
        """Reject options that cannot plan, naming the option."""
        parse_criterion(self.roi)
        if self.seed < 0:
            raise ConfigError(f"--seed {self.seed}: seeds are non-negative integers")
        for name in ("mu", "beta", "psi"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"--{name} {getattr(self, name)}: must be a finite number")
        if self.mu < 0 or self.beta < 0 or self.mu + self.beta == 0:
            raise ConfigError(f"--mu {self.mu} --beta {self.beta}: need both >= 0 and not both 0")
        if not 1 <= self.refine <= 16:
            raise ConfigError(f"--refine {self.refine}: split each cell into k x k with 1 <= k <= 16")
        if self.assign not in ASSIGN_MODES:
            raise ConfigError(f"--assign {self.assign!r}: choose one of {', '.join(ASSIGN_MODES)}")
        if self.connectivity not in (4, 8):
            raise ConfigError(f"--connectivity {self.connectivity}: choose 4 or 8")
        if self.reward not in REWARD_KINDS:
            raise ConfigError(f"--reward {self.reward!r}: choose one of {', '.join(REWARD_KINDS)}")
        if self.seed < 0 or self.steps < 1 or self.layer < 0:
            raise ConfigError("--seed, --layer must be >= 0 and --steps >= 1")
        Comms(self.comms, self.surface_every_s)

    def parameters(self) -> dict[str, Any]:
        """The options as manifest parameters."""
        return {
            "roi": self.roi,
            "mu": self.mu,
            "beta": self.beta,
            "psi": self.psi,
            "refine": self.refine,
            "assign": self.assign,
            "seed": self.seed,
            "connectivity": self.connectivity,
            "reward": self.reward,
            "steps": self.steps,
            "layer": self.layer,
            "half_life": HALF_LIFE,
            **Comms(self.comms, self.surface_every_s).parameters(),
        }


@dataclass(frozen=True)
class PlanResult:
    """What the stage decided and wrote."""

    folder: Path
    rois: tuple[Roi, ...]
    assignment: AssignmentReport
    mode: AssignMode
    routes: tuple[Route, ...]
    times: tuple[RouteTime, ...]  # the mission clock of each route, in `routes` order
    teams: tuple[TeamTime, ...]  # per region that has vehicles, in region order
    missions: tuple[str, ...]  # ids of the vehicles that got mission files


def plan_campaign(campaign: Path, fleet_path: Path, options: PlanOptions) -> PlanResult:
    """Plan the next survey of `campaign` for the fleet in `fleet_path` and write `CAMPAIGN/plan/`."""

    from uwmarl_cli.plan.figures import final_map, save_final_map, save_plan_map

    maps = load_grid(campaign, options.layer)
    require_current_grid(campaign)
    samples_path = campaign / layout.SAMPLES
    samples = read_samples(campaign)
    if maps.variable not in samples.columns:
        raise ArtifactError(f"{samples_path}: no column {maps.variable!r}, which the grid was made from")
    ingest_path = campaign / layout.INGEST_REPORT
    ingest_vehicles = _ingest_vehicles(ingest_path)
    vehicles = resolve_fleet(load_fleet(fleet_path), samples, samples_path, ingest_vehicles, ingest_path)
    spec = maps.spec
    criterion = parse_criterion(options.roi)
    mask, threshold = criterion_mask(criterion, maps.mean, maps.var, maps.observed)
    reward = maps.reward_raw if options.reward == "raw" else maps.reward_expanded
    rois = detect_rois(
        mask, reward, spec.cell_width_m * spec.cell_height_m, options.mu, options.beta, options.connectivity
    )
    train_cells = _train_cells(campaign, options, spec)
    if train_cells is not None:
        manifest.require_current(train_cells.parent, grid_inputs(campaign), campaign)
    visits = None if train_cells is None else _train_visits(train_cells, reward.shape)

    start_x, start_y = spec.to_xy([v.start_lat_deg for v in vehicles], [v.start_lon_deg for v in vehicles])
    distance = np.zeros((len(rois), len(vehicles)))
    for i, roi in enumerate(rois):
        cx, cy = spec.cell_center_xy(*np.array(roi.cells).T)
        distance[i] = np.hypot(cx[:, None] - start_x[None, :], cy[:, None] - start_y[None, :]).min(axis=0)
    report = assign_vehicles(
        [r.id for r in rois],
        [r.priority for r in rois],
        [len(r.cells) * options.refine**2 for r in rois],
        vehicles,
        distance,
        min(spec.cell_width_m, spec.cell_height_m) / options.refine,
        options.psi,
    )
    chosen = report.chosen(options.assign)

    x, y, values = layer_samples(samples, maps)
    searched: SearchedCells = {}
    routes: list[Route] = []
    teams: list[TeamTime] = []
    comms = Comms(options.comms, options.surface_every_s)
    for roi in rois:
        members = [j for j, v in enumerate(vehicles) if v.id in chosen.vehicles_for(roi.id)]
        if not members:
            continue
        grid = refine_roi(maps, roi.cells, options.refine, x, y, values, options.reward)
        starts = [(float(start_x[j]), float(start_y[j])) for j in members]
        entry = [_nearest_cell(grid.spec.cell_center_xy, grid.in_roi, sx, sy) for sx, sy in starts]
        run = RunSpec(
            agents=len(members),
            t_half=HALF_LIFE,
            a_half=HALF_LIFE,
            seed=options.seed + roi.id,
            reward=options.reward,
            starts=tuple(entry),
        )
        team = [vehicles[j] for j in members]
        survey = roi_survey(grid, team)
        q = run_batch({options.reward: grid.reward}, [run], options.steps, comms=comms, survey=survey).q[0]
        rolled = greedy_routes(roi.id, grid, q, team, starts, searched)
        found, timed = fit_routes(rolled, team, comms, survey, run.seed, grid, searched)
        routes.extend(found)
        teams.append(timed)
    times = tuple(t for team_time in teams for t in team_time.routes)

    by_id = {v.id: v for v in vehicles}
    missions = {r.vehicle: _mission(by_id[r.vehicle], r, spec) for r in routes if r.cells}
    region = _grid_polygon(maps)
    for vid, mission in missions.items():
        validate_ardusub(mission, max_items=by_id[vid].max_mission_items, region=region)

    stage = _manifest(campaign, fleet_path, options, train_cells)
    surface = final_map(samples, maps)
    with replace_dir(campaign / layout.PLAN_DIR) as out:
        for vid, mission in missions.items():
            write_plan(out / f"{vid}.plan", mission)
            write_waypoints(out / f"{vid}.waypoints", mission)
        write_text(out / ROIS, manifest.dumps(_rois_geojson(rois, maps, chosen.vehicles_for)))
        write_bytes(out / FINAL_MAP, surface.parquet())
        save_final_map(surface, maps, out / "final_map.png")
        save_plan_map(
            maps, reward, options.reward, rois, routes, vehicles, start_x, start_y, out / "plan.png"
        )
        doc = _assignment_json(
            rois, report, options, str(criterion), threshold, visits, vehicles, routes, times, searched
        )
        doc["comms"] = {
            **comms.parameters(),
            "teams": [
                {
                    "roi": t.roi,
                    "cells_between_surfacings": t.cells_between_surfacings,
                    "surfacings": t.surfacings,
                    "collisions": t.collisions,
                }
                for t in teams
            ],
        }
        doc["phase1_visits_from"] = "train/" if train_cells is not None else None
        write_text(out / ASSIGNMENT, manifest.dumps({**doc, "manifest": stage}))
        manifest.seal(out, stage)
    return PlanResult(
        folder=campaign / layout.PLAN_DIR,
        rois=rois,
        assignment=report,
        mode=options.assign,
        routes=tuple(routes),
        times=times,
        teams=tuple(teams),
        missions=tuple(missions),
    )


def _ingest_vehicles(path: Path) -> dict[str, Any]:
    """The per-vehicle summary of the ingest report; empty when there is no report."""
    if not path.is_file():
        return {}
    try:
        vehicles = json.loads(path.read_text(encoding="utf-8")).get("vehicles", {})
    except (OSError, ValueError, AttributeError) as exc:
        raise ArtifactError(f"{path}: unreadable ingest report ({exc}); rerun `uwmarl ingest`") from None
    return vehicles if isinstance(vehicles, dict) else {}


def expected_manifest(campaign: Path, fleet: Path, options: PlanOptions) -> dict[str, Any]:
    """The manifest `plan_campaign` records for `fleet` and `options` on the campaign's current inputs.

    A run reuses `CAMPAIGN/plan/` exactly when its manifest equals this.
    """
    spec = load_grid(campaign, options.layer).spec
    return _manifest(campaign, fleet, options, _train_cells(campaign, options, spec))


def _manifest(campaign: Path, fleet: Path, options: PlanOptions, train_cells: Path | None) -> dict[str, Any]:
    """The plan manifest once it is known whether the Phase-1 visits come from `train/`."""
    inputs = [campaign / layout.SAMPLES, *grid_inputs(campaign), fleet]
    if (campaign / layout.INGEST_REPORT).is_file():
        inputs.append(campaign / layout.INGEST_REPORT)
    if train_cells is not None:
        inputs.append(train_cells)
    return manifest.build("plan", options.parameters(), inputs, base=campaign)


def _train_cells(campaign: Path, options: PlanOptions, spec: GridSpec) -> Path | None:
    """`train/cells.parquet` when the plan takes its Phase-1 visits from it, else None.

    A train stage is reused when it learned on the same reward kind, layer and grid size.
    """
    import pyarrow.parquet as pq

    path = campaign / layout.TRAIN_DIR / TRAIN_CELLS
    if not path.is_file():
        return None
    parameters = manifest.read(path.parent).get("parameters", {})
    same = parameters.get("reward") == options.reward and parameters.get("layer", 0) == options.layer
    return path if same and pq.read_metadata(path).num_rows == spec.rows * spec.cols else None


def _train_visits(train_cells: Path, shape: tuple[int, ...]) -> np.ndarray:
    """Phase-1 visits per cell, (rows, cols), as `train/` recorded them."""
    import pandas as pd

    cells = pd.read_parquet(train_cells, columns=["row", "col", "visits"])
    visits = np.zeros(shape, dtype=np.int64)
    visits[cells["row"].to_numpy(), cells["col"].to_numpy()] = cells["visits"].to_numpy()
    return visits


def _nearest_cell(centre_xy: Any, in_roi: np.ndarray, x: float, y: float) -> int:
    """Flat index of the region cell whose centre is nearest (x, y)."""
    rows, cols = np.nonzero(in_roi)
    cx, cy = centre_xy(rows, cols)
    k = int(np.argmin(np.hypot(cx - x, cy - y)))
    return int(rows[k] * in_roi.shape[1] + cols[k])


def _mission(vehicle: Vehicle, route: Route, spec: GridSpec) -> Mission:
    """One NAV_WAYPOINT per sampled cell centre, holding the time per cell at the sampling depth."""
    lat, lon = spec.to_latlon(np.array(route.x_m), np.array(route.y_m))
    items = tuple(
        waypoint(float(a), float(b), vehicle.sampling_depth_m, vehicle.time_per_cell_s)
        for a, b in zip(lat, lon, strict=True)
    )
    return Mission(
        home_lat_deg=vehicle.start_lat_deg,
        home_lon_deg=vehicle.start_lon_deg,
        items=items,
        cruise_speed_m_s=vehicle.cruise_speed_m_s,
    )


def _cell_ring(spec: GridSpec, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed counter-clockwise (lat, lon) rings of cells, (n, 5) each."""
    w, h = spec.cell_width_m, spec.cell_height_m
    x0 = spec.west_m + cols * w
    y0 = spec.north_m - (rows + 1) * h
    xs = np.stack([x0, x0 + w, x0 + w, x0, x0], axis=1)
    ys = np.stack([y0, y0, y0 + h, y0 + h, y0], axis=1)
    return spec.to_latlon(xs, ys)


def _grid_polygon(maps: GridMaps) -> list[tuple[float, float]]:
    """The grid's outline as (lat, lon) vertices: missions must stay inside it."""
    spec = maps.spec
    xs = [spec.west_m, spec.east_m, spec.east_m, spec.west_m]
    ys = [spec.south_m, spec.south_m, spec.north_m, spec.north_m]
    lat, lon = spec.to_latlon(np.array(xs), np.array(ys))
    return [(float(a), float(b)) for a, b in zip(lat, lon, strict=True)]


def _rois_geojson(rois: tuple[Roi, ...], maps: GridMaps, vehicles_for: Any) -> dict[str, Any]:
    """One MultiPolygon feature per region (one square per cell), with its priority terms."""
    features = []
    for roi in rois:
        rows, cols = (np.array(a) for a in zip(*roi.cells, strict=True))
        lat, lon = _cell_ring(maps.spec, rows, cols)
        polygons = [
            [[[round(float(b), 8), round(float(a), 8)] for a, b in zip(la, lo, strict=True)]]
            for la, lo in zip(lat, lon, strict=True)
        ]
        features.append(
            {
                "type": "Feature",
                "geometry": {"type": "MultiPolygon", "coordinates": polygons},
                "properties": {
                    "id": roi.id,
                    "cells": [list(c) for c in roi.cells],
                    "area_m2": roi.area_m2,
                    "gamma": roi.gamma,
                    "priority": roi.priority,
                    "vehicles": list(vehicles_for(roi.id)),
                },
            }
        )
    return {"type": "FeatureCollection", "features": features}


def _assignment_json(
    rois: tuple[Roi, ...],
    report: AssignmentReport,
    options: PlanOptions,
    criterion: str,
    threshold: float,
    visits: np.ndarray | None,
    vehicles: tuple[Vehicle, ...],
    routes: list[Route],
    times: tuple[RouteTime, ...],
    searched: SearchedCells,
) -> dict[str, Any]:
    """Every Λ, D, Γ, d, cost, decision and reason, both modes, and each route's mission clock."""
    usable = {v.id: v.usable_energy_wh for v in vehicles}
    total_visits = 1.0 if visits is None else float(visits.sum()) or 1.0
    return {
        "criterion": {"text": criterion, "threshold": threshold, "connectivity": options.connectivity},
        "weights": {"mu": options.mu, "beta": options.beta, "psi": options.psi},
        "mode": options.assign,
        "rois": [
            {
                "id": r.id,
                "cells": [list(c) for c in r.cells],
                "D_area_m2": r.area_m2,
                "Gamma_mean_reward": r.gamma,
                "D_scaled": r.area_scaled,
                "Gamma_scaled": r.gamma_scaled,
                "Lambda_priority": r.priority,
                "slots": slots,
                "phase1_visit_share": None
                if visits is None
                else float(sum(visits[c] for c in r.cells)) / total_visits,
            }
            for r, slots in zip(rois, report.slots, strict=True)
        ],
        "vehicles": [
            {
                "id": v.id,
                "sysid": v.sysid,
                "start_lat_deg": v.start_lat_deg,
                "start_lon_deg": v.start_lon_deg,
                "energy_wh": v.energy_wh,
                "usable_energy_wh": v.usable_energy_wh,
            }
            for v in vehicles
        ],
        "pairs": [
            {
                "roi": p.roi,
                "vehicle": p.vehicle,
                "d_m": p.distance_m,
                "d_scaled": p.distance_scaled,
                "e_scaled": p.energy_scaled,
                "cost": p.cost,
                "share_cells": p.share_cells,
                "required_wh": p.required_wh,
                "feasible": p.feasible,
            }
            for p in report.pairs
        ],
        "assignments": {
            a.mode: {
                "total_cost": a.total_cost,
                "decisions": [
                    {
                        "vehicle": d.vehicle,
                        "roi": d.roi,
                        "decision": "assigned" if d.roi is not None else "left out",
                        "reason": d.reason,
                    }
                    for d in a.decisions
                ],
            }
            for a in (report.paper, report.optimal)
        },
        "routes": [
            {
                "vehicle": r.vehicle,
                "roi": r.roi,
                "cells": [list(c) for c in r.cells],
                "waypoints": len(r.cells),
                "travel_m": r.travel_m,
                "time_s": t.total_s,
                "energy_wh": t.energy_wh,
                "within_usable_energy": t.energy_wh <= usable[r.vehicle],
                "mission_clock": {
                    **{f"{part}_s": value for part, value in t.parts_s.items()},
                    "total_s": t.total_s,
                },
                "cells_below_threshold": r.below_threshold,
                "end": r.end,
            }
            for r, t in zip(routes, times, strict=True)
        ],
        "searched_cells": [{"row": r, "col": c, "vehicle": v} for (r, c), v in sorted(searched.items())],
        "searched_cells_resolution": f"the grid's cells split {options.refine} x {options.refine}",
    }
