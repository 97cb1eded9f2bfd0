"""Tours: cheapest insertion of points into open paths that start at the vehicles."""

from __future__ import annotations

import math
from collections.abc import Sequence

from uwmarl_cli.planners.model import PlannerVehicle, Waypoint, fit_route, route_time_s


def _insertion(path: list[tuple[float, float]], start: tuple[float, float], p: tuple[float, float]) -> tuple[int, float]:
    """Where inserting `p` into the open path from `start` lengthens it least, and by how much (m)."""
    best_at, best = len(path), math.dist(path[-1] if path else start, p)
    prev = start
    for i, q in enumerate(path):
        extra = math.dist(prev, p) + math.dist(p, q) - math.dist(prev, q)
        if extra < best:
            best_at, best = i, extra
        prev = q
    return best_at, best


def ranked_tours(
    vehicles: Sequence[PlannerVehicle], points: Sequence[tuple[float, float]], budget_s: float
) -> list[list[tuple[float, float]]]:
    """Give points in rank order to the vehicle whose tour they lengthen least, while its tour fits the budget.

    Each vehicle's tour stays in cheapest-insertion order; a point no vehicle can take within
    its budget is passed over.
    """
    tours: list[list[tuple[float, float]]] = [[] for _ in vehicles]
    for p in points:
        best: tuple[float, int, int] | None = None
        for k, v in enumerate(vehicles):
            start = (v.start_x_m, v.start_y_m)
            at, extra_m = _insertion(tours[k], start, p)
            trial = [*tours[k][:at], p, *tours[k][at:]]
            t = _time(v, trial)
            if t <= budget_s and (best is None or extra_m < best[0]):
                best = (extra_m, k, at)
        if best is not None:
            _, k, at = best
            tours[k].insert(at, p)
    return tours


def _time(vehicle: PlannerVehicle, tour: list[tuple[float, float]]) -> float:
    route = tuple(Waypoint(x, y, vehicle.depth_m, vehicle.hold_s) for x, y in tour)
    return route_time_s(vehicle, route)


def filled_routes(
    vehicles: Sequence[PlannerVehicle], points: Sequence[tuple[float, float]], budget_s: float
) -> tuple[tuple[Waypoint, ...], ...]:
    """Ranked tours, each continued through the ranking again until its vehicle's budget is spent."""
    tours = ranked_tours(vehicles, points, budget_s)
    routes = []
    for v, tour in zip(vehicles, tours, strict=True):
        # Time left after the tour goes to the ranking once more, from the tour's end: the
        # vehicle revisits the best points rather than idling.
        again = list(points) * max(1, _repeats(v, points, budget_s))
        routes.append(fit_route(v, tour + again, budget_s))
    return tuple(routes)


def _repeats(vehicle: PlannerVehicle, points: Sequence[tuple[float, float]], budget_s: float) -> int:
    """How many passes over the points the budget could hold at most (each hold at least one second)."""
    return int(budget_s / max(vehicle.hold_s, 1.0) / max(1, len(points))) + 1
