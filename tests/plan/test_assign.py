"""Vehicle assignment on hand-made costs: slots, costs, both modes and the energy rule."""

from __future__ import annotations

import numpy as np
import pytest
from common import plan_vehicle
from hypothesis import given, settings
from hypothesis import strategies as st

from uwmarl_cli.plan.assign import (
    allot_slots,
    assign_optimal,
    assign_paper,
    assign_vehicles,
    vehicle_costs,
)
from uwmarl_cli.plan.fleet import Vehicle


def _vehicle(vid: str, energy_wh: float, reserve_pct: float = 0.0) -> Vehicle:
    return plan_vehicle(vid, energy_wh=energy_wh, reserve_pct=reserve_pct)


@pytest.mark.parametrize(
    ("priority", "n", "slots"),
    [
        ([0.5, 0.3, 0.2], 2, [1, 1, 0]),  # fewer vehicles than regions: highest Λ first
        ([0.2, 0.5, 0.3], 1, [0, 1, 0]),
        ([0.5, 0.3, 0.2], 3, [1, 1, 1]),
        ([0.6, 0.3, 0.1], 6, [3, 2, 1]),  # spare 3: quotas 1.8, 0.9, 0.3 → largest remainders
        ([0.5, 0.5], 3, [2, 1]),  # tie goes to the first (higher-ranked) region
        ([0.0, 0.0], 4, [2, 2]),
        ([0.7], 0, [0]),
    ],
)
def test_slots_are_at_least_one_per_region_then_proportional_to_priority(
    priority: list[float], n: int, slots: list[int]
) -> None:
    got = allot_slots(priority, n)
    assert got.tolist() == slots
    assert got.sum() == n


def test_cost_is_scaled_distance_plus_psi_times_scaled_energy() -> None:
    distance = np.array([[100.0, 50.0], [200.0, 0.0]])
    cost, d_hat, e_hat = vehicle_costs(distance, np.array([100.0, 50.0]), psi=-0.4)
    assert d_hat.tolist() == [[0.5, 0.25], [1.0, 0.0]]
    assert e_hat.tolist() == [1.0, 0.5]
    np.testing.assert_allclose(cost, [[0.1, 0.05], [0.6, -0.2]])


def test_paper_is_greedy_by_region_and_optimal_minimises_the_total() -> None:
    cost = np.array([[0.1, 0.2], [0.5, 1.5]])
    feasible = np.ones((2, 2), dtype=bool)
    slots = np.array([1, 1])
    # Region 0 (higher Λ) takes its cheapest vehicle: 0.1 + 1.5 = 1.6 in total.
    assert assign_paper(cost, feasible, slots).tolist() == [0, 1]
    # The optimum swaps them: 0.2 + 0.5 = 0.7.
    assert assign_optimal(cost, feasible, slots).tolist() == [1, 0]


def test_infeasible_pairs_are_never_chosen_and_idle_vehicles_join_a_region_they_can_serve() -> None:
    cost = np.array([[0.1, 0.2, 0.3], [0.5, 0.6, 0.25]])
    # Only vehicle 2 can reach region 1; vehicle 0 can reach nothing.
    feasible = np.array([[False, True, True], [False, False, True]])
    slots = np.array([2, 1])
    # Greedy: region 0 fills both its slots first and region 1 is left without a vehicle.
    assert assign_paper(cost, feasible, slots).tolist() == [-1, 0, 0]
    # The optimum gives region 1 its only feasible vehicle (0.2 + 0.25 beats 0.2 + 0.3).
    assert assign_optimal(cost, feasible, slots).tolist() == [-1, 0, 1]
    # With region 1 out of everyone's reach, vehicle 2 joins region 0 beyond its slots.
    feasible[1, 2] = False
    for solve in (assign_paper, assign_optimal):
        assert solve(cost, feasible, np.array([1, 1])).tolist() == [-1, 0, 0]


