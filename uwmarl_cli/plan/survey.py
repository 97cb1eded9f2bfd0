"""The survey planners of `uwmarl_cli.planners` as `plan` runs them: the fleet's budgets in, routes and clocks out.

A survey planner sees the grid's whole region in projected metres, the campaign's samples and
each vehicle's start, cruise speed, hold (its time per cell) and sampling depth. Its budget is
one mission time for every vehicle: the shortest of the fleet's budgets (`mission_time_s` when
given, else the usable energy at the vehicle's power), less the vehicle's way back from the
farthest corner of the region, so every mission with its way home stays within its budget.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence

import numpy as np

from uwmarl_cli.errors import ConfigError
from uwmarl_cli.grid import GridSpec
from uwmarl_cli.marl.comms import PARTS
from uwmarl_cli.marl.options import to_ms
from uwmarl_cli.plan.fleet import Vehicle
from uwmarl_cli.plan.route import Route, RouteTime
from uwmarl_cli.planners import PlannerInput, PlannerVehicle, Region, Waypoint

#: A route of a survey planner serves the whole grid, not one region: its region id.
WHOLE_GRID = 0
# The mission clock rounds every leg and hold to the millisecond; this covers the rounding.
_CLOCK_MARGIN_S = 1.0


def budget_s(vehicle: Vehicle) -> float:
    """The longest mission `vehicle` may run: its `mission_time_s`, or its usable energy at its power if shorter."""
    return min(vehicle.mission_time_s, vehicle.usable_energy_wh * 3600.0 / vehicle.power_w)


def way_back_s(vehicle: Vehicle, region: Region, start: tuple[float, float]) -> float:
    """The longest way back to the start (on the surface) from a point of the region at the sampling depth."""
    corners = [(x, y) for x in (region.west_m, region.east_m) for y in (region.south_m, region.north_m)]
    far = max(math.hypot(x - start[0], y - start[1], vehicle.sampling_depth_m) for x, y in corners)
    return far / vehicle.cruise_speed_m_s


def planner_input(
    spec: GridSpec,
    x: np.ndarray,
    y: np.ndarray,
    values: np.ndarray,
    vehicles: Sequence[Vehicle],
    starts: Sequence[tuple[float, float]],
    seed: int,
) -> PlannerInput:
    """The planners' input for the grid's region, the samples and the fleet (see the module docstring).

    Raises:
        ConfigError: no vehicle's budget covers the way to the region and back.
    """
    region = Region(spec.west_m, spec.south_m, spec.east_m, spec.north_m)
    keep = np.isfinite(x) & np.isfinite(y) & np.isfinite(values)
    left = [
        budget_s(v) - way_back_s(v, region, s) - _CLOCK_MARGIN_S
        for v, s in zip(vehicles, starts, strict=True)
    ]
    if min(left) <= 0:
        k = int(np.argmin(left))
        raise ConfigError(
            f"vehicle {vehicles[k].id}: its budget of {budget_s(vehicles[k]) / 60:.1f} min does not cover "
            "the way to the region and back"
        )
    planned = tuple(
        PlannerVehicle(v.id, sx, sy, v.cruise_speed_m_s, v.time_per_cell_s, v.sampling_depth_m)
        for v, (sx, sy) in zip(vehicles, starts, strict=True)
    )
    return PlannerInput(x[keep], y[keep], values[keep], region, planned, min(left), seed)


def as_route(
    vehicle: Vehicle, waypoints: Sequence[Waypoint], spec: GridSpec, start: tuple[float, float], end: str
) -> Route:
    """A survey route as the plan records and draws it: the grid cell of each waypoint, legs start → … → start."""
    xs = tuple(w.x_m for w in waypoints)
    ys = tuple(w.y_m for w in waypoints)
    row, col = spec.cell_of(np.array(xs), np.array(ys))
    points = [(start[0], start[1], 0.0), *((w.x_m, w.y_m, w.depth_m) for w in waypoints)]
    legs = [math.dist(a, b) for a, b in itertools.pairwise(points)]
    if waypoints:
        legs.append(math.dist(points[-1], points[0]))
    return Route(
        vehicle=vehicle.id,
        roi=WHOLE_GRID,
        cells=tuple((int(r), int(c)) for r, c in zip(row, col, strict=True)),
        x_m=xs,
        y_m=ys,
        legs_m=tuple(legs),
        below_threshold=0,
        end=end,
        start_xy=start,
    )


def route_time(vehicle: Vehicle, route: Route, waypoints: Sequence[Waypoint]) -> RouteTime:
    """A survey route on the mission clock: every leg (the way back too) at cruise speed and every hold."""
    moving = sum(to_ms(m / vehicle.cruise_speed_m_s) for m in route.legs_m)
    sampling = sum(to_ms(w.hold_s) for w in waypoints)
    parts = dict.fromkeys(PARTS, 0.0) | {"moving": moving / 1000.0, "sampling": sampling / 1000.0}
    return RouteTime(
        vehicle=vehicle.id,
        parts_s=parts,
        total_s=(moving + sampling) / 1000.0,
        energy_wh=vehicle.energy_over_wh(moving + sampling),
    )
