"""The `plan` stage: grid + fleet → regions, assignment, routes and missions in `CAMPAIGN/plan/`.

`compute` decides and `write` writes `CAMPAIGN/plan/`; `plan_campaign` does both.

- Regions: by default the cells whose local variance is significantly above the noise floor
  (`roi.significant_cells`: a one-sided χ² test per cell, Benjamini–Hochberg across cells).
- Γ_i comes from Phase 1 on the whole grid: the visits `CAMPAIGN/train/` recorded when it
  learned on the same reward, layer and grid and is current; otherwise Phase 1 is learned here
  (one agent per vehicle, seed S) and the assignment says so.
- Each region learns on its own refined grid with its vehicles as agents (seed S + region id,
  start cells = each vehicle's entry cell); a reward below the team's lowest threshold pays
  nothing there. The routes are greedy rollouts of those policies within each vehicle's budget
  (usable energy and `mission_time_s` on the mission clock of `--comms`).
- The whole fleet's day: after the assignment, a vehicle with budget left takes the next region
  without a vehicle (regions in priority order, vehicles by d + Ψ·e on what they have left) as
  its next mission; a region left without a vehicle is listed with the reason.
- Missions: DO_CHANGE_SPEED to the cruise speed, one NAV_WAYPOINT per sampled cell holding the
  time per cell, under `--comms underwater` a surfacing waypoint at depth 0 holding the time
  the clock spends at the surface wherever it surfaces, and the end the fleet file asks for.
  Distances d_ij run from the vehicle's start to the nearest cell centre of the region, in the
  grid's projected metres.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uwmarl_cli import layout, manifest
from uwmarl_cli._atomic import replace_dir, write_bytes, write_text
from uwmarl_cli.accuracy import Resolution, resolution
from uwmarl_cli.errors import ArtifactError, OptionError
from uwmarl_cli.grid import GridMaps, GridSpec, grid_inputs, load_grid, require_current_grid
from uwmarl_cli.ingest import read_samples
from uwmarl_cli.ingest.artifact import IngestReport, VehicleSummary
from uwmarl_cli.manifest import Manifest
from uwmarl_cli.marl.comms import Survey
from uwmarl_cli.marl.engine import run_batch
from uwmarl_cli.marl.options import Comms
from uwmarl_cli.marl.params import MAX_AGENTS, RewardKind, RunSpec
from uwmarl_cli.marl.stage import CELLS as TRAIN_CELLS
from uwmarl_cli.mission import (
    Mission,
    MissionItem,
    change_speed,
    return_to_launch,
    validate_ardusub,
    waypoint,
    write_plan,
    write_waypoints,
)
from uwmarl_cli.plan import artifact as art
from uwmarl_cli.plan.assign import AssignmentReport, assign_vehicles, vehicle_costs
from uwmarl_cli.plan.fleet import Vehicle, load_fleet, owns, resolve_fleet
from uwmarl_cli.plan.options import (
    HALF_LIFE,
    AssignMode,
    PlannerName,
    PlanOptions,
    Significant,
)
from uwmarl_cli.plan.roi import CellTests, Roi, criterion_mask, detect_rois, local_variance, significant_cells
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
    surfacings,
)
from uwmarl_cli.plan.survey import as_route, planner_input, route_time
from uwmarl_cli.planners import PLANNERS, Waypoint

ASSIGNMENT = "assignment.json"
ROIS = "rois.geojson"
FINAL_MAP = "final_map.parquet"
_TEST = "one-sided chi-square of each cell's local variance against the floor, Benjamini-Hochberg"


@dataclass(frozen=True)
class Sortie:
    """One mission of one vehicle: its route in one region, the route's clock and the mission file's items."""

    vehicle: str
    number: int  # 1 for the vehicle's first mission of the day
    route: Route
    time: RouteTime
    surfacings: tuple[tuple[int, float], ...]  # (cell index it surfaces after, seconds at the surface)
    mission: Mission | None  # None: the route samples no cell

    @property
    def stem(self) -> str:
        """The mission files' name without suffix: the vehicle id, then `-2`, `-3`… for later missions."""
        return self.vehicle if self.number == 1 else f"{self.vehicle}-{self.number}"


