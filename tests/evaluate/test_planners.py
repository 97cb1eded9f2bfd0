"""The planners library: every planner spends its budget, stays in the region, and does what its name says."""

from __future__ import annotations

import numpy as np
import pytest

from uwmarl_cli.planners import (
    PLANNERS,
    PlannerInput,
    PlannerVehicle,
    Region,
    Waypoint,
    fit_route,
    greedy,
    lawnmower,
    random_waypoints,
    route_time_s,
)

REGION = Region(-50.0, -20.0, 50.0, 20.0)
VEHICLES = (
    PlannerVehicle("a", -50.0, -22.0, 0.5, 6.0, 0.3),
    PlannerVehicle("b", 50.0, -22.0, 0.5, 6.0, 1.5),
)


def _input(budget_s: float, seed: int = 0, vehicles: tuple[PlannerVehicle, ...] = VEHICLES) -> PlannerInput:
    """Phase-0-like samples on two lanes; the water is noisy only around (25, 10)."""
    rng = np.random.default_rng(seed)
    x = np.tile(np.linspace(-49.0, 49.0, 400), 2)
    y = np.repeat([-10.0, 10.0], 400)
    noisy = np.hypot(x - 25.0, y - 10.0) < 8.0
    value = 20.0 + 0.01 * x + rng.normal(0.0, 0.01, x.size) + noisy * rng.normal(0.0, 0.2, x.size)
    return PlannerInput(x, y, value, REGION, vehicles, budget_s, seed)


@pytest.mark.parametrize("name", sorted(PLANNERS))
@pytest.mark.parametrize("budget_s", [30.0, 400.0, 2500.0])
def test_every_planner_spends_its_budget_inside_the_region(name: str, budget_s: float) -> None:
    routes = PLANNERS[name](_input(budget_s))
    assert len(routes) == len(VEHICLES)
    for vehicle, route in zip(VEHICLES, routes, strict=True):
        assert route_time_s(vehicle, route) == pytest.approx(budget_s, rel=0.01)
        for w in route:
            assert REGION.west_m <= w.x_m <= REGION.east_m and REGION.south_m <= w.y_m <= REGION.north_m
            assert w.hold_s == int(w.hold_s) and 0 <= w.hold_s <= vehicle.hold_s
        # Every waypoint but the last (where the budget may end on the way) is at the sampling depth.
        assert all(w.depth_m == vehicle.depth_m for w in route[:-1])


def test_fit_route_ends_on_the_leg_where_the_budget_runs_out() -> None:
    v = PlannerVehicle("a", 0.0, 0.0, 1.0, 5.0, 0.0)
    route = fit_route(v, [(10.0, 0.0), (20.0, 0.0), (30.0, 0.0)], 32.5)
    assert route == (Waypoint(10.0, 0.0, 0.0, 5.0), Waypoint(20.0, 0.0, 0.0, 5.0), Waypoint(22.5, 0.0, 0.0, 0.0))
    # A hold the budget cuts keeps its whole seconds; the rest goes on towards the next point.
    cut = fit_route(v, [(10.0, 0.0), (20.0, 0.0)], 12.5)
    assert cut == (Waypoint(10.0, 0.0, 0.0, 2.0), Waypoint(0.5 + 10.0, 0.0, 0.0, 0.0))
    # Points that run out first leave the route short.
    assert route_time_s(v, fit_route(v, [(10.0, 0.0)], 100.0)) == 15.0


def test_lawnmower_lanes_get_closer_as_the_budget_grows() -> None:
    def lanes(budget_s: float) -> int:
        (route, _) = lawnmower(_input(budget_s))
        return len({round(w.y_m, 6) for w in route[:-1]})

    assert lanes(400.0) < lanes(1200.0) < lanes(4000.0)


def test_random_waypoints_follow_the_seed() -> None:
    assert random_waypoints(_input(600.0, seed=1)) == random_waypoints(_input(600.0, seed=1))
    assert random_waypoints(_input(600.0, seed=1)) != random_waypoints(_input(600.0, seed=2))


def test_greedy_takes_the_most_variable_water_and_tours_what_it_took() -> None:
    one = (VEHICLES[0],)
    # Time for the most variable cell and a few on the way there, in tour order from the start.
    (route,) = greedy(_input(300.0, vehicles=one))
    held = [w for w in route if w.hold_s == one[0].hold_s]
    assert any(np.hypot(w.x_m - 25.0, w.y_m - 10.0) < 10.0 for w in held)
    # Tour order: the route is shorter than visiting the same cells in the order of their rank.
    by_rank = sorted(held, key=lambda w: np.hypot(w.x_m - 25.0, w.y_m - 10.0))
    assert route_time_s(one[0], tuple(held)) < route_time_s(one[0], tuple(by_rank))


@pytest.mark.parametrize("name", ["greedy", "informative"])
def test_adaptive_planners_spend_more_time_in_the_noisy_water_than_the_lawnmower(name: str) -> None:
    inp = _input(900.0)

    def near_share(routes: tuple[tuple[Waypoint, ...], ...]) -> float:
        points = [w for r in routes for w in r]
        return float(np.mean([np.hypot(w.x_m - 25.0, w.y_m - 10.0) < 15.0 for w in points]))

    assert near_share(PLANNERS[name](inp)) > near_share(lawnmower(inp))
