"""Lawnmower: each vehicle sweeps its own strip of the region, lanes as close as its budget allows."""

from __future__ import annotations

import itertools
import math

from uwmarl_cli.planners.model import (
    PlannerInput,
    PlannerVehicle,
    Region,
    Route,
    Waypoint,
    fit_route,
    route_time_s,
)

#: More lanes than this per strip is finer than any sensor footprint worth planning.
MAX_LANES = 400
# Lane ends stay this share of a lane inside the region, so waypoints are never on its edge.
_INSET = 0.001


def lawnmower(inp: PlannerInput) -> tuple[Route, ...]:
    """One strip per vehicle across the region's shorter side; the lane spacing is the finest that fills the budget.

    Lanes run along the region's longer side. The number of lanes is the smallest whose sweep
    takes at least the budget, and the route is cut where the budget ends, so every vehicle
    spends its budget sweeping; a sweep of `MAX_LANES` lanes that ends early is flown back.
    """
    n = len(inp.vehicles)
    return tuple(
        strip_lawnmower(v, strip(inp.region, k, n), inp.budget_s) for k, v in enumerate(inp.vehicles)
    )


def strip_lawnmower(vehicle: PlannerVehicle, region: Region, budget_s: float) -> Route:
    """The lawnmower of one vehicle over one rectangle that fills `budget_s` (see `lawnmower`)."""
    points: list[tuple[float, float]] = []
    for lanes in range(1, MAX_LANES + 1):
        points = lane_points(vehicle, region, lanes)
        route = tuple(Waypoint(x, y, vehicle.depth_m, 0.0) for x, y in points)
        if route_time_s(vehicle, route) >= budget_s:
            break
    passes = points + points[::-1]
    laps = math.ceil(budget_s * vehicle.cruise_speed_m_s / max(_length(passes), 1e-9)) + 1
    return fit_route(vehicle, passes * laps, budget_s, hold_s=0.0)


def lane_points(vehicle: PlannerVehicle, region: Region, lanes: int) -> list[tuple[float, float]]:
    """Lane ends of a boustrophedon with `lanes` equally spaced lanes, from the corner nearest the vehicle."""
    along_x = region.width_m >= region.height_m
    lo, hi = (region.west_m, region.east_m) if along_x else (region.south_m, region.north_m)
    c_lo, c_hi = (region.south_m, region.north_m) if along_x else (region.west_m, region.east_m)
    inset = _INSET * (hi - lo)
    ends = [lo + inset, hi - inset]
    across = [c_lo + (c_hi - c_lo) * (i + 0.5) / lanes for i in range(lanes)]
    start_along, start_across = (
        (vehicle.start_x_m, vehicle.start_y_m) if along_x else (vehicle.start_y_m, vehicle.start_x_m)
    )
    if abs(start_across - across[-1]) < abs(start_across - across[0]):
        across.reverse()
    if abs(start_along - ends[1]) < abs(start_along - ends[0]):
        ends.reverse()
    points = []
    for i, c in enumerate(across):
        for a in ends if i % 2 == 0 else ends[::-1]:
            points.append((a, c) if along_x else (c, a))
    return points


def strip(region: Region, k: int, n: int) -> Region:
    """The k-th of n equal strips across the region's shorter side."""
    if region.width_m >= region.height_m:
        h = region.height_m / n
        return Region(region.west_m, region.south_m + k * h, region.east_m, region.south_m + (k + 1) * h)
    w = region.width_m / n
    return Region(region.west_m + k * w, region.south_m, region.west_m + (k + 1) * w, region.north_m)


def _length(points: list[tuple[float, float]]) -> float:
    return sum(math.dist(a, b) for a, b in itertools.pairwise(points))