@dataclass(frozen=True)
class PlanResult:
    """What the stage decided (and, after `write`, where it wrote it)."""

    folder: Path
    rois: tuple[Roi, ...]  # empty for a survey planner
    assignment: AssignmentReport | None  # None: a survey planner, which assigns no regions
    mode: AssignMode
    routes: tuple[Route, ...]
    times: tuple[RouteTime, ...]  # the mission clock of each route, in `routes` order
    teams: tuple[TeamTime, ...]  # per region that has vehicles, in the order they were planned
    missions: tuple[str, ...]  # stems of the mission files (vehicle id, `-2` for a second mission…)
    sorties: tuple[Sortie, ...]
    unassigned: tuple[tuple[int, str], ...]  # (region id, why no vehicle serves it)
    tests: CellTests | None
    warnings: tuple[str, ...]
    document: art.AssignmentFile
    maps: GridMaps
    reward: np.ndarray
    vehicles: tuple[Vehicle, ...]
    samples: Any  # the samples table, for the final map
    options: PlanOptions


def plan_campaign(campaign: Path, fleet_path: Path, options: PlanOptions) -> PlanResult:
    """Plan the next survey of `campaign` for the fleet in `fleet_path` and write `CAMPAIGN/plan/`."""
    result = compute(campaign, fleet_path, options)
    write(campaign / layout.PLAN_DIR, result)
    return result


def compute(campaign: Path, fleet_path: Path, options: PlanOptions) -> PlanResult:
    """Decide regions, assignment, routes and missions for `campaign` and the fleet, writing nothing."""
    maps = load_grid(campaign, options.layer)
    require_current_grid(campaign)
    samples_path = campaign / layout.SAMPLES
    samples = read_samples(campaign)
    if maps.variable not in samples.columns:
        raise ArtifactError(f"{samples_path}: no column {maps.variable!r}, which the grid was made from")
    ingest_path = campaign / layout.INGEST_REPORT
    vehicles = resolve_fleet(
        load_fleet(fleet_path), samples, samples_path, _ingest_vehicles(ingest_path), ingest_path
    )
    spec = maps.spec
    # Only the paper's planner splits cells; a survey planner's waypoints are not tied to them.
    warnings = _resolution_warnings(
        samples, vehicles, spec, options.refine if options.planner == PlannerName.PAPER else 1
    )
    x, y, values = layer_samples(samples, maps)
    reward = maps.reward_raw if options.reward == RewardKind.RAW else maps.reward_expanded
    criterion = options.criterion
    tests = None
    if isinstance(criterion, Significant):
        row, col = spec.cell_of(x, y)
        flat = np.where(row >= 0, row * spec.cols + col, -1)
        # One offset per vehicle label; a sample without one (code −1) is a group of its own.
        groups = samples["vehicle"].astype("category").cat.codes.to_numpy(dtype=np.int64) + 1
        variance, dof = local_variance(flat, groups, x, y, values, spec.rows * spec.cols)
        shape = (spec.rows, spec.cols)
        tests = significant_cells(
            variance.reshape(shape), dof.reshape(shape), maps.observed, options.roi_level, options.noise_std
        )
        mask, threshold = tests.significant, tests.floor_var
    else:
        mask, threshold = criterion_mask(criterion, maps.mean, maps.var, maps.observed)
    comms = options.sharing
    start_x, start_y = spec.to_xy([v.start_lat_deg for v in vehicles], [v.start_lon_deg for v in vehicles])
    if options.planner != "paper":
        survey = _survey_sorties(options, maps, vehicles, x, y, values, start_x, start_y)
        stage = _manifest(campaign, fleet_path, options, None)
        entries = _shared_entries(
            options, str(criterion), threshold, tests, maps, vehicles, survey, comms, (), warnings, stage
        )
        return PlanResult(
            folder=campaign / layout.PLAN_DIR, rois=(), assignment=None, mode=options.assign,
            routes=tuple(s.route for s in survey), times=tuple(s.time for s in survey), teams=(),
            missions=tuple(s.stem for s in survey if s.mission is not None), sorties=survey, unassigned=(),
            tests=tests, warnings=tuple(warnings), document=_survey_document(options, vehicles, entries),
            maps=maps, reward=reward, vehicles=vehicles, samples=samples, options=options,
        )  # fmt: skip
    visits, visits_from = _phase1_visits(campaign, options, maps, reward, vehicles, comms)
    observed_mean = float(visits[maps.observed].mean()) if maps.observed.any() else 0.0
    index = visits / observed_mean if observed_mean > 0 else np.zeros(visits.shape)
    rois = detect_rois(
        mask,
        reward,
        index,
        spec.cell_width_m * spec.cell_height_m,
        options.mu,
        options.beta,
        options.connectivity,
    )

    distance = np.zeros((len(rois), len(vehicles)))
    for i, roi in enumerate(rois):
        cx, cy = spec.cell_center_xy(*np.array(roi.cells).T)
        distance[i] = np.hypot(cx[:, None] - start_x[None, :], cy[:, None] - start_y[None, :]).min(axis=0)
    step_m = min(spec.cell_width_m, spec.cell_height_m) / options.refine
    report = assign_vehicles(
        [r.id for r in rois],
        [r.priority for r in rois],
        [len(r.cells) * options.refine**2 for r in rois],
        vehicles,
        distance,
        step_m,
        options.psi,
    )
    chosen = report.chosen(options.assign)

    planner = _Planner(maps, options, comms, x, y, values, vehicles, start_x, start_y)
    for roi in rois:
        members = [j for j, v in enumerate(vehicles) if v.id in chosen.vehicles_for(roi.id)]
        if members:
            planner.plan_region(roi, members)
    unassigned = []
    for i, roi in enumerate(rois):
        if roi.id not in planner.served:
            reason = planner.next_mission(roi, distance[i], step_m)
            if reason is not None:
                unassigned.append((roi.id, reason))

    sorties = tuple(planner.sorties)
    _validate(sorties, vehicles, _mission_polygon(maps, start_x, start_y))
    routes = tuple(s.route for s in sorties)
    times = tuple(s.time for s in sorties)
    stage = _manifest(campaign, fleet_path, options, _train_cells(campaign, options, spec))
    entries = _shared_entries(
        options,
        str(criterion),
        threshold,
        tests,
        maps,
        vehicles,
        sorties,
        comms,
        planner.teams,
        warnings,
        stage,
    )
    document = _document(rois, report, options, visits, visits_from, sorties, planner, unassigned, entries)
    return PlanResult(
        folder=campaign / layout.PLAN_DIR,
        rois=rois,
        assignment=report,
        mode=options.assign,
        routes=routes,
        times=times,
        teams=tuple(planner.teams),
        missions=tuple(s.stem for s in sorties if s.mission is not None),
        sorties=sorties,
        unassigned=tuple(unassigned),
        tests=tests,
        warnings=tuple(warnings),
        document=document,
        maps=maps,
        reward=reward,
        vehicles=vehicles,
        samples=samples,
        options=options,
    )


