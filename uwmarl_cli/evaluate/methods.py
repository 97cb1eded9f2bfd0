"""The methods under test: their routes as mission files, written by the project's writers, read back to fly.

`lawnmower`, `random`, `greedy` and `informative` are the planners of `uwmarl_cli.planners`;
`oracle` knows the truth; `uwmarl` is the paper's Phase 1 + Phase 2 exactly as `uwmarl plan`
makes it, run by `plan_campaign` on the Phase-0 campaign with a fleet file whose usable energy
is the budget's mission time at each vehicle's power. Every method's missions go through
`validate_ardusub` and `write_plan`/`write_waypoints`; what the simulator flies is what
`read_mission` reads back from the `.plan` files.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from uwmarl_cli._atomic import write_text
from uwmarl_cli.evaluate.fly import Item
from uwmarl_cli.evaluate.oracle import oracle
from uwmarl_cli.evaluate.phase0 import Phase0
from uwmarl_cli.evaluate.scenario import Scenario, ScenarioVehicle
from uwmarl_cli.evaluate.world import World
from uwmarl_cli.mission import Mission, read_mission, validate_ardusub, waypoint, write_plan, write_waypoints
from uwmarl_cli.mission.model import (
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_RETURN_TO_LAUNCH,
    MAV_CMD_NAV_WAYPOINT,
)
from uwmarl_cli.plan.options import PlannerName, PlanOptions
from uwmarl_cli.planners import PLANNERS, PlannerInput, PlannerVehicle, Region, Route
from uwmarl_cli.synth import latlon_to_local, local_to_latlon


def planner_input(scenario: Scenario, phase0: Phase0, budget_s: float, seed: int) -> PlannerInput:
    """The planners' input: Phase-0 samples, the region and the vehicles in the local frame."""
    half_w, half_h = scenario.width_m / 2, scenario.height_m / 2
    vehicles = tuple(
        PlannerVehicle(v.id, v.start_east_m, v.start_north_m, v.cruise_speed_m_s, v.hold_s, v.depth_m)
        for v in scenario.vehicles
    )
    return PlannerInput(
        phase0.x_m, phase0.y_m, phase0.value_c, Region(-half_w, -half_h, half_w, half_h), vehicles, budget_s, seed
    )


def plan_missions(
    method: str,
    world: World,
    phase0: Phase0,
    budget_s: float,
    seed: int,
    folder: Path,
    phase0_std: Callable[[np.ndarray, np.ndarray], np.ndarray],
) -> dict[str, list[Item]]:
    """Make `method`'s missions for `budget_s`, write them into `folder`, and read back each vehicle's items.

    `phase0_std` is the variability map made from Phase 0 alone, which only the oracle uses.
    """
    scenario = world.scenario
    if method == "uwmarl":
        _uwmarl(scenario, phase0, budget_s, seed, folder)
    else:
        inp = planner_input(scenario, phase0, budget_s, seed)
        routes = oracle(world, inp, phase0_std) if method == "oracle" else PLANNERS[method](inp)
        _write(scenario, routes, folder)
    return read_items(scenario, folder)


def read_items(scenario: Scenario, folder: Path) -> dict[str, list[Item]]:
    """Each vehicle's mission items from its `.plan` file in `folder`, in the local frame; vehicles without one are absent.

    The simulator flies what ArduSub would: waypoints (hold = param1), a change of speed for the
    legs after it, and a return to launch (home, on the surface). A vehicle's later missions of
    the day (`<vehicle>-2.plan`, …) follow its first, in order, as the team would upload them.
    """
    out = {}
    for v in scenario.vehicles:
        paths = _missions_of(folder, v.id)
        if paths:
            out[v.id] = [item for path in paths for item in _items(scenario, path)]
    return out


def _missions_of(folder: Path, vehicle: str) -> list[Path]:
    """A vehicle's mission files of the day in order: `<vehicle>.plan`, then `<vehicle>-2.plan`, …"""
    paths = [folder / f"{vehicle}.plan"]
    while paths[-1].is_file():
        paths.append(folder / f"{vehicle}-{len(paths) + 1}.plan")
    return paths[:-1]


def _items(scenario: Scenario, path: Path) -> list[Item]:
    """One `.plan` file's items in the local frame."""
    mission = read_mission(path)
    speed = mission.cruise_speed_m_s
    items = []
    for item in mission.items:
        if item.command == MAV_CMD_DO_CHANGE_SPEED:
            speed = item.param2
            continue
        if item.command == MAV_CMD_NAV_RETURN_TO_LAUNCH:
            lat, lon, depth, hold = mission.home_lat_deg, mission.home_lon_deg, 0.0, 0.0
        elif item.command == MAV_CMD_NAV_WAYPOINT:
            lat, lon, depth, hold = item.lat_deg, item.lon_deg, -item.alt_m, item.param1
        else:
            raise ValueError(f"{path}: item {item.name} is not one the simulator flies")
        x, y = latlon_to_local(scenario.centre_lat_deg, scenario.centre_lon_deg, np.array(lat), np.array(lon))
        items.append((float(x), float(y), depth, hold, speed))
    return items


