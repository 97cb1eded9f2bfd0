"""The planners' one interface: Phase-0 samples, region, vehicles, budget and seed in; routes out.

Everything is in projected metres (x east, y north) of one frame, e.g. a grid's CRS. A route is
what a mission file holds: waypoints in order, each with a depth and a hold time; the vehicle
starts at its start position on the surface.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Region:
    """A rectangle of water in projected metres."""

    west_m: float
    south_m: float
    east_m: float
    north_m: float

    @property
    def width_m(self) -> float:
        """East-west extent."""
        return self.east_m - self.west_m

    @property
    def height_m(self) -> float:
        """North-south extent."""
        return self.north_m - self.south_m


@dataclass(frozen=True)
class PlannerVehicle:
    """A vehicle as a planner sees it: where it starts, how fast it goes, how long it holds, how deep."""

    id: str
    start_x_m: float
    start_y_m: float
    cruise_speed_m_s: float
    hold_s: float  # time spent sampling at each waypoint
    depth_m: float


@dataclass(frozen=True, eq=False)
class PlannerInput:
    """What every planner gets: the Phase-0 samples, the region, the vehicles, the budget and a seed."""

    x_m: np.ndarray
    y_m: np.ndarray
    value: np.ndarray  # the variable at each sample, e.g. temperature_c
    region: Region
    vehicles: tuple[PlannerVehicle, ...]
    budget_s: float  # mission time each vehicle may use
    seed: int


@dataclass(frozen=True)
class Waypoint:
    """One mission waypoint: position, depth and hold time (whole seconds, as ArduSub stores it)."""

    x_m: float
    y_m: float
    depth_m: float
    hold_s: float


#: One vehicle's mission: its waypoints in order.
Route = tuple[Waypoint, ...]
#: A planner: one route per vehicle of the input, in the input's order.
Planner = Callable[[PlannerInput], tuple[Route, ...]]


def leg_s(vehicle: PlannerVehicle, a: tuple[float, float, float], b: tuple[float, float, float]) -> float:
    """Time of the straight leg from `a` to `b` (x, y, depth) at cruise speed."""
    return math.dist(a, b) / vehicle.cruise_speed_m_s


def route_time_s(vehicle: PlannerVehicle, route: Route) -> float:
    """Mission time of a route: from the start on the surface, every leg at cruise speed, every hold."""
    here = (vehicle.start_x_m, vehicle.start_y_m, 0.0)
    total = 0.0
    for w in route:
        there = (w.x_m, w.y_m, w.depth_m)
        total += leg_s(vehicle, here, there) + w.hold_s
        here = there
    return total


def fit_route(
    vehicle: PlannerVehicle, points: list[tuple[float, float]], budget_s: float, hold_s: float | None = None
) -> Route:
    """Waypoints at `points` in order, holding at each, until the budget is spent.

    A hold the budget cuts short keeps its whole seconds (ArduSub stores whole seconds), and the
    leg the budget ends on gets a last waypoint where the time runs out, so the mission uses its
    budget to the millisecond; when `points` end first, the route ends early.
    """
    hold = vehicle.hold_s if hold_s is None else hold_s
    here = (vehicle.start_x_m, vehicle.start_y_m, 0.0)
    left = budget_s
    route: list[Waypoint] = []
    for x, y in points:
        there = (x, y, vehicle.depth_m)
        leg = leg_s(vehicle, here, there)
        if leg > left:
            if left > 0:
                f = left / leg
                x_m, y_m, depth_m = (a + f * (b - a) for a, b in zip(here, there, strict=True))
                route.append(Waypoint(x_m, y_m, depth_m, 0.0))
            break
        stay = min(hold, float(math.floor(left - leg)))
        route.append(Waypoint(x, y, vehicle.depth_m, stay))
        left -= leg + stay
        here = there
    return tuple(route)