def write(folder: Path, result: PlanResult) -> None:
    """Write the missions, regions, maps and `assignment.json` of `result` into `folder` (replaced whole)."""
    from uwmarl_cli.figures import save_png
    from uwmarl_cli.plan.figures import final_map, final_map_figure, plan_figure

    maps = result.maps
    surface = final_map(result.samples, maps)
    with replace_dir(folder) as out:
        for sortie in result.sorties:
            if sortie.mission is not None:
                write_plan(out / f"{sortie.stem}.plan", sortie.mission)
                write_waypoints(out / f"{sortie.stem}.waypoints", sortie.mission)
        served: dict[int, list[str]] = {}
        for sortie in result.sorties:
            if sortie.route.cells:
                served.setdefault(sortie.route.roi, []).append(sortie.vehicle)
        write_text(
            out / ROIS, manifest.dumps(_rois_geojson(result.rois, maps, lambda i: tuple(served.get(i, ()))))
        )
        write_bytes(out / FINAL_MAP, surface.parquet())
        save_png(final_map_figure(surface, maps, result.samples), out / "final_map.png")
        save_png(
            plan_figure(maps, result.reward, result.options.reward, result.rois, result.routes, result.vehicles,
                        dict(result.unassigned)),
            out / "plan.png",
        )  # fmt: skip
        write_text(out / ASSIGNMENT, manifest.dumps(result.document.to_json()))
        manifest.seal(out, result.document.manifest)


