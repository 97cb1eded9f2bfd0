"""Per-region routes: the region gridded finer, then a greedy rollout of the policy learned on it.

Refinement: each cell of the region is split into k × k sub-cells over the region's bounding
box; a sub-cell's reward comes from the samples inside it (the grid's own statistics), and a
sub-cell of the region with too few samples takes its parent cell's reward (the region is
worth sampling there; it is just not measured finely yet). Sub-cells outside the region are
NaN: Phase 1 crosses them at no reward and no vehicle samples them.

Rollout: the vehicles of a region take turns, one cell each, on one shared table of searched
cells. A vehicle enters at the eligible cell nearest its start; from its cell it takes the
action of highest Q whose neighbour is eligible, and when no neighbour is, goes to the nearest
eligible cell. A cell is eligible for a vehicle when it is in the region, not yet searched by
anyone, and its reward is at least the vehicle's threshold. A vehicle stops when no cell is
eligible, when its mission would exceed its item limit (home counts as one item), or when the
next cell plus the way back to its start would exceed its budget: usable energy for moving and
sampling, and its mission time (`mission_time_s`).

Fitting (`fit_routes`): the comms mode's surfacing and channel time depend on the whole team, so
they are counted once the routes are rolled out: the team is timed together, every route the
clock puts over its vehicle's budget (energy or time) loses its last cells until all fit, and then each
route gets back, one at a time, the cells it can keep with the team still fitting.

Timing (`time_routes`): the routes of one region are one team on the mission clock of
`marl.comms`, in integer milliseconds: each vehicle travels to its first cell, samples each cell
for its time per cell, moves on at cruise speed, and after its last cell returns to its start;
underwater the team surfaces together every P cells, on the surface each cell's data waits for
the slotted channel. Energy is the vehicle's power draw over its whole mission time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from uwmarl_cli.grid import GridMaps, GridSpec, cell_stats, expand_reward
from uwmarl_cli.marl.comms import PARTS, Survey, backoff_key, underwater_clock
from uwmarl_cli.marl.engine import Vehicles, surface_sim
from uwmarl_cli.marl.options import Comms, CommsMode, to_ms
from uwmarl_cli.marl.params import ACTION_DCOL, ACTION_DROW, RewardKind
from uwmarl_cli.plan.fleet import Vehicle

if TYPE_CHECKING:
    import pandas as pd

#: The shared searched-cells table: refined (row, col) over the whole grid → the vehicle's id.
SearchedCells = dict[tuple[int, int], str]


def route_clock(
    comms: Comms,
    period: int,
    lead_ms: np.ndarray,
    legs_ms: np.ndarray,
    n_steps: np.ndarray,
    sample_ms: np.ndarray,
    key: np.uint64,
) -> tuple[np.ndarray, np.ndarray, int, int]:
    """Time fixed routes (no learning) in `comms` mode: (parts (K, 4) ms, totals (K,) ms, surfacings, collisions).

    Vehicle k travels `lead_ms[k]`, then per each of its `n_steps[k]` cells samples `sample_ms[k]`
    and moves `legs_ms[k, t]` (the last leg back to its start); `key` keys the surface back-offs.
    """
    k_all = n_steps.size
    parts = np.zeros((k_all, 4), dtype=np.int64)
    total = np.zeros(k_all, dtype=np.int64)
    if comms.mode == CommsMode.IDEAL:
        for k in range(k_all):
            parts[k, 0] = lead_ms[k] + legs_ms[k, : n_steps[k]].sum()
            parts[k, 1] = n_steps[k] * sample_ms[k]
        total[:] = parts.sum(axis=1)
        return parts, total, 0, 0
    if comms.mode == CommsMode.UNDERWATER:
        surfacings = underwater_clock(
            legs_ms,
            n_steps,
            sample_ms,
            lead_ms,
            period,
            to_ms(comms.surfacing_s),
            to_ms(comms.slot_s),
            parts,
            total,
            np.empty(0, dtype=np.int64),
        )
        return parts, total, int(surfacings), 0
    vehicles = Vehicles(n_steps, sample_ms, lead_ms, legs_ms, parts, total)
    collisions, _ = surface_sim(vehicles, to_ms(comms.slot_s), comms.backoff_slots, key, None)
    return parts, total, 0, int(collisions)


@dataclass(frozen=True)
class RoiGrid:
    """A region gridded k times finer over its bounding box."""

    spec: GridSpec
    refine: int
    row0: int  # the bounding box's first row and column on the refined whole-grid lattice
    col0: int
    in_roi: np.ndarray  # (rows, cols) bool
    count: np.ndarray  # (rows, cols) samples per sub-cell
    reward: np.ndarray  # (rows, cols) float64, NaN outside the region


@dataclass(frozen=True)
class Route:
    """One vehicle's cells in visiting order, with the mission's time and energy estimates."""

    vehicle: str
    roi: int
    cells: tuple[tuple[int, int], ...]  # (row, col) on the region's refined grid
    x_m: tuple[float, ...]  # cell centres in the grid's projected CRS
    y_m: tuple[float, ...]
    legs_m: tuple[float, ...]  # start → first cell, cell → cell, last cell → start (empty: no cells)
    below_threshold: int  # region cells this vehicle skips as not worth its time
    end: str  # why the route ends
    start_xy: tuple[float, float]  # where the vehicle starts and comes back to

    @property
    def travel_m(self) -> float:
        """Distance start → cells → back to start."""
        return math.fsum(self.legs_m)

    def first(self, n: int, end: str) -> Route:
        """This route cut to its first `n` cells (0 ≤ n < its length), closed by the way back to the start."""
        home = (
            (math.hypot(self.x_m[n - 1] - self.start_xy[0], self.y_m[n - 1] - self.start_xy[1]),) if n else ()
        )
        return replace(
            self,
            cells=self.cells[:n],
            x_m=self.x_m[:n],
            y_m=self.y_m[:n],
            legs_m=(*self.legs_m[:n], *home),
            end=end,
        )


@dataclass(frozen=True)
class RouteTime:
    """One route on the mission clock: where its time went and the energy that takes."""

    vehicle: str
    parts_s: dict[str, float]  # moving, sampling, surfacing, channel (PARTS)
    total_s: float  # exactly the sum of the parts (whole milliseconds)
    energy_wh: float


@dataclass(frozen=True)
class TeamTime:
    """A region's routes on the mission clock of one comms mode."""

    roi: int
    comms: Comms
    cells_between_surfacings: int
    surfacings: int
    collisions: int
    routes: tuple[RouteTime, ...]