def test_energy_rule_round_trip_plus_share_of_the_region() -> None:
    # One region of 6 cells 5 m apart, two vehicles 100 m away: share = 3 cells. Needed:
    # (2·100 + 2·5) m at 1 m/s + 3 · 10 s = 240 s at 360 W = 24 Wh.
    vehicles = [_vehicle("exact", 24.0), _vehicle("short", 23.9)]
    report = assign_vehicles([1], [1.0], [6], vehicles, np.array([[100.0, 100.0]]), 5.0, psi=0.0)
    assert report.slots == (2,)
    assert [p.required_wh for p in report.pairs] == pytest.approx([24.0, 24.0])
    assert [p.share_cells for p in report.pairs] == [3, 3]
    assert [p.feasible for p in report.pairs] == [True, False]
    for mode in ("paper", "optimal"):
        exact, short = report.chosen(mode).decisions
        assert exact.roi == 1
        assert short.roi is None
        assert "23.9 Wh usable cannot cover travel + sampling" in short.reason
        assert "region 1 needs 24.0 Wh" in short.reason


def test_vehicle_without_usable_energy_above_reserve_is_left_out_and_frees_its_slot() -> None:
    vehicles = [_vehicle("low", 20.0, reserve_pct=20.0), _vehicle("ok", 90.0, reserve_pct=20.0)]
    report = assign_vehicles([1], [1.0], [1], vehicles, np.array([[10.0, 10.0]]), 1.0, psi=0.0)
    assert report.slots == (1,)
    low, ok = report.paper.decisions
    assert low.roi is None
    assert "no usable energy" in low.reason
    assert ok.roi == 1
    assert report.paper.vehicles_for(1) == ("ok",)


def test_negative_psi_prefers_the_vehicle_with_more_energy() -> None:
    vehicles = [_vehicle("near", 30.0), _vehicle("full", 100.0)]
    distance = np.array([[10.0, 12.0]])
    prefers = {psi: assign_vehicles([7], [1.0], [1], vehicles[:], distance, 1.0, psi) for psi in (0.0, -1.0)}
    # With both vehicles in the one region, the cost ranking shows in the reasons' rank.
    assert "rank 1" in prefers[0.0].paper.decisions[0].reason
    assert "rank 1" in prefers[-1.0].paper.decisions[1].reason
    # With one slot per region and two regions, the preferred vehicle takes the first region.
    two = np.array([[10.0, 12.0], [10.0, 12.0]])
    assert assign_vehicles([1, 2], [1.0, 0.5], [1, 1], vehicles, two, 1.0, 0.0).paper.vehicles_for(1) == (
        "near",
    )
    assert assign_vehicles([1, 2], [1.0, 0.5], [1, 1], vehicles, two, 1.0, -1.0).paper.vehicles_for(1) == (
        "full",
    )


def test_no_region_leaves_every_vehicle_out_with_a_reason() -> None:
    report = assign_vehicles([], [], [], [_vehicle("a", 50.0)], np.zeros((0, 1)), 1.0, -0.5)
    assert report.optimal.decisions[0].roi is None
    assert report.optimal.decisions[0].reason == "no region of interest to serve"


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 4).flatmap(
        lambda r: st.tuples(
            st.just(r),
            st.integers(r, 6),
            st.lists(st.floats(-1.0, 2.0), min_size=r * 6, max_size=r * 6),
        )
    )
)
def test_optimal_never_costs_more_than_paper_when_every_pair_is_feasible(
    case: tuple[int, int, list[float]],
) -> None:
    regions, n, values = case
    cost = np.array(values[: regions * n]).reshape(regions, n)
    feasible = np.ones_like(cost, dtype=bool)
    slots = allot_slots(np.linspace(1.0, 0.1, regions), n)
    paper, optimal = assign_paper(cost, feasible, slots), assign_optimal(cost, feasible, slots)
    for choice in (paper, optimal):
        assert (choice >= 0).all()
        assert np.bincount(choice, minlength=regions).tolist() == slots.tolist()
    columns = np.arange(n)
    assert cost[optimal, columns].sum() <= cost[paper, columns].sum() + 1e-9