class _Planner:
    """Plans regions one at a time, keeping what each vehicle has spent and the shared searched cells."""

    def __init__(
        self,
        maps: GridMaps,
        options: PlanOptions,
        comms: Comms,
        x: np.ndarray,
        y: np.ndarray,
        values: np.ndarray,
        vehicles: tuple[Vehicle, ...],
        start_x: np.ndarray,
        start_y: np.ndarray,
    ) -> None:
        self.maps, self.options, self.comms = maps, options, comms
        self.x, self.y, self.values = x, y, values
        self.vehicles, self.start_x, self.start_y = vehicles, start_x, start_y
        self.spent_wh = np.zeros(len(vehicles))
        self.spent_s = np.zeros(len(vehicles))
        self.searched: SearchedCells = {}
        self.sorties: list[Sortie] = []
        self.teams: list[TeamTime] = []
        self.served: set[int] = set()

    def left(self, j: int) -> Vehicle:
        """Vehicle `j` with what its earlier missions spent taken off its energy and time budget."""
        v = self.vehicles[j]
        return dataclasses.replace(
            v, energy_wh=v.energy_wh - self.spent_wh[j], mission_time_s=v.mission_time_s - self.spent_s[j]
        )

    def plan_region(self, roi: Roi, members: Sequence[int]) -> tuple[Sortie, ...]:
        """Learn on the region's refined grid with `members` as agents and roll out their routes."""
        options = self.options
        grid = refine_roi(self.maps, roi.cells, options.refine, self.x, self.y, self.values, options.reward)
        team = [self.left(j) for j in members]
        starts = [(float(self.start_x[j]), float(self.start_y[j])) for j in members]
        entry = [_nearest_cell(grid.spec.cell_center_xy, grid.in_roi, sx, sy) for sx, sy in starts]
        run = RunSpec(
            agents=len(members),
            t_half=HALF_LIFE,
            a_half=HALF_LIFE,
            seed=options.seed + roi.id,
            reward=options.reward,
            starts=tuple(entry),
        )
        survey = roi_survey(grid, team)
        learn = _below_threshold_pays_nothing(grid.reward, min(v.reward_threshold for v in team))
        q = run_batch({options.reward: learn}, [run], options.steps, comms=self.comms, survey=survey).q[0]
        rolled = greedy_routes(roi.id, grid, q, team, starts, self.searched)
        found, timed = fit_routes(rolled, team, self.comms, survey, run.seed, grid, self.searched)
        surfaced = surfacings(found, team, self.comms, survey)
        self.teams.append(timed)
        made = []
        for j, v, route, time, up in zip(members, team, found, timed.routes, surfaced, strict=True):
            self.spent_wh[j] += time.energy_wh
            self.spent_s[j] += time.total_s
            number = 1 + sum(s.vehicle == v.id for s in self.sorties)
            mission = _mission(v, _cell_stops(v, route, up), self.maps.spec) if route.cells else None
            made.append(Sortie(v.id, number, route, time, up, mission))
        self.sorties.extend(made)
        if any(s.route.cells for s in made):
            self.served.add(roi.id)
        return tuple(made)

    def next_mission(self, roi: Roi, distance_m: np.ndarray, step_m: float) -> str | None:
        """Send the cheapest vehicle with budget left for all of `roi` there; None when one goes, else why none does."""
        cells = len(roi.cells) * self.options.refine**2
        left = [self.left(j) for j in range(len(self.vehicles))]
        usable = np.array([v.usable_energy_wh for v in left])
        if not (usable > 0).any():
            return "no vehicle has usable energy left"
        cost = vehicle_costs(distance_m[np.newaxis, :], usable, self.options.psi)[0][0]
        needs = []
        for j in np.argsort(cost, kind="stable"):
            v = left[j]
            travel = 2.0 * distance_m[j] + (cells - 1) * step_m
            wh, s = v.energy_for_wh(travel, cells), v.time_for_s(travel, cells)
            if v.usable_energy_wh <= 0 or v.over_budget(wh, s):
                needs.append((v, wh, s))
                continue
            made = self.plan_region(roi, [int(j)])
            if roi.id in self.served:
                return None
            return (
                f"{v.id} has the budget but no cell of the region is at or above its reward threshold "
                f"{v.reward_threshold:g}" if made and made[0].route.below_threshold else
                f"{v.id} has the budget but its route samples no cell ({made[0].route.end})"
            )  # fmt: skip
        v, wh, s = min(needs, key=lambda n: n[1] - n[0].usable_energy_wh)
        if wh > v.usable_energy_wh:
            return (
                f"no energy: every vehicle is busy or short; the closest to affording it, {v.id}, needs "
                f"{wh:.1f} Wh for the whole region and has {v.usable_energy_wh:.1f} Wh usable left"
            )
        return (
            f"no time: the region takes {v.id} {s / 60:.1f} min and it has "
            f"{v.mission_time_s / 60:.1f} min of mission time left"
        )


def _below_threshold_pays_nothing(reward: np.ndarray, threshold: float) -> np.ndarray:
    """The reward with cells below `threshold` paying 0 (NaN cells stay NaN: not in the region)."""
    with np.errstate(invalid="ignore"):
        return np.where(reward < threshold, 0.0, reward)


