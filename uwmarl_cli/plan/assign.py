"""Which vehicle goes to which region of interest (docs/design.md §7, the paper's Algorithm 1).

Rules, in order:

1. Usable energy e_j is what a vehicle has above its reserve; a vehicle with none is left out.
2. Slots: the n vehicles with usable energy are shared among the R regions in proportion to
   Λ. Every region gets one slot first (if n < R only the n highest-Λ regions do), the other
   n − R go by largest remainder of (n − R)·Λ_i/ΣΛ (ties to the higher-Λ region).
3. Cost of vehicle j for region i: d̂_ij + Ψ·ê_j, with d_ij the distance (m) from the vehicle's
   start to the nearest cell centre of the region, d̂ = d / max d and ê = e / max e over the
   fleet. Ψ < 0 favours vehicles with more energy, Ψ > 0 spares them, Ψ = 0 is distance alone.
4. Feasibility: vehicle j can serve region i if e_j covers the round trip 2·d_ij, plus its share
   of the region — ceil(cells_i / slots_i) cells, each held for the vehicle's time per cell and
   one cell apart — at cruise speed and power draw. Infeasible pairs are never chosen.
5. `paper`: regions in decreasing Λ each take, among the vehicles still free, the feasible ones
   of lowest cost until their slots are full. `optimal`: the same costs as an assignment problem
   over the slots (`scipy.optimize.linear_sum_assignment`): the most slots filled with feasible
   pairs, and among those the minimum total cost.
6. In both modes a vehicle still free that can serve some region joins the highest-Λ one it can
   serve (a slot may have gone unfilled because its vehicles could not reach it).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from uwmarl_cli.plan.fleet import Vehicle
from uwmarl_cli.plan.options import AssignMode

# Far above any real cost (a few units: scaled distance plus Ψ times scaled energy).
_FILL_BONUS = 1e6


@dataclass(frozen=True)
class PairCost:
    """Everything the assignment knows about one (region, vehicle) pair."""

    roi: int
    vehicle: str
    distance_m: float
    distance_scaled: float
    energy_scaled: float
    cost: float
    share_cells: int
    required_wh: float
    feasible: bool


@dataclass(frozen=True)
class Decision:
    """Where one vehicle goes (`roi` None: left out) and why."""

    vehicle: str
    roi: int | None
    reason: str


@dataclass(frozen=True)
class Assignment:
    """The outcome of one assignment mode."""

    mode: AssignMode
    decisions: tuple[Decision, ...]  # fleet order
    total_cost: float

    def vehicles_for(self, roi: int) -> tuple[str, ...]:
        """The ids of the vehicles assigned to region `roi`, in fleet order."""
        return tuple(d.vehicle for d in self.decisions if d.roi == roi)


@dataclass(frozen=True)
class AssignmentReport:
    """Both assignment modes over the same costs, and the costs themselves."""

    slots: tuple[int, ...]  # per region, in the order given (decreasing Λ)
    pairs: tuple[PairCost, ...]
    paper: Assignment
    optimal: Assignment

    def chosen(self, mode: AssignMode) -> Assignment:
        """The assignment of `mode`."""
        return self.paper if mode == AssignMode.PAPER else self.optimal


def allot_slots(priority: Sequence[float], n_vehicles: int) -> np.ndarray:
    """Vehicles per region (rule 2): at least one each while vehicles last, the rest by Λ."""
    lam = np.asarray(priority, dtype=np.float64)
    slots = np.zeros(lam.size, dtype=np.int64)
    order = np.argsort(-lam, kind="stable")
    if n_vehicles < lam.size:
        slots[order[:n_vehicles]] = 1
        return slots
    slots[:] = 1
    spare = n_vehicles - lam.size
    total = float(lam.sum())
    weights = lam / total if total > 0.0 else np.full(lam.size, 1.0 / max(lam.size, 1))
    quota = spare * weights
    slots += np.floor(quota).astype(np.int64)
    remainder = quota - np.floor(quota)
    left = spare - int(np.floor(quota).sum())
    # Largest remainder; stable on −remainder after ordering by Λ, so ties go to higher Λ.
    by_remainder = order[np.argsort(-remainder[order], kind="stable")]
    slots[by_remainder[:left]] += 1
    return slots


def vehicle_costs(
    distance_m: np.ndarray, usable_wh: np.ndarray, psi: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return cost = d̂ + Ψ·ê (regions × vehicles), d̂ and ê (rule 3)."""
    d_peak = float(distance_m.max()) if distance_m.size else 0.0
    e_peak = float(usable_wh.max()) if usable_wh.size else 0.0
    d_hat = distance_m / d_peak if d_peak > 0.0 else np.zeros_like(distance_m)
    e_hat = usable_wh / e_peak if e_peak > 0.0 else np.zeros_like(usable_wh)
    return d_hat + psi * e_hat[np.newaxis, :], d_hat, e_hat


def assign_paper(cost: np.ndarray, feasible: np.ndarray, slots: np.ndarray) -> np.ndarray:
    """Rule 5, paper: per vehicle the region index it goes to, or −1; regions in given order."""
    choice = np.full(cost.shape[1], -1, dtype=np.int64)
    for i in range(cost.shape[0]):
        free = np.flatnonzero((choice < 0) & feasible[i])
        ranked = free[np.argsort(cost[i, free], kind="stable")]
        choice[ranked[: slots[i]]] = i
    return _place_leftovers(choice, feasible)