def roi_survey(grid: RoiGrid, vehicles: Sequence[Vehicle]) -> Survey:
    """The survey of a region's team: its refined cells at the slowest cruise speed and longest time per cell."""
    return Survey(
        grid.spec.cell_width_m,
        grid.spec.cell_height_m,
        speed_m_s=min(v.cruise_speed_m_s for v in vehicles),
        sample_s=max(v.time_per_cell_s for v in vehicles),
    )


def time_routes(
    routes: Sequence[Route], vehicles: Sequence[Vehicle], comms: Comms, survey: Survey, seed: int
) -> TeamTime:
    """Time one region's routes (one per vehicle, same order, at least one) together on the clock of `comms`.

    `seed` keys the surface channel's back-offs (as in learning, `comms.backoff_key`).
    """
    lead, legs, n_steps, sample = _clock_arrays(routes, vehicles)
    period = comms.period_steps(survey.slot_s)
    parts, total, surfacings, collisions = route_clock(
        comms, period, lead, legs, n_steps, sample, backoff_key(seed)
    )
    times = tuple(
        RouteTime(
            vehicle=v.id,
            parts_s={name: int(parts[k, p]) / 1000.0 for p, name in enumerate(PARTS)},
            total_s=int(total[k]) / 1000.0,
            energy_wh=v.energy_over_wh(int(total[k])),
        )
        for k, v in enumerate(vehicles)
    )
    return TeamTime(routes[0].roi, comms, period, surfacings, collisions, times)