def _phase1_visits(
    campaign: Path,
    options: PlanOptions,
    maps: GridMaps,
    reward: np.ndarray,
    vehicles: Sequence[Vehicle],
    comms: Comms,
) -> tuple[np.ndarray, str]:
    """Phase-1 visits per cell on the whole grid, and where they come from (`train/` or learned here)."""
    train_cells, why = _train_stage(campaign, options, maps.spec)
    if train_cells is not None:
        return _train_visits(train_cells, reward.shape), why
    run = RunSpec(
        agents=min(len(vehicles), MAX_AGENTS),
        t_half=HALF_LIFE,
        a_half=HALF_LIFE,
        seed=options.seed,
        reward=options.reward,
    )
    survey = Survey(
        maps.spec.cell_width_m,
        maps.spec.cell_height_m,
        speed_m_s=min(v.cruise_speed_m_s for v in vehicles),
        sample_s=max(v.time_per_cell_s for v in vehicles),
    )
    learn = _below_threshold_pays_nothing(reward, min(v.reward_threshold for v in vehicles))
    batch = run_batch({options.reward: learn}, [run], options.steps, comms=comms, survey=survey)
    visits = batch.visits[0].reshape(reward.shape).astype(np.int64)
    return visits, f"learned here ({why}): {run.agents} agent(s), {options.steps} steps, seed {options.seed}"


def _resolution_warnings(samples: Any, vehicles: Sequence[Vehicle], spec: GridSpec, refine: int) -> list[str]:
    """Warn when the grid's cells are finer than the samples' positions support; refuse sub-cells finer than the fleet's.

    Raises:
        OptionError: `refine` splits cells below twice the worst `position_accuracy_m` of the fleet.
    """
    labels = samples["vehicle"].astype(str).unique()
    accuracy = {label: v.position_accuracy_m for v in vehicles for label in labels if owns(v, label)}
    found = [
        w
        for w in [resolution(samples, accuracy).warning(spec.cell_width_m, spec.cell_height_m, "grid cells")]
        if w
    ]
    if refine > 1:
        worst = max(vehicles, key=lambda v: v.position_accuracy_m)
        fleet = Resolution.of(worst.position_accuracy_m, f"vehicle {worst.id}")
        fine = fleet.warning(spec.cell_width_m / refine, spec.cell_height_m / refine, "sub-cells")
        if fine is not None:
            k = max(1, math.floor(min(spec.cell_width_m, spec.cell_height_m) / fleet.supported_cell_m))
            raise OptionError("refine", str(refine), f"{fine}; use refine = {k} or a coarser grid")
    return found


def _survey_sorties(
    options: PlanOptions,
    maps: GridMaps,
    vehicles: tuple[Vehicle, ...],
    x: np.ndarray,
    y: np.ndarray,
    values: np.ndarray,
    start_x: np.ndarray,
    start_y: np.ndarray,
) -> tuple[Sortie, ...]:
    """One mission per vehicle from the survey planner of `options` over the whole grid, checked against ArduSub's rules.

    A route longer than its vehicle's mission-item limit ends at the last waypoint the vehicle can store.
    """
    spec = maps.spec
    starts = [(float(a), float(b)) for a, b in zip(start_x, start_y, strict=True)]
    inp = planner_input(spec, x, y, values, vehicles, starts, options.seed)
    end = f"{options.planner} planner: {inp.budget_s / 60:.1f} min of the fleet's budget before the way back"
    sorties = []
    for v, start, planned in zip(vehicles, starts, PLANNERS[options.planner](inp), strict=True):
        # Home, DO_CHANGE_SPEED and the end take three of the items the vehicle stores.
        stops = planned[: v.max_mission_items - 3]
        why = end if stops == planned else f"{end}; cut to the {v.max_mission_items} mission items it stores"
        route = as_route(v, stops, spec, start, why)
        mission = _mission(v, stops, spec) if stops else None
        sorties.append(Sortie(v.id, 1, route, route_time(v, route, stops), (), mission))
    _validate(tuple(sorties), vehicles, _mission_polygon(maps, start_x, start_y))
    return tuple(sorties)


def _validate(
    sorties: tuple[Sortie, ...], vehicles: Sequence[Vehicle], region: list[tuple[float, float]]
) -> None:
    """Check every mission against ArduSub's rules: its vehicle's item limit and depth rating, the mission region."""
    by_id = {v.id: v for v in vehicles}
    for sortie in sorties:
        if sortie.mission is not None:
            v = by_id[sortie.vehicle]
            validate_ardusub(
                sortie.mission, max_items=v.max_mission_items, region=region, max_depth_m=v.depth_rating_m
            )