def _region_polygon(scenario: Scenario) -> list[tuple[float, float]]:
    hw, hh = scenario.width_m / 2, scenario.height_m / 2
    lat, lon = local_to_latlon(
        scenario.centre_lat_deg, scenario.centre_lon_deg, np.array([-hw, hw, hw, -hw]), np.array([-hh, -hh, hh, hh])
    )
    return [(float(a), float(b)) for a, b in zip(lat, lon, strict=True)]


def _write(scenario: Scenario, routes: tuple[Route, ...], folder: Path) -> None:
    """Write each non-empty route as `<vehicle>.plan` and `<vehicle>.waypoints`, checked against ArduSub's rules."""
    region = _region_polygon(scenario)
    folder.mkdir(parents=True, exist_ok=True)
    for v, route in zip(scenario.vehicles, routes, strict=True):
        if not route:
            continue
        home_lat, home_lon = local_to_latlon(
            scenario.centre_lat_deg, scenario.centre_lon_deg, np.array(v.start_east_m), np.array(v.start_north_m)
        )
        lat, lon = local_to_latlon(
            scenario.centre_lat_deg,
            scenario.centre_lon_deg,
            np.array([w.x_m for w in route]),
            np.array([w.y_m for w in route]),
        )
        items = tuple(
            waypoint(float(a), float(b), w.depth_m, w.hold_s) for a, b, w in zip(lat, lon, route, strict=True)
        )
        mission = Mission(float(home_lat), float(home_lon), items, cruise_speed_m_s=v.cruise_speed_m_s)
        validate_ardusub(mission, max_items=None, region=region)
        write_plan(folder / f"{v.id}.plan", mission)
        write_waypoints(folder / f"{v.id}.waypoints", mission)


def fleet_toml(scenario: Scenario, budget_s: float) -> str:
    """A fleet file for `uwmarl plan` whose usable energy is `budget_s` of mission time at each vehicle's power."""
    lines = []
    for v in scenario.vehicles:
        lat, lon = local_to_latlon(
            scenario.centre_lat_deg, scenario.centre_lon_deg, np.array(v.start_east_m), np.array(v.start_north_m)
        )
        energy = v.power_w * budget_s / 3600.0
        lines += [
            f"[vehicles.{v.id}]",
            f"position_accuracy_m = {position_accuracy_m(scenario, v, budget_s)!r}",
            f"sysid = {v.sysid}",
            f"start_lat_deg = {float(lat)!r}",
            f"start_lon_deg = {float(lon)!r}",
            f"energy_wh = {energy!r}",
            f"capacity_wh = {max(energy, 1e-9)!r}",
            "reserve_pct = 0.0",
            f"cruise_speed_m_s = {v.cruise_speed_m_s!r}",
            f"power_w = {v.power_w!r}",
            f"time_per_cell_s = {v.hold_s!r}",
            f"sampling_depth_m = {v.depth_m!r}",
            "",
        ]
    return "\n".join(lines)


def position_accuracy_m(scenario: Scenario, vehicle: ScenarioVehicle, budget_s: float) -> float:
    """What the fleet file tells the planner of a vehicle's position error: GPS noise, or DVL drift over the budget."""
    error = scenario.gps_std_m if vehicle.gps else scenario.dvl_drift_m_per_sqrt_s * math.sqrt(budget_s)
    return max(error, 0.01)


def _refine(campaign: Path, fleet_accuracy_m: float) -> int:
    """The plan's default split of 2 × 2, or 1 where sub-cells would be finer than the fleet can locate itself."""
    from uwmarl_cli.accuracy import CELLS_PER_ACCURACY
    from uwmarl_cli.grid import load_grid

    spec = load_grid(campaign).spec
    side = min(spec.cell_width_m, spec.cell_height_m)
    return 2 if side / 2 >= 0.99 * CELLS_PER_ACCURACY * fleet_accuracy_m else 1


def _uwmarl(scenario: Scenario, phase0: Phase0, budget_s: float, seed: int, folder: Path) -> None:
    """Plan as the plan stage does on the Phase-0 campaign and write its mission files into `folder`.

    The stage's computation, `plan.stage.compute`, and its mission writers: the same missions
    as `uwmarl plan` writes, without the figures and tables nobody reads here.
    """
    from uwmarl_cli.plan.stage import compute

    fleet = phase0.campaign.parent / "fleet.toml"
    write_text(fleet, fleet_toml(scenario, budget_s))
    worst = max(position_accuracy_m(scenario, v, budget_s) for v in scenario.vehicles)
    options = PlanOptions(planner=PlannerName.PAPER, seed=seed, refine=_refine(phase0.campaign, worst))
    result = compute(phase0.campaign, fleet, options)
    folder.mkdir(parents=True, exist_ok=True)
    for sortie in result.sorties:
        if sortie.mission is not None:
            write_plan(folder / f"{sortie.stem}.plan", sortie.mission)
            write_waypoints(folder / f"{sortie.stem}.waypoints", sortie.mission)