def _clock_arrays(
    routes: Sequence[Route], vehicles: Sequence[Vehicle]
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The mission clock's inputs for `routes`: lead, legs and sampling in ms, and cells per route."""
    n_steps = np.array([len(r.cells) for r in routes], dtype=np.int64)
    legs = np.zeros((len(routes), max(1, int(n_steps.max(initial=0)))), dtype=np.int64)
    lead = np.zeros(len(routes), dtype=np.int64)
    for k, (route, v) in enumerate(zip(routes, vehicles, strict=True)):
        if route.cells:
            lead[k] = to_ms(route.legs_m[0] / v.cruise_speed_m_s)
            legs[k, : len(route.cells)] = [to_ms(m / v.cruise_speed_m_s) for m in route.legs_m[1:]]
    sample = np.array([to_ms(v.time_per_cell_s) for v in vehicles], dtype=np.int64)
    return lead, legs, n_steps, sample


def surfacings(
    routes: Sequence[Route], vehicles: Sequence[Vehicle], comms: Comms, survey: Survey
) -> tuple[tuple[tuple[int, float], ...], ...]:
    """Per route, where the underwater clock surfaces it: (cell index it surfaces after, seconds at the surface).

    The time at the surface is the channel part of that surfacing (waiting for the others to be
    up, then the exchange); ascent and descent are the vertical moves either side of it. Each
    comes from the clock itself, run up to that surfacing. Empty unless `comms` is underwater.
    """
    found: list[list[tuple[int, float]]] = [[] for _ in routes]
    if comms.mode != CommsMode.UNDERWATER:
        return tuple(tuple(f) for f in found)
    lead, legs, n_steps, sample = _clock_arrays(routes, vehicles)
    period = comms.period_steps(survey.slot_s)
    before = np.zeros(len(routes), dtype=np.int64)
    key = backoff_key(0)  # the underwater clock draws no back-off
    for t in range(period - 1, int(n_steps.max(initial=0)), period):
        active = n_steps > t
        if np.count_nonzero(active) < 2:
            break
        parts, _, _, _ = route_clock(comms, period, lead, legs, np.minimum(n_steps, t + 1), sample, key)
        channel = parts[:, PARTS.index("channel")]
        for k in np.flatnonzero(active):
            found[k].append((t, int(channel[k] - before[k]) / 1000.0))
        before = channel
    return tuple(tuple(f) for f in found)


def fit_routes(
    routes: Sequence[Route],
    vehicles: Sequence[Vehicle],
    comms: Comms,
    survey: Survey,
    seed: int,
    grid: RoiGrid,
    searched: SearchedCells,
) -> tuple[tuple[Route, ...], TeamTime]:
    """Time one region's routes together and shorten each the clock puts over its vehicle's budget.

    Each pass cuts from every route over budget the overrun's share of its cells (at least one)
    and times the team again, until every route fits. The vehicles' times depend on each other
    (they surface together, they share the channel), so cuts made together can take cells one
    vehicle could keep: then each route in turn gets its cells back one at a time while the whole
    team still fits. Returns the routes and their times; cells no route keeps leave `searched`.
    """
    fitted = list(routes)
    team = time_routes(fitted, vehicles, comms, survey, seed)
    while over := _over_budget(fitted, vehicles, team):
        for k in over:
            route, v, t = fitted[k], vehicles[k], team.routes[k]
            n = len(route.cells)
            fits = min(_share(v.usable_energy_wh, t.energy_wh), _share(v.mission_time_s, t.total_s))
            keep = n - max(1, math.floor(n * (1.0 - fits)))
            fitted[k] = route.first(keep, _budget_end(v, " with surfacing and channel"))
        team = time_routes(fitted, vehicles, comms, survey, seed)
    for k, whole in enumerate(routes):
        while (n := len(fitted[k].cells) + 1) <= len(whole.cells):
            trial = list(fitted)
            trial[k] = whole if n == len(whole.cells) else whole.first(n, fitted[k].end)
            timed = time_routes(trial, vehicles, comms, survey, seed)
            if _over_budget(trial, vehicles, timed):
                break
            fitted, team = trial, timed
    for whole, route in zip(routes, fitted, strict=True):
        for r, c in whole.cells[len(route.cells) :]:
            del searched[(grid.row0 + r, grid.col0 + c)]
    return tuple(fitted), team


def _share(budget: float, used: float) -> float:
    """The share of `used` that `budget` covers (inf when nothing is used)."""
    return budget / used if used > 0 else math.inf


def _budget_end(v: Vehicle, why: str = "") -> str:
    """Why a route stops at its vehicle's budget (`why`: what else counted)."""
    if math.isinf(v.mission_time_s):
        return f"energy budget{why} ({v.usable_energy_wh:.1f} Wh usable)"
    return f"energy or time budget{why} ({v.usable_energy_wh:.1f} Wh usable, {v.mission_time_s / 60:.1f} min)"


def _over_budget(routes: Sequence[Route], vehicles: Sequence[Vehicle], team: TeamTime) -> list[int]:
    """The routes (by index) the team's clock puts over their vehicle's energy or time budget."""
    return [
        k
        for k, (route, v, t) in enumerate(zip(routes, vehicles, team.routes, strict=True))
        if route.cells and v.over_budget(t.energy_wh, t.total_s)
    ]


def layer_samples(samples: pd.DataFrame, maps: GridMaps) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Projected positions and values of the samples in the grid's depth layer."""
    lat = samples["lat_deg"].to_numpy(dtype=np.float64)
    lon = samples["lon_deg"].to_numpy(dtype=np.float64)
    values = samples[maps.variable].to_numpy(dtype=np.float64, na_value=np.nan)
    if maps.layer is not None:
        depth = samples["depth_m"].to_numpy(dtype=np.float64, na_value=np.nan)
        with np.errstate(invalid="ignore"):
            outside = ~((depth >= maps.layer[0]) & (depth < maps.layer[1]))
        values = np.where(outside, np.nan, values)
    x, y = maps.spec.to_xy(lat, lon)
    return x, y, values


def refine_roi(
    maps: GridMaps,
    cells: Sequence[tuple[int, int]],
    refine: int,
    x_m: np.ndarray,
    y_m: np.ndarray,
    values: np.ndarray,
    reward_kind: RewardKind,
) -> RoiGrid:
    """Grid one region `refine` times finer from the samples at projected (`x_m`, `y_m`)."""
    rows = np.array([r for r, _ in cells])
    cols = np.array([c for _, c in cells])
    r0, c0 = int(rows.min()), int(cols.min())
    parent = maps.spec
    spec = GridSpec(
        rows=(int(rows.max()) - r0 + 1) * refine,
        cols=(int(cols.max()) - c0 + 1) * refine,
        cell_width_m=parent.cell_width_m / refine,
        cell_height_m=parent.cell_height_m / refine,
        crs=parent.crs,
        west_m=parent.west_m + c0 * parent.cell_width_m,
        north_m=parent.north_m - r0 * parent.cell_height_m,
    )
    sub_row, sub_col = spec.cell_of(x_m, y_m)
    flat = np.where((sub_row >= 0) & np.isfinite(values), sub_row * spec.cols + sub_col, -1)
    stats = cell_stats(flat, values, spec.rows * spec.cols, maps.ddof)
    shape = (spec.rows, spec.cols)
    count = stats.count.reshape(shape)
    var = np.where(count >= maps.min_samples, stats.var.reshape(shape), np.nan)
    fine = var if reward_kind == RewardKind.RAW else expand_reward(var)
    parent_reward = maps.reward_raw if reward_kind == RewardKind.RAW else maps.reward_expanded
    grid_r, grid_c = np.indices(shape)
    parent_r, parent_c = grid_r // refine + r0, grid_c // refine + c0
    member = np.zeros((parent.rows, parent.cols), dtype=bool)
    member[rows, cols] = True
    in_roi = member[parent_r, parent_c]
    inherited = np.where(np.isfinite(fine), fine, parent_reward[parent_r, parent_c])
    return RoiGrid(
        spec=spec,
        refine=refine,
        row0=r0 * refine,
        col0=c0 * refine,
        in_roi=in_roi,
        count=count,
        reward=np.where(in_roi, inherited, np.nan),
    )


def greedy_routes(
    roi: int,
    grid: RoiGrid,
    q: np.ndarray,
    vehicles: Sequence[Vehicle],
    starts_xy: Sequence[tuple[float, float]],
    searched: SearchedCells,
) -> tuple[Route, ...]:
    """Roll out the learned policy `q` ((cells, 4), action order Left, Right, Up, Down) per vehicle.

    `searched` is updated in place with every cell the routes sample.
    """
    spec = grid.spec
    centre_x, centre_y = spec.cell_center_xy(*np.indices((spec.rows, spec.cols)))
    walkers = [
        _Walker(v, start, grid, centre_x, centre_y) for v, start in zip(vehicles, starts_xy, strict=True)
    ]
    active = list(walkers)
    while active:
        for walker in list(active):
            if not walker.step(q, searched):
                active.remove(walker)
    return tuple(w.route(roi) for w in walkers)


class _Walker:
    """One vehicle's rollout state: where it is, what it has spent, which cells it sampled."""

    def __init__(
        self,
        vehicle: Vehicle,
        start_xy: tuple[float, float],
        grid: RoiGrid,
        centre_x: np.ndarray,
        centre_y: np.ndarray,
    ) -> None:
        self.vehicle = vehicle
        self.start = start_xy
        self.grid = grid
        self.centre_x = centre_x
        self.centre_y = centre_y
        with np.errstate(invalid="ignore"):
            self.worthy = grid.in_roi & (grid.reward >= vehicle.reward_threshold)
        self.cells: list[tuple[int, int]] = []
        self.legs_m: list[float] = []
        self.moving_ms = 0  # on the mission clock: every leg so far, each in whole milliseconds
        self.end = ""

    def _here(self) -> tuple[float, float]:
        if not self.cells:
            return self.start
        r, c = self.cells[-1]
        return float(self.centre_x[r, c]), float(self.centre_y[r, c])

    def _eligible(self, r: int, c: int, searched: SearchedCells) -> bool:
        g = self.grid
        return bool(self.worthy[r, c]) and (g.row0 + r, g.col0 + c) not in searched

    def _next(self, q: np.ndarray, searched: SearchedCells) -> tuple[int, int] | None:
        spec = self.grid.spec
        if self.cells:
            r, c = self.cells[-1]
            values = q[r * spec.cols + c]
            # Highest Q first; a stable sort keeps the lowest action index on ties.
            for a in np.argsort(-values, kind="stable"):
                nr, nc = r + ACTION_DROW[a], c + ACTION_DCOL[a]
                if 0 <= nr < spec.rows and 0 <= nc < spec.cols and self._eligible(nr, nc, searched):
                    return nr, nc
        open_cells = [
            (r, c) for r, c in zip(*np.nonzero(self.worthy), strict=True) if self._eligible(r, c, searched)
        ]
        if not open_cells:
            return None
        hx, hy = self._here()
        # Nearest first; then the higher reward, then row-major order.
        return min(
            ((int(r), int(c)) for r, c in open_cells),
            key=lambda rc: (
                round(math.hypot(self.centre_x[rc] - hx, self.centre_y[rc] - hy), 6),
                -self.grid.reward[rc],
                rc,
            ),
        )

    def step(self, q: np.ndarray, searched: SearchedCells) -> bool:
        """Sample one more cell if the rules allow it; False once the vehicle has stopped."""
        v = self.vehicle
        if len(self.cells) + 1 >= v.max_mission_items:
            self.end = f"mission item limit ({v.max_mission_items} items with home)"
            return False
        nxt = self._next(q, searched)
        if nxt is None:
            self.end = "no eligible cell left in the region"
            return False
        hx, hy = self._here()
        cx, cy = float(self.centre_x[nxt]), float(self.centre_y[nxt])
        leg = math.hypot(cx - hx, cy - hy)
        home = math.hypot(cx - self.start[0], cy - self.start[1])
        # Timed as the ideal clock times the route (`time_routes`), so what the rollout admits fits there.
        leg_ms, home_ms = to_ms(leg / v.cruise_speed_m_s), to_ms(home / v.cruise_speed_m_s)
        sampling_ms = (len(self.cells) + 1) * to_ms(v.time_per_cell_s)
        total_ms = self.moving_ms + leg_ms + home_ms + sampling_ms
        if v.over_budget(v.energy_over_wh(total_ms), total_ms / 1000.0):
            self.end = _budget_end(v)
            return False
        self.moving_ms += leg_ms
        self.legs_m.append(leg)
        self.cells.append(nxt)
        searched[(self.grid.row0 + nxt[0], self.grid.col0 + nxt[1])] = v.id
        return True

    def route(self, roi: int) -> Route:
        """The finished route, closed by the way back to the start."""
        hx, hy = self._here()
        home = [math.hypot(hx - self.start[0], hy - self.start[1])] if self.cells else []
        return Route(
            vehicle=self.vehicle.id,
            roi=roi,
            cells=tuple(self.cells),
            x_m=tuple(float(self.centre_x[rc]) for rc in self.cells),
            y_m=tuple(float(self.centre_y[rc]) for rc in self.cells),
            legs_m=(*self.legs_m, *home),
            below_threshold=int(np.count_nonzero(self.grid.in_roi & ~self.worthy)),
            end=self.end,
            start_xy=self.start,
        )