def _cell_stops(vehicle: Vehicle, route: Route, up: Sequence[tuple[int, float]]) -> list[Waypoint]:
    """The paper's route as stops: each cell at the sampling depth holding the time per cell, and its surfacings."""
    surface_after = dict(up)
    stops = []
    for t, (x, y) in enumerate(zip(route.x_m, route.y_m, strict=True)):
        stops.append(Waypoint(x, y, vehicle.sampling_depth_m, vehicle.time_per_cell_s))
        if t in surface_after:
            stops.append(Waypoint(x, y, 0.0, surface_after[t]))
    return stops


def _mission(vehicle: Vehicle, stops: Sequence[Waypoint], spec: GridSpec) -> Mission:
    """The mission of one route, whatever planned it: the cruise speed, its stops in order, then the end."""
    lat, lon = spec.to_latlon(np.array([w.x_m for w in stops]), np.array([w.y_m for w in stops]))
    items: list[MissionItem] = [change_speed(vehicle.cruise_speed_m_s)]
    for a, b, w in zip(lat, lon, stops, strict=True):
        items.append(waypoint(float(a), float(b), w.depth_m, w.hold_s))
    if vehicle.end == "rtl":
        items.append(return_to_launch())
    else:
        items.append(waypoint(vehicle.start_lat_deg, vehicle.start_lon_deg, 0.0))
    return Mission(
        home_lat_deg=vehicle.start_lat_deg,
        home_lon_deg=vehicle.start_lon_deg,
        items=tuple(items),
        cruise_speed_m_s=vehicle.cruise_speed_m_s,
    )


#: How far outside the grid and the starts a mission item may stand (the projection's round trip is far finer).
_MISSION_MARGIN_M = 0.5


def _mission_polygon(maps: GridMaps, start_x: np.ndarray, start_y: np.ndarray) -> list[tuple[float, float]]:
    """Where missions may go, as (lat, lon) vertices: the grid and the vehicles' starts (their way home).

    A start on the box's edge would fall outside it by the projection's round trip: the box has a margin.
    """
    spec = maps.spec
    margin = _MISSION_MARGIN_M
    west, east = min(spec.west_m, *start_x) - margin, max(spec.east_m, *start_x) + margin
    south, north = min(spec.south_m, *start_y) - margin, max(spec.north_m, *start_y) + margin
    lat, lon = spec.to_latlon(np.array([west, east, east, west]), np.array([south, south, north, north]))
    return [(float(a), float(b)) for a, b in zip(lat, lon, strict=True)]


def _ingest_vehicles(path: Path) -> dict[str, VehicleSummary]:
    """The per-vehicle summary of the ingest report; empty when there is no report."""
    return IngestReport.read(path).vehicles if path.is_file() else {}


def expected_manifest(campaign: Path, fleet: Path, options: PlanOptions) -> Manifest:
    """The manifest `plan_campaign` records for `fleet` and `options` on the campaign's current inputs.

    A run reuses `CAMPAIGN/plan/` exactly when its manifest equals this.
    """
    spec = load_grid(campaign, options.layer).spec
    return _manifest(campaign, fleet, options, _train_cells(campaign, options, spec))


def _manifest(campaign: Path, fleet: Path, options: PlanOptions, train_cells: Path | None) -> Manifest:
    """The plan manifest once it is known whether the Phase-1 visits come from `train/`."""
    inputs = [campaign / layout.SAMPLES, *grid_inputs(campaign), fleet]
    if (campaign / layout.INGEST_REPORT).is_file():
        inputs.append(campaign / layout.INGEST_REPORT)
    if train_cells is not None:
        inputs.append(train_cells)
    return manifest.build("plan", options.parameters(), inputs, base=campaign)


def _train_cells(campaign: Path, options: PlanOptions, spec: GridSpec) -> Path | None:
    """`train/cells.parquet` when the plan takes its Phase-1 visits from it, else None (always for a survey planner)."""
    return _train_stage(campaign, options, spec)[0] if options.planner == PlannerName.PAPER else None


def _train_stage(campaign: Path, options: PlanOptions, spec: GridSpec) -> tuple[Path | None, str]:
    """`train/cells.parquet` when it is current for this plan, else None and why not.

    A train stage is reused when it learned on the same reward kind, layer and grid size, from
    the grid as it is now.
    """
    import pyarrow.parquet as pq

    path = campaign / layout.TRAIN_DIR / TRAIN_CELLS
    if not path.is_file():
        return None, "train/ is absent"
    parameters = manifest.read(path.parent).parameters
    same = parameters.get("reward") == options.reward and parameters.get("layer", 0) == options.layer
    if not (same and pq.read_metadata(path).num_rows == spec.rows * spec.cols):
        return None, "train/ learned on another reward, layer or grid"
    try:
        manifest.require_current(path.parent, grid_inputs(campaign), campaign)
    except ArtifactError:
        return None, "train/ was made from another grid"
    return path, "train/"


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