def assign_optimal(cost: np.ndarray, feasible: np.ndarray, slots: np.ndarray) -> np.ndarray:
    """Rule 5, optimal: minimum total cost over the slots; per vehicle a region index or −1."""
    slot_roi = np.repeat(np.arange(cost.shape[0]), slots)
    choice = np.full(cost.shape[1], -1, dtype=np.int64)
    if slot_roi.size:
        # Every feasible pair earns −_FILL_BONUS, so the solver first fills as many slots as it
        # can and only then minimises cost; infeasible pairs (0) are dropped below.
        matrix = np.where(feasible[slot_roi], cost[slot_roi] - _FILL_BONUS, 0.0)
        rows, cols = linear_sum_assignment(matrix)
        ok = feasible[slot_roi[rows], cols]
        choice[cols[ok]] = slot_roi[rows[ok]]
    return _place_leftovers(choice, feasible)


def _place_leftovers(choice: np.ndarray, feasible: np.ndarray) -> np.ndarray:
    # Rule 6: the first feasible region in the given (decreasing Λ) order.
    for j in np.flatnonzero(choice < 0):
        can = np.flatnonzero(feasible[:, j])
        if can.size:
            choice[j] = can[0]
    return choice


def assign_vehicles(
    roi_ids: Sequence[int],
    roi_priority: Sequence[float],
    roi_cells: Sequence[int],
    vehicles: Sequence[Vehicle],
    distance_m: np.ndarray,
    cell_step_m: float,
    psi: float,
) -> AssignmentReport:
    """Apply rules 1-6 in both modes.

    Args:
        roi_ids, roi_priority, roi_cells: per region (decreasing Λ), its id, Λ and the number of
            cells a vehicle would sample there (at the planning resolution).
        distance_m: (regions, vehicles) distance from each vehicle's start to each region.
        cell_step_m: distance between neighbouring cell centres at the planning resolution.
    """
    usable = np.array([v.usable_energy_wh for v in vehicles], dtype=np.float64)
    slots = allot_slots(roi_priority, int(np.count_nonzero(usable > 0.0)))
    cost, d_hat, e_hat = vehicle_costs(distance_m, usable, psi)
    share = [math.ceil(n / k) if k else int(n) for n, k in zip(roi_cells, slots, strict=True)]
    required = np.zeros(distance_m.shape, dtype=np.float64)
    for i, cells in enumerate(share):
        for j, v in enumerate(vehicles):
            required[i, j] = v.energy_for_wh(2.0 * distance_m[i, j] + (cells - 1) * cell_step_m, cells)
    feasible = (usable[np.newaxis, :] > 0.0) & (usable[np.newaxis, :] >= required)
    pairs = tuple(
        PairCost(
            roi=int(roi_ids[i]),
            vehicle=v.id,
            distance_m=float(distance_m[i, j]),
            distance_scaled=float(d_hat[i, j]),
            energy_scaled=float(e_hat[j]),
            cost=float(cost[i, j]),
            share_cells=share[i],
            required_wh=float(required[i, j]),
            feasible=bool(feasible[i, j]),
        )
        for i in range(len(roi_ids))
        for j, v in enumerate(vehicles)
    )

    def outcome(mode: AssignMode, choice: np.ndarray) -> Assignment:
        decisions = []
        total = 0.0
        for j, v in enumerate(vehicles):
            i = int(choice[j])
            if i >= 0:
                total += float(cost[i, j])
                decisions.append(
                    Decision(v.id, int(roi_ids[i]), _why_assigned(mode, i, j, choice, cost, slots))
                )
            else:
                decisions.append(Decision(v.id, None, _why_left_out(v, j, roi_ids, required, feasible)))
        return Assignment(mode=mode, decisions=tuple(decisions), total_cost=total)

    return AssignmentReport(
        slots=tuple(int(k) for k in slots),
        pairs=pairs,
        paper=outcome(AssignMode.PAPER, assign_paper(cost, feasible, slots)),
        optimal=outcome(AssignMode.OPTIMAL, assign_optimal(cost, feasible, slots)),
    )


def _why_assigned(
    mode: AssignMode, i: int, j: int, choice: np.ndarray, cost: np.ndarray, slots: np.ndarray
) -> str:
    members = np.flatnonzero(choice == i)
    rank = int(np.count_nonzero(cost[i, members] < cost[i, j])) + 1
    over = f"; one of {members.size} for {slots[i]} slot(s)" if members.size > slots[i] else ""
    how = "lowest cost among the free feasible vehicles" if mode == AssignMode.PAPER else "minimum total cost"
    return f"{how} (cost {cost[i, j]:.3f}, rank {rank} of {members.size} in the region){over}"


def _why_left_out(
    vehicle: Vehicle, j: int, roi_ids: Sequence[int], required: np.ndarray, feasible: np.ndarray
) -> str:
    if vehicle.usable_energy_wh <= 0.0:
        return (
            f"no usable energy: {vehicle.energy_wh:.1f} Wh is within the {vehicle.reserve_pct:g}% "
            f"reserve of {vehicle.capacity_wh:g} Wh"
        )
    if not len(roi_ids):
        return "no region of interest to serve"
    # Rule 6 places every vehicle that can serve some region, so this one can serve none.
    i = int(np.argmin(required[:, j]))
    return (
        f"energy: {vehicle.usable_energy_wh:.1f} Wh usable cannot cover travel + sampling for "
        f"any region (cheapest: region {roi_ids[i]} needs {required[i, j]:.1f} Wh)"
    )
