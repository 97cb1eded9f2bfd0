"""Refined region grids and greedy rollouts on hand-made maps with known answers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from common import plan_vehicle

from uwmarl_cli.grid import GridMaps, GridSpec, expand_reward
from uwmarl_cli.marl.comms import Survey
from uwmarl_cli.marl.options import Comms
from uwmarl_cli.plan.fleet import Vehicle
from uwmarl_cli.plan.route import (
    RoiGrid,
    Route,
    SearchedCells,
    fit_routes,
    greedy_routes,
    refine_roi,
    roi_survey,
    time_routes,
)

WEST, NORTH = 500_000.0, 4_500_000.0
LEFT, RIGHT, UP, DOWN = range(4)


def _maps(var: np.ndarray, cell_m: float = 10.0) -> GridMaps:
    rows, cols = var.shape
    spec = GridSpec(rows, cols, cell_m, cell_m, "EPSG:32618", WEST, NORTH)
    observed = np.isfinite(var)
    nan = np.full(var.shape, np.nan)
    return GridMaps(
        spec=spec,
        variable="temperature_c",
        ddof=1,
        min_samples=2,
        layer=None,
        count=np.where(observed, 10, 0),
        mean=nan,
        var=var,
        std=np.sqrt(var),
        min=nan,
        max=nan,
        observed=observed,
        reward_raw=var,
        reward_expanded=expand_reward(var),
    )


def _vehicle(vid: str, usable_wh: float = 1e6, threshold: float = 0.0, items: int = 100) -> Vehicle:
    # 1 m/s at 3600 W: one Wh per metre and per second of hold; one second per cell.
    return plan_vehicle(
        vid,
        energy_wh=usable_wh,
        capacity_wh=max(usable_wh, 1.0),
        power_w=3600.0,
        time_per_cell_s=1.0,
        reward_threshold=threshold,
        sampling_depth_m=2.0,
        max_mission_items=items,
    )


def test_refined_reward_comes_from_the_samples_in_each_sub_cell_and_gaps_inherit_the_parent() -> None:
    var = np.array([[4.0, 1.0], [1.0, 1.0]])
    maps = _maps(var)
    # Sub-cells of (0, 0) are 5 m: north-west gets values 1, 3 (var 2), north-east 10, 10, 13
    # (var 3), south-west a single sample (too few), south-east none.
    x = np.array([WEST + 2, WEST + 3, WEST + 7, WEST + 8, WEST + 6, WEST + 1, WEST + 15])
    y = np.array([NORTH - 2, NORTH - 3, NORTH - 1, NORTH - 2, NORTH - 4, NORTH - 7, NORTH - 2])
    values = np.array([1.0, 3.0, 10.0, 10.0, 13.0, 5.0, 99.0])
    grid = refine_roi(maps, [(0, 0)], 2, x, y, values, "raw")
    assert (grid.spec.rows, grid.spec.cols, grid.spec.cell_width_m) == (2, 2, 5.0)
    assert (grid.spec.west_m, grid.spec.north_m) == (WEST, NORTH)
    assert grid.count.tolist() == [[2, 3], [1, 0]]
    np.testing.assert_allclose(grid.reward, [[2.0, 3.0], [4.0, 4.0]])
    expanded = refine_roi(maps, [(0, 0)], 2, x, y, values, "expanded")
    np.testing.assert_allclose(expanded.reward, expand_reward(np.array([[2.0, 3.0], [4.0, 4.0]])))


def test_refined_grid_covers_the_bounding_box_and_marks_cells_outside_the_region() -> None:
    maps = _maps(np.ones((3, 3)))
    grid = refine_roi(maps, [(1, 1), (1, 2), (2, 2)], 2, np.array([]), np.array([]), np.array([]), "raw")
    assert (grid.spec.rows, grid.spec.cols, grid.row0, grid.col0) == (4, 4, 2, 2)
    assert (grid.spec.west_m, grid.spec.north_m) == (WEST + 10.0, NORTH - 10.0)
    assert grid.in_roi.tolist() == [
        [True] * 4,
        [True] * 4,
        [False, False, True, True],
        [False, False, True, True],
    ]
    assert np.isnan(grid.reward[~grid.in_roi]).all()
    assert (grid.reward[grid.in_roi] == 1.0).all()


def _strip(reward: list[float]) -> RoiGrid:
    """A 1 × n region of 1 m cells."""
    n = len(reward)
    spec = GridSpec(1, n, 1.0, 1.0, "EPSG:32618", WEST, NORTH)
    return RoiGrid(spec, 1, 0, 0, np.ones((1, n), dtype=bool), np.zeros((1, n)), np.array([reward]))


def _q_prefer(n: int, action: int) -> np.ndarray:
    q = np.zeros((n, 4))
    q[:, action] = 1.0
    return q


START = (WEST - 0.5, NORTH - 0.5)  # 1 m west of the first cell's centre


def test_rollout_follows_the_policy_and_skips_cells_below_the_threshold() -> None:
    grid = _strip([5.0, 5.0, 0.5, 5.0])
    (route,) = greedy_routes(1, grid, _q_prefer(4, RIGHT), [_vehicle("a", threshold=1.0)], [START], {})
    assert route.cells == ((0, 0), (0, 1), (0, 3))
    assert route.below_threshold == 1
    assert route.end == "no eligible cell left in the region"
    assert route.x_m == (WEST + 0.5, WEST + 1.5, WEST + 3.5)
    # 1 m in, 3 m along, 4 m back; three 1 s holds; 1 Wh per metre and per second.
    assert route.travel_m == pytest.approx(8.0)
    vehicle = _vehicle("a")
    (time,) = time_routes([route], [vehicle], Comms(), roi_survey(grid, [vehicle]), seed=0).routes
    assert time.parts_s == {"moving": 8.0, "sampling": 3.0, "surfacing": 0.0, "channel": 0.0}
    assert (time.total_s, time.energy_wh) == (11.0, pytest.approx(11.0))


def test_vehicles_share_the_searched_cells_table_and_never_sample_a_cell_twice() -> None:
    grid = _strip([1.0] * 6)
    east = (WEST + 6.5, NORTH - 0.5)
    searched: SearchedCells = {(0, 9): "elsewhere"}
    q = _q_prefer(6, RIGHT)
    west_route, east_route = greedy_routes(
        2, grid, q, [_vehicle("w"), _vehicle("e")], [START, east], searched
    )
    # "w" goes east by the policy; "e" enters at the cell nearest its start, finds its policy
    # neighbour off the grid and falls back to the nearest free cell, walking west.
    assert west_route.cells == ((0, 0), (0, 1), (0, 2))
    assert east_route.cells == ((0, 5), (0, 4), (0, 3))
    assert searched == {(0, 9): "elsewhere"} | {(0, c): "w" for c in range(3)} | {
        (0, c): "e" for c in (3, 4, 5)
    }


def test_rollout_stops_when_the_next_cell_and_the_way_home_exceed_the_energy() -> None:
    grid = _strip([1.0] * 5)
    # n cells in a row cost (1 + (n - 1) + n) m plus n s: 3n Wh. 6.5 Wh allows two.
    (route,) = greedy_routes(1, grid, _q_prefer(5, RIGHT), [_vehicle("a", usable_wh=6.5)], [START], {})
    assert route.cells == ((0, 0), (0, 1))
    vehicle = _vehicle("a", usable_wh=6.5)
    (time,) = time_routes([route], [vehicle], Comms(), roi_survey(grid, [vehicle]), seed=0).routes
    assert time.energy_wh == pytest.approx(6.0)
    assert route.end.startswith("energy budget")


def test_routes_the_surfacings_put_over_budget_are_cut_to_the_longest_that_fits() -> None:
    grid = _strip([1.0] * 16)
    vehicles = [_vehicle("w", usable_wh=60.0), _vehicle("e", usable_wh=60.0)]
    searched: SearchedCells = {}
    starts = [START, (WEST + 16.5, NORTH - 0.5)]
    rolled = greedy_routes(1, grid, _q_prefer(16, RIGHT), vehicles, starts, searched)
    assert [len(r.cells) for r in rolled] == [8, 8]  # moving and sampling alone: 3 Wh per cell, 24 Wh
    survey = roi_survey(grid, vehicles)
    comms = Comms("underwater", surfacing_s=10.0, slot_s=0.5)
    # Per cell: 2 m of moving (in and back included), a 1 s hold, a 10 s surfacing together and
    # two 0.5 s slots: 14 Wh, so 60 Wh holds four cells each. Once "e" is done, "w" surfaces for
    # nobody: its fifth cell costs 3 Wh, a sixth would be 62 Wh.
    fitted, team = fit_routes(rolled, vehicles, comms, survey, 0, grid, searched)
    assert [len(r.cells) for r in fitted] == [5, 4]
    assert [r.cells for r in fitted] == [rolled[0].cells[:5], rolled[1].cells[:4]]
    assert fitted[0].legs_m == pytest.approx((1.0, 1.0, 1.0, 1.0, 1.0, 5.0))
    assert {r.end for r in fitted} == {"energy budget with surfacing and channel (60.0 Wh usable)"}
    assert sorted(searched) == sorted((0, c) for r in fitted for _, c in r.cells)
    assert [t.energy_wh for t in team.routes] == pytest.approx([59.0, 56.0])
    assert team == time_routes(fitted, vehicles, comms, survey, seed=0)
    # One more cell for either vehicle puts a vehicle over its 60 Wh.
    for longer in ([rolled[0].first(6, ""), fitted[1]], [fitted[0], rolled[1].first(5, "")]):
        energy = [t.energy_wh for t in time_routes(longer, vehicles, comms, survey, seed=0).routes]
        assert max(energy) > 60.0


def test_routes_that_fit_are_kept_whole_and_a_vehicle_that_cannot_afford_one_cell_gets_none() -> None:
    vehicles, routes, survey = _two_routes()
    grid = _strip([1.0] * 6)
    searched: SearchedCells = {(0, c): "w" for c in range(6)}
    ideal = fit_routes(routes, vehicles, Comms(), survey, 0, grid, dict(searched))
    assert ideal == (tuple(routes), time_routes(routes, vehicles, Comms(), survey, seed=0))
    poor = [vehicles[0], _vehicle("e", usable_wh=5.0)]  # one cell underwater costs 13.5 Wh or more
    fitted, team = fit_routes(routes, poor, Comms("underwater"), survey, 0, grid, searched)
    assert fitted[0] == routes[0] and fitted[1].cells == () and fitted[1].legs_m == ()
    assert team.routes[1].total_s == 0.0
    assert sorted(searched) == [(0, c) for c in range(6) if (0, c) not in routes[1].cells]


def test_the_rollout_budgets_on_the_clock_so_ideal_timing_never_cuts_a_route() -> None:
    grid = _strip([1.0] * 8)
    # At 0.6 m/s a 1 m leg takes 1.6667 s, 1667 ms on the clock: four cells (8 m, four 1 s holds)
    # take 17.333 s unrounded and 17.335 s on the clock, so a budget of exactly 17.333 Wh holds three.
    usable = 8 / 0.6 + 4
    slow = dataclasses.replace(_vehicle("a", usable_wh=usable), cruise_speed_m_s=0.6)
    survey = roi_survey(grid, [slow])
    searched: SearchedCells = {}
    (route,) = greedy_routes(1, grid, _q_prefer(8, RIGHT), [slow], [START], searched)
    assert len(route.cells) == 3 and route.end.startswith("energy budget (")
    (kept,), team = fit_routes([route], [slow], Comms(), survey, 0, grid, searched)
    assert kept == route and team.routes[0].energy_wh <= usable
    roomy = dataclasses.replace(slow, energy_wh=2 * usable, capacity_wh=2 * usable)
    four = greedy_routes(
        1, grid, _q_prefer(8, RIGHT), [dataclasses.replace(roomy, max_mission_items=5)], [START], {}
    )
    (time,) = time_routes(four, [slow], Comms(), survey, seed=0).routes
    assert len(four[0].cells) == 4 and time.total_s == pytest.approx(17.335) and time.energy_wh > usable


def test_rollout_respects_the_mission_item_limit_counting_home() -> None:
    grid = _strip([1.0] * 5)
    (route,) = greedy_routes(1, grid, _q_prefer(5, RIGHT), [_vehicle("a", items=3)], [START], {})
    assert len(route.cells) == 2
    assert route.end.startswith("mission item limit")


def test_rollout_prefers_the_neighbour_of_highest_q() -> None:
    spec = GridSpec(3, 3, 1.0, 1.0, "EPSG:32618", WEST, NORTH)
    grid = RoiGrid(spec, 1, 0, 0, np.ones((3, 3), dtype=bool), np.zeros((3, 3)), np.ones((3, 3)))
    q = _q_prefer(9, DOWN)
    q[6, RIGHT] = 2.0  # at the south-west corner, turn east
    q[7, UP] = 3.0
    centre_nw = (WEST + 0.5, NORTH - 0.5)
    (route,) = greedy_routes(1, grid, q, [_vehicle("a")], [centre_nw], {})
    assert route.cells[:5] == ((0, 0), (1, 0), (2, 0), (2, 1), (1, 1))
    assert len(set(route.cells)) == 9


def _two_routes() -> tuple[list[Vehicle], list[Route], Survey]:
    """Vehicles "w" and "e" sharing a 1 × 6 strip from opposite ends, three cells each."""
    grid = _strip([1.0] * 6)
    vehicles = [_vehicle("w"), _vehicle("e")]
    routes = greedy_routes(1, grid, _q_prefer(6, RIGHT), vehicles, [START, (WEST + 6.5, NORTH - 0.5)], {})
    return vehicles, list(routes), roi_survey(grid, vehicles)


def test_underwater_team_surfaces_together_after_every_cell_and_the_parts_add_up() -> None:
    vehicles, routes, survey = _two_routes()
    comms = Comms("underwater", surfacing_s=10.0, slot_s=0.5)
    team = time_routes(routes, vehicles, comms, survey, seed=0)
    assert (team.cells_between_surfacings, team.surfacings, team.collisions) == (1, 3, 0)
    for time in team.routes:
        # 1 m in, 2 m along, 3 m back at 1 m/s; three 1 s holds; three 10 s surfacings, each with
        # one 0.5 s slot per vehicle; the two routes are mirror images, so nobody waits for the other.
        assert time.parts_s == {"moving": 6.0, "sampling": 3.0, "surfacing": 30.0, "channel": 3.0}
        assert time.total_s == sum(time.parts_s.values()) == 42.0
        assert time.energy_wh == pytest.approx(42.0)


def test_surface_team_waits_for_the_channel_deterministically_under_a_seed() -> None:
    vehicles, routes, survey = _two_routes()
    comms = Comms("surface", slot_s=0.5, backoff_slots=4)
    team = time_routes(routes, vehicles, comms, survey, seed=3)
    assert team.surfacings == 0 and team.collisions >= 1  # both finish their first cell at the same instant
    assert time_routes(routes, vehicles, comms, survey, seed=3) == team
    ideal = time_routes(routes, vehicles, Comms(), survey, seed=3)
    for time, alone in zip(team.routes, ideal.routes, strict=True):
        assert time.parts_s["channel"] > 0 and time.parts_s["surfacing"] == 0
        assert (time.parts_s["moving"], time.parts_s["sampling"]) == (
            alone.parts_s["moving"],
            alone.parts_s["sampling"],
        )
        assert time.total_s == pytest.approx(sum(time.parts_s.values()), abs=1e-9)