def _cell_ring(spec: GridSpec, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed counter-clockwise (lat, lon) rings of cells, (n, 5) each."""
    w, h = spec.cell_width_m, spec.cell_height_m
    x0 = spec.west_m + cols * w
    y0 = spec.north_m - (rows + 1) * h
    xs = np.stack([x0, x0 + w, x0 + w, x0, x0], axis=1)
    ys = np.stack([y0, y0, y0 + h, y0 + h, y0], axis=1)
    return spec.to_latlon(xs, ys)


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


@dataclass(frozen=True)
class _Entries:
    """The parts of `assignment.json` every planner writes: criterion, tests, vehicles, routes, comms."""

    criterion: art.CriterionEntry
    cell_tests: tuple[art.CellTestEntry, ...] | None
    vehicles: tuple[art.VehicleEntry, ...]
    routes: tuple[art.RouteEntry, ...]
    comms: art.CommsEntry
    warnings: tuple[str, ...]
    manifest: Manifest


def _shared_entries(
    options: PlanOptions,
    criterion: str,
    threshold: float,
    tests: CellTests | None,
    maps: GridMaps,
    vehicles: tuple[Vehicle, ...],
    sorties: tuple[Sortie, ...],
    comms: Comms,
    teams: Sequence[TeamTime],
    warnings: list[str],
    stage: Manifest,
) -> _Entries:
    """The cell tests, the vehicles as planned with, each mission and its clock, the comms and the manifest."""
    usable = {v.id: v.usable_energy_wh for v in vehicles}
    cell_tests = None
    if tests is not None:
        rows, cols = np.nonzero(tests.dof > 0)
        cell_tests = tuple(
            art.CellTestEntry(
                row=int(r), col=int(c), samples=int(maps.count[r, c]), dof=int(tests.dof[r, c]),
                local_variance=float(tests.variance[r, c]), statistic=float(tests.statistic[r, c]),
                p=float(tests.p[r, c]), q=float(tests.q[r, c]), significant=bool(tests.significant[r, c]),
            )
            for r, c in zip(rows, cols, strict=True)
        )  # fmt: skip
    comms_parameters = comms.parameters()
    return _Entries(
        criterion=art.CriterionEntry(
            text=criterion,
            threshold=threshold,
            connectivity=options.connectivity,
            level=None if tests is None else tests.level,
            floor_var=None if tests is None else tests.floor_var,
            floor_from=None if tests is None else tests.floor_from,
            test=None if tests is None else _TEST,
        ),
        cell_tests=cell_tests,
        vehicles=tuple(
            art.VehicleEntry(
                id=v.id,
                sysid=v.sysid,
                role=v.role,
                start_lat_deg=v.start_lat_deg,
                start_lon_deg=v.start_lon_deg,
                energy_wh=v.energy_wh,
                usable_energy_wh=v.usable_energy_wh,
                mission_time_s=None if math.isinf(v.mission_time_s) else v.mission_time_s,
                sampling_depth_m=v.sampling_depth_m,
                position_accuracy_m=v.position_accuracy_m,
            )
            for v in vehicles
        ),
        routes=tuple(
            art.RouteEntry(
                vehicle=s.vehicle,
                roi=s.route.roi,
                sortie=s.number,
                cells=s.route.cells,
                waypoints=len(s.route.cells),
                travel_m=s.route.travel_m,
                time_s=s.time.total_s,
                energy_wh=s.time.energy_wh,
                within_usable_energy=s.time.energy_wh <= usable[s.vehicle],
                mission_clock={
                    **{f"{part}_s": value for part, value in s.time.parts_s.items()},
                    "total_s": s.time.total_s,
                },
                cells_below_threshold=s.route.below_threshold,
                end=s.route.end,
                surfacings=tuple(art.SurfacingEntry(after_cell=t, surface_s=w) for t, w in s.surfacings),
                mission_items=0 if s.mission is None else len(s.mission.items),
                mission_files=() if s.mission is None else (f"{s.stem}.plan", f"{s.stem}.waypoints"),
            )
            for s in sorties
        ),
        comms=art.CommsEntry(
            comms=str(comms_parameters["comms"]),
            surface_every_s=comms.surface_every_s,
            surfacing_s=comms.surfacing_s,
            slot_s=comms.slot_s,
            backoff_slots=comms.backoff_slots,
            teams=tuple(
                art.TeamEntry(
                    roi=t.roi,
                    cells_between_surfacings=t.cells_between_surfacings,
                    surfacings=t.surfacings,
                    collisions=t.collisions,
                )
                for t in teams
            ),
        ),
        warnings=tuple(warnings),
        manifest=stage,
    )


def _survey_document(
    options: PlanOptions, vehicles: tuple[Vehicle, ...], entries: _Entries
) -> art.AssignmentFile:
    """`assignment.json` of a survey planner: no regions or assignment, one mission per vehicle over the whole grid."""
    why = f"the {options.planner} planner plans every vehicle over the whole grid"
    decisions = tuple(
        art.DecisionEntry(vehicle=v.id, roi=None, decision="whole grid", reason=why) for v in vehicles
    )
    return art.AssignmentFile(
        **_shared_fields(options, entries),
        rois=(),
        unassigned=(),
        pairs=(),
        assignments={options.assign: art.ModeEntry(total_cost=0.0, decisions=decisions)},
        searched_cells=(),
        searched_cells_resolution=f"none: the {options.planner} planner's waypoints are not tied to cells",
        phase1_visits_from=f"not used by the {options.planner} planner",
    )


def _shared_fields(options: PlanOptions, entries: _Entries) -> dict[str, Any]:
    """What `assignment.json` says the same way whatever the planner: options, tests, vehicles, routes, comms."""
    return {
        "planner": options.planner,
        "criterion": entries.criterion,
        "cell_tests": entries.cell_tests,
        "weights": art.WeightsEntry(mu=options.mu, beta=options.beta, psi=options.psi),
        "mode": options.assign,
        "vehicles": entries.vehicles,
        "routes": entries.routes,
        "comms": entries.comms,
        "warnings": entries.warnings,
        "manifest": entries.manifest,
    }


def _document(
    rois: tuple[Roi, ...],
    report: AssignmentReport,
    options: PlanOptions,
    visits: np.ndarray,
    visits_from: str,
    sorties: tuple[Sortie, ...],
    planner: _Planner,
    unassigned: list[tuple[int, str]],
    entries: _Entries,
) -> art.AssignmentFile:
    """Every test, Λ, D, Γ, d, cost, decision and reason, both modes, each mission and its clock."""
    total_visits = float(visits.sum()) or 1.0
    why_not = dict(unassigned)
    return art.AssignmentFile(
        **_shared_fields(options, entries),
        rois=tuple(
            art.RoiEntry(
                id=r.id,
                cells=r.cells,
                D_area_m2=r.area_m2,
                Gamma_mean_reward=r.mean_reward,
                Gamma=r.gamma,
                D_scaled=r.area_scaled,
                Gamma_scaled=r.gamma_scaled,
                Lambda_priority=r.priority,
                slots=slots,
                phase1_visit_share=float(sum(visits[c] for c in r.cells)) / total_visits,
                vehicles=tuple(
                    dict.fromkeys(s.vehicle for s in sorties if s.route.roi == r.id and s.route.cells)
                ),
                unassigned_reason=why_not.get(r.id),
            )
            for r, slots in zip(rois, report.slots, strict=True)
        ),
        unassigned=tuple(art.UnassignedEntry(roi=i, reason=why) for i, why in unassigned),
        pairs=tuple(
            art.PairEntry(
                roi=p.roi,
                vehicle=p.vehicle,
                d_m=p.distance_m,
                d_scaled=p.distance_scaled,
                e_scaled=p.energy_scaled,
                cost=p.cost,
                share_cells=p.share_cells,
                required_wh=p.required_wh,
                feasible=p.feasible,
            )
            for p in report.pairs
        ),
        assignments={
            a.mode: art.ModeEntry(
                total_cost=a.total_cost,
                decisions=tuple(
                    art.DecisionEntry(
                        vehicle=d.vehicle,
                        roi=d.roi,
                        decision="assigned" if d.roi is not None else "left out",
                        reason=d.reason,
                    )
                    for d in a.decisions
                ),
            )
            for a in (report.paper, report.optimal)
        },
        searched_cells=tuple(
            art.SearchedEntry(row=r, col=c, vehicle=v) for (r, c), v in sorted(planner.searched.items())
        ),
        searched_cells_resolution=f"the grid's cells split {options.refine} x {options.refine}",
        phase1_visits_from=visits_from,
    )
