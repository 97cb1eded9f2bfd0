"""The Phase-1 batch engine: many independent Q-learning runs at once, compiled with numba.

Vectorised across runs (`prange` over runs), never across the agents of one step: the agents
of a run act one after another on the shared Q-table, each seeing the updates before it.

Exactness contract (the reference in the tests relies on it): run `i` draws one uniform per
agent-step from `np.random.default_rng(seed)`, step-major then agent-minor, and turns it into
an action by inverse-CDF sampling of the max-subtracted softmax, summing the four weights in
action order. Blocks of uniforms are drawn up front per run, which gives the same stream as
one draw per agent-step. Random start cells come from a separate generator (`random_starts`),
so choosing start cells never shifts the exploration stream.

Comms modes (`comms.Comms`): `ideal` is the kernel above, unchanged; `underwater` and
`surface` run in their own kernels on the same uniforms (agent k's t-th decision uses the
uniform of step t, agent k) and draw back-offs from a separate, counter-based stream. Every
mode keeps the mission clock (`comms.MissionClock`).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numba
import numpy as np
from numba import njit, prange

from uwmarl_cli.errors import ConfigError, check_choice
from uwmarl_cli.marl.comms import MissionClock, Survey, backoff_key, backoff_uniform, underwater_clock
from uwmarl_cli.marl.optimal import policy_quality
from uwmarl_cli.marl.options import Comms, CommsMode, to_ms
from uwmarl_cli.marl.params import (
    UNOBSERVED,
    UNOBSERVED_FILLS,
    VALUE_TOL,
    WINDOW,
    RunSpec,
    Schedule,
    radioactive_decay,
)

#: Upper bound on the uniforms held in memory at once (doubles), whatever the batch size.
_UNIFORM_BUDGET = 1 << 22
_RUN_CHUNK = 256
_EXP_UNDERFLOW = -746.0
#: "No request pending" in the surface simulation: later than any slot.
_FAR = 1 << 62
#: The back-off window stops doubling after this many collisions of one message.
_MAX_DOUBLINGS = 10

_decay = njit(cache=True, error_model="numpy")(radioactive_decay)


@njit(cache=True, error_model="numpy", inline="always")
def _weight(x: float) -> float:
    """Return exp(x) for x <= 0, skipping the call where its result is exactly 1 or exactly 0."""
    if x == 0.0:
        return 1.0
    # Below ln(smallest subnormal) ≈ −745.13 every correctly rounded exp is 0.0: skipping the
    # call changes no bit, and late in training (T → 0.01) most weights are there.
    if x < _EXP_UNDERFLOW:
        return 0.0
    return math.exp(x)


@njit(cache=True, error_model="numpy", inline="always")
def boltzmann_action(q: np.ndarray, s: int, temperature: float, u: float) -> int:
    """Return the action whose softmax CDF interval holds `u` (max subtracted, so no overflow)."""
    m = max(max(q[s, 0], q[s, 1]), max(q[s, 2], q[s, 3]))
    w0 = _weight((q[s, 0] - m) / temperature)
    w1 = _weight((q[s, 1] - m) / temperature)
    w2 = _weight((q[s, 2] - m) / temperature)
    w3 = _weight((q[s, 3] - m) / temperature)
    x = u * (((w0 + w1) + w2) + w3)
    # The first action whose cumulative weight exceeds x is the count of cumulative weights
    # at or below it (they never decrease): branch-free, so random actions cost no mispredicts.
    c0 = w0
    c1 = c0 + w1
    c2 = c1 + w2
    return int(x >= c0) + int(x >= c1) + int(x >= c2)


@njit(cache=True, error_model="numpy", inline="always")
def move(s: int, a: int, rows: int, cols: int) -> int:
    """Return the cell reached from `s` by action `a`; a move off the grid stays in `s`."""
    r = s // cols
    c = s - r * cols
    if a == 0 and c > 0:
        return s - 1
    if a == 1 and c < cols - 1:
        return s + 1
    if a == 2 and r > 0:
        return s - cols
    if a == 3 and r < rows - 1:
        return s + cols
    return s


@njit(cache=True, error_model="numpy", inline="always")
def greedy_action(q: np.ndarray, s: int) -> int:
    """Return argmax_a Q(s, a), ties broken by the lowest action index."""
    best = 0
    for a in range(1, 4):
        if q[s, a] > q[s, best]:
            best = a
    return best


@njit(cache=True, error_model="numpy", inline="always")
def shared_update(
    q: np.ndarray, s: int, a: int, s_next: int, reward: float, alpha: float, gamma: float
) -> float:
    """Apply Q(s,a) += α[r + γ max Q(s',·) − Q(s,a)] to the shared table; return |ΔQ|.

    This is the one place a run reads and writes the table another agent sees.
    """
    best = max(max(q[s_next, 0], q[s_next, 1]), max(q[s_next, 2], q[s_next, 3]))
    old = q[s, a]
    new = old + alpha * ((reward + gamma * best) - old)
    q[s, a] = new
    return abs(new - old)


@njit(cache=True, error_model="numpy", inline="always")
def _end_step(
    q: np.ndarray,
    policy: np.ndarray,
    touched: np.ndarray,
    n: int,
    small_dq: bool,
    conv: np.ndarray,
    rows: int,
    cols: int,
) -> bool:
    """Close step `n` of one run: refresh its greedy policy and record the last change of each clock.

    `conv` holds the last step the greedy policy's next cell changed, the last step with a big
    ΔQ and the last step the greedy action index changed. Returns whether the next cell changed.
    Whether the run converged is only known at its end (`converged_at`): a later change undoes
    any quiet window before it.
    """
    # Compare greedy policies at step boundaries: only the cells updated this step can have
    # changed, and a flip undone by a later agent of the same step is no change. Two actions
    # that lead to the same cell (both wall moves of a corner) are one policy.
    changed = False
    for s in touched:
        g = greedy_action(q, s)
        if g != policy[s]:
            if move(s, g, rows, cols) != move(s, policy[s], rows, cols):
                changed = True
            policy[s] = g
            conv[2] = n
    if changed:
        conv[0] = n
    if not small_dq:
        conv[1] = n
    return changed


@njit(cache=True, error_model="numpy")
def _schedule_table(
    v_min: float, v_max: float, halves: np.ndarray, scales: np.ndarray, t0: int, n: int
) -> np.ndarray:
    """Return the decayed value for each (half-life, updates per step) row at steps t0 … t0 + n − 1."""
    # Runs of a batch share a handful of half-lives: one table per block, not two exps per run-step.
    out = np.empty((halves.size, n))
    for h in range(halves.size):
        for j in range(n):
            out[h, j] = _decay(v_min, v_max, halves[h], (t0 + j) * scales[h])
    return out


class Runs(NamedTuple):
    """A chunk of runs as the kernels see it, one row per run; the state rows are updated in place."""

    q: np.ndarray  # (runs, cells, 4) the team's Q-table
    pos: np.ndarray  # (runs, agents) each agent's cell
    policy: np.ndarray  # (runs, cells) int8 greedy action
    visits: np.ndarray  # (runs, cells) int64
    conv: np.ndarray  # (runs, 3) int64: the last changes `_end_step` records
    rewards: np.ndarray  # (kinds, cells) what each cell pays, per reward kind
    reward_of_run: np.ndarray  # (runs,) row of `rewards`
    n_agents: np.ndarray  # (runs,) int64
    gamma: np.ndarray  # (runs,) float64
    value_tol: np.ndarray  # (runs,) |ΔQ| below this is no value change
    rows: int
    cols: int


class Schedules(NamedTuple):
    """Temperature and learning rate by table row and step; run i reads rows `t_idx[i]`, `a_idx[i]`."""

    temperatures: np.ndarray  # (rows, steps of the block)
    alphas: np.ndarray
    t_idx: np.ndarray
    a_idx: np.ndarray


class Recorders(NamedTuple):
    """What the kernels record beside the state: empty arrays record nothing."""

    curve: np.ndarray  # (runs, steps) reward collected per agent, or (runs, 0)
    actions: np.ndarray  # (runs, steps, agents) int8, or (runs, 0, agents)
    snap_at: int  # keep the team's Q after this step (0: never)
    snap_q: np.ndarray  # (runs, cells, 4), or (runs, 0, 4)


class Clock(NamedTuple):
    """The mission clock's inputs (ms) and per-run outputs (`comms.MissionClock`)."""

    move_ms: np.ndarray  # (4,) int64 by action
    sample_ms: int
    surfacing_ms: int
    slot_ms: int
    backoff: int  # base back-off window, slots
    period: int  # underwater: steps between surfacings
    parts: np.ndarray  # (runs, agents, 4) int64 in PARTS order
    total: np.ndarray  # (runs, agents) int64
    moving: np.ndarray  # (runs, agents) int64, ideal: move time so far
    conv_ms: np.ndarray  # (runs,) mission time of the last policy change
    surfacings: np.ndarray  # (runs,) int64
    collisions: np.ndarray  # (runs,) int64
    keys: np.ndarray  # (runs,) uint64 back-off stream keys


@njit(cache=True, error_model="numpy")
def _store(out: np.ndarray, i: int, value: int) -> None:
    """out[i] = value, as a call: numba's parallel loop drops a bare store into an array unpacked from a record."""
    out[i] = value


@njit(cache=True, error_model="numpy")
def _copy_table(dst: np.ndarray, src: np.ndarray) -> None:
    """dst[:] = src for two (cells, 4) tables, as a loop: numba's array assignment brings a
    shape-checking error path that takes seconds to compile into every kernel."""
    for s in range(src.shape[0]):
        for a in range(4):
            dst[s, a] = src[s, a]


@njit(cache=True, error_model="numpy", inline="always")
def _agent_step(
    q: np.ndarray,
    o: int,
    s: int,
    temperature: float,
    u: float,
    reward: float,
    alpha: float,
    gamma: float,
    rows: int,
    cols: int,
) -> tuple[int, int, float]:
    """One agent's decision and update on the table at row offset `o`: (action, next cell, |ΔQ|).

    The one agent-step every kernel takes: choose by the softmax from cell `s`, move, update.
    """
    a = boltzmann_action(q, o + s, temperature, u)
    s_next = move(s, a, rows, cols)
    dq = shared_update(q, o + s, a, o + s_next, reward, alpha, gamma)
    return a, s_next, dq


@njit(cache=True, parallel=True, error_model="numpy")
def _advance(
    runs: Runs, sched: Schedules, rec: Recorders, clock: Clock, uniforms: np.ndarray, t0: int, n_steps: int
) -> None:
    """Advance every run `ideal` by `n_steps` steps from step `t0` (state updated in place).

    The mission clock: `moving[i, k]` sums agent k's move times (none when a wall stops it);
    `conv_ms[i]` holds the mission time of the last policy change.
    """
    # numba's parallel loops cannot read fields of a mixed record: unpack them once, here.
    q, pos, policy, visits, conv, rewards, reward_of_run, n_agents, gamma, value_tol, rows, cols = runs
    temperatures, alphas, t_idx, a_idx = sched
    curve, actions, snap_at, snap_q = rec
    move_ms, sample_ms, moving, conv_ms = clock.move_ms, clock.sample_ms, clock.moving, clock.conv_ms
    record_curve = curve.shape[1] > 0
    record_actions = actions.shape[1] > 0
    for i in prange(q.shape[0]):
        qi = q[i]
        rew = rewards[reward_of_run[i]]
        k_run = n_agents[i]
        touched = np.empty(k_run, dtype=np.int64)
        for j in range(n_steps):
            t = t0 + j
            temperature = temperatures[t_idx[i], j]
            alpha = alphas[a_idx[i], j]
            step_dq = 0.0
            collected = 0.0
            for k in range(k_run):
                s = pos[i, k]
                a, s_next, dq = _agent_step(
                    qi, 0, s, temperature, uniforms[i, j, k], rew[s], alpha, gamma[i], rows, cols
                )
                step_dq = max(step_dq, dq)
                collected += rew[s]
                visits[i, s] += 1
                touched[k] = s
                pos[i, k] = s_next
                moving[i, k] += move_ms[a] * (s_next != s)
                if record_actions:
                    actions[i, t, k] = a
            if _end_step(qi, policy[i], touched, t + 1, step_dq < value_tol[i], conv[i], rows, cols):
                # Nobody waits for anybody: the team's time is its slowest vehicle's.
                conv_ms[i] = (t + 1) * sample_ms + moving[i, :k_run].max()
            if t + 1 == snap_at:
                _copy_table(snap_q[i], qi)
            if record_curve:
                curve[i, t] = collected / k_run


@njit(cache=True, parallel=True, error_model="numpy")
def _advance_underwater(
    runs: Runs, sched: Schedules, rec: Recorders, clock: Clock, uniforms: np.ndarray
) -> None:
    """Run every run whole in `underwater` mode (see `comms`): local tables, merged at each surfacing.

    Between surfacings agent k decides on and updates its local table and logs (s, a, s′, t).
    At a surfacing step, in ID-token order, each agent replays its log onto the shared table
    (the same update, with the shared table's values and the logged step's α), then takes its
    surface-step decision on the shared table; all dive with copies of it. With one cell per
    surfacing nothing is logged and every step is the ideal step, bit for bit.
    """
    # numba's parallel loops cannot read fields of a mixed record: unpack them once, here.
    q, pos, policy, visits, conv, rewards, reward_of_run, n_agents, gammas, value_tol, rows, cols = runs
    temperatures, alpha_table, t_idx, a_idx = sched
    curve, actions, snap_at, snap_q = rec
    move_ms, sample_ms, surfacing_ms, slot_ms = (
        clock.move_ms,
        clock.sample_ms,
        clock.surfacing_ms,
        clock.slot_ms,
    )
    period, parts, total, conv_ms, surfacings = (
        clock.period,
        clock.parts,
        clock.total,
        clock.conv_ms,
        clock.surfacings,
    )
    steps = uniforms.shape[1]
    record_curve = curve.shape[1] > 0
    record_actions = actions.shape[1] > 0
    n_cells = q.shape[1]
    for i in prange(q.shape[0]):
        g = q[i]
        rew = rewards[reward_of_run[i]]
        k_run = n_agents[i]
        gamma = gammas[i]
        alphas = alpha_table[a_idx[i]]
        local = np.empty((k_run, n_cells, 4))
        for k in range(k_run):
            _copy_table(local[k], g)
        log_s = np.empty((k_run, period), dtype=np.int64)
        log_a = np.empty((k_run, period), dtype=np.int64)
        log_n = np.empty((k_run, period), dtype=np.int64)
        legs = np.zeros((k_run, steps), dtype=np.int64)
        touched = np.empty(k_run * period, dtype=np.int64)
        for t in range(steps):
            temperature = temperatures[t_idx[i], t]
            e = t % period
            surfacing = e == period - 1
            n_touched = 0
            step_dq = 0.0
            collected = 0.0
            for k in range(k_run):
                table = local[k]
                if surfacing:
                    table = g
                    for j in range(e):
                        s = log_s[k, j]
                        dq = shared_update(g, s, log_a[k, j], log_n[k, j], rew[s], alphas[t - e + j], gamma)
                        step_dq = max(step_dq, dq)
                        touched[n_touched] = s
                        n_touched += 1
                s = pos[i, k]
                a, s_next, dq = _agent_step(
                    table, 0, s, temperature, uniforms[i, t, k], rew[s], alphas[t], gamma, rows, cols
                )
                if surfacing:
                    step_dq = max(step_dq, dq)
                    touched[n_touched] = s
                    n_touched += 1
                else:
                    log_s[k, e], log_a[k, e], log_n[k, e] = s, a, s_next
                collected += rew[s]
                visits[i, s] += 1
                pos[i, k] = s_next
                legs[k, t] = move_ms[a] * (s_next != s)
                if record_actions:
                    actions[i, t, k] = a
            if surfacing:
                if period > 1:
                    for k in range(k_run):
                        _copy_table(local[k], g)
                # The team's policy is the shared table's: it only changes at a surfacing.
                _end_step(
                    g, policy[i], touched[:n_touched], t + 1, step_dq < value_tol[i], conv[i], rows, cols
                )
            if t + 1 == snap_at:
                _copy_table(snap_q[i], g)
            if record_curve:
                curve[i, t] = collected / k_run
        team_ms = np.empty(steps, dtype=np.int64)
        surfaced = underwater_clock(
            legs,
            np.full(k_run, steps, dtype=np.int64),
            np.full(k_run, sample_ms, dtype=np.int64),
            np.zeros(k_run, dtype=np.int64),
            period,
            surfacing_ms,
            slot_ms,
            parts[i, :k_run],
            total[i, :k_run],
            team_ms,
        )
        _store(surfacings, i, surfaced)
        n = conv[i, 0]
        _store(conv_ms, i, 0 if n == 0 else team_ms[n - 1])


class Vehicles(NamedTuple):
    """One `surface` mission's vehicles, one row each: what they do and where their time goes."""

    n_steps: np.ndarray  # (K,) int64 cells each vehicle samples
    sample_ms: np.ndarray  # (K,) int64 per cell
    lead_ms: np.ndarray  # (K,) int64 travel before the first cell
    legs: np.ndarray  # (K, steps) int64 move time after each cell; (K, 0) when the mission learns
    parts: np.ndarray  # (K, 4) int64 out, in PARTS order
    total: np.ndarray  # (K,) int64 out: each vehicle's finishing time


class Learner(NamedTuple):
    """What a learning `surface` mission learns with and records (one run's rows)."""

    g: np.ndarray  # (cells, 4) everything delivered: the team's table
    local: np.ndarray  # (K · cells, 4) the vehicles' tables one after another
    pos: np.ndarray  # (K,) each vehicle's cell
    rew: np.ndarray  # (cells,) what each cell pays
    temperatures: np.ndarray  # (steps,)
    alphas: np.ndarray  # (steps,)
    gamma: float
    uniforms: np.ndarray  # (steps, K)
    rows: int
    cols: int
    move_ms: np.ndarray  # (4,) int64 by action
    value_tol: float
    policy: np.ndarray  # (cells,) int8
    visits: np.ndarray  # (cells,) int64
    curve: np.ndarray  # (steps,) or (0,)
    actions: np.ndarray  # (steps, K) int8 or (0, K)
    conv: np.ndarray  # (3,) int64
    snap_at: int
    snap_q: np.ndarray  # (cells, 4) or (0, 4)


@njit(cache=True, error_model="numpy")
def surface_sim(
    vehicles: Vehicles, slot_ms: int, backoff: int, key: np.uint64, learner: Learner | None
) -> tuple[int, int]:
    """Simulate one `surface` mission slot by slot; return (collisions, ms at the last policy change).

    Vehicle k travels `lead_ms[k]`, then per cell samples, decides (with a `learner`, on its
    local table; else its move time is `legs[k, t]`), requests the channel at the next slot
    start, waits for delivery, and moves. After the c-th collision of a message its sender waits
    1 … backoff·2^(c−1) slots (at most 2^10 times the base window). At one instant a delivery
    comes before a decision, and both before the requests of that slot. A delivery applies the
    sender's (s, a, s′, t) update to every other working vehicle's table and to `g`, the table of
    everything delivered (the team's); policy convergence is judged on `g` after every n
    deliveries for n vehicles (a team step), and `snap_q` receives `g` after team step `snap_at`
    (0: no snapshot). `curve[t]` (if not empty) sums the rewards collected at step t, in vehicle
    order. Without a learner (`None`) numba compiles the clock alone: no table, no decision.

    Only the requests of a slot are events. A request alone in slot n is delivered at the start
    of slot n + 2 and nothing else can happen before (requests in slot n + 1 are heard over the
    data and wait for n + 2), so its delivery follows at once. A decision reads and writes its
    own vehicle's table alone, and only a delivery changes that table from outside, so each
    decision is taken when the first delivery after it comes (or its own), on the table as it
    was at its time: the simulation steps from request slot to request slot, never through the
    decisions' times.
    """
    n_steps, sample_ms, lead_ms, parts, total = (
        vehicles.n_steps,
        vehicles.sample_ms,
        vehicles.lead_ms,
        vehicles.parts,
        vehicles.total,
    )
    k_all = n_steps.size
    decide_at = np.full(k_all, _FAR, dtype=np.int64)  # ready[k] while its decision is not taken yet
    ready = np.zeros(k_all, dtype=np.int64)
    # The slot each vehicle requests next, _FAR while it sends or when done: the one array a scan
    # reads to find the next request slot and who asks for it.
    req = np.full(k_all, _FAR, dtype=np.int64)
    step = np.zeros(k_all, dtype=np.int64)
    exp_s = np.zeros(k_all, dtype=np.int64)
    exp_a = np.zeros(k_all, dtype=np.int64)
    exp_n = np.zeros(k_all, dtype=np.int64)
    leg = np.zeros(k_all, dtype=np.int64)
    tries = np.zeros(k_all, dtype=np.int64)  # collisions of the message waiting to be sent
    for k in range(k_all):
        if n_steps[k] > 0:
            ready[k] = lead_ms[k] + sample_ms[k]
            decide_at[k] = ready[k]
            req[k] = (ready[k] + slot_ms - 1) // slot_ms
            parts[k, 0] += lead_ms[k]
            parts[k, 1] += sample_ms[k]
    n_cells, n_curve = 0, 0
    if learner is not None:
        n_cells, n_curve = learner.g.shape[0], learner.curve.size
    record_curve = n_curve > 0
    # Rewards collected by step and vehicle: decisions are taken out of time order, and the
    # curve's sums must not depend on that.
    taken = np.zeros((n_curve, k_all))
    delivered = 0
    team_step = 0  # deliveries // vehicles
    draws = 0
    collisions = 0
    touched = np.empty(k_all, dtype=np.int64)
    n_touched = 0
    team_dq = 0.0
    last_change_ms = 0
    while True:
        n, count, only = _FAR, 0, -1
        for k in range(k_all):
            r = req[k]
            if r < n:
                n, count, only = r, 1, k
            elif r == n:
                count += 1
        if n == _FAR:
            break
        if count > 1:
            collisions += 1
            for k in range(k_all):
                if req[k] == n:
                    # Binary exponential back-off: a fixed window livelocks once more
                    # vehicles contend than it has slots (and always at one slot).
                    width = backoff << min(tries[k], _MAX_DOUBLINGS)
                    tries[k] += 1
                    req[k] = n + 1 + int(backoff_uniform(key, np.uint64(draws)) * width)
                    draws += 1
            continue
        # Alone in slot n: its data goes in slot n + 1 and is delivered at the start of n + 2.
        # Requests in slot n + 1 are heard over the data and wait for slot n + 2; no other
        # event comes before the delivery.
        k, d = only, (n + 2) * slot_ms
        req[k] = _FAR
        s, a, s_next, reward, alpha = 0, 0, 0, 0.0, 0.0
        # The sender first (its decision is the update), then the others in turn: every decision
        # taken before the delivery is taken first, on the table as it was at its time; then the
        # delivery reaches the table. Each vehicle here touches only its own state and table.
        for i in range(k_all):
            j = k + i - k_all * (k + i >= k_all)  # (k + i) mod k_all
            if req[j] == n + 1:
                req[j] = n + 2
            if decide_at[j] < d:
                decide_at[j] = _FAR
                t = step[j]
                if learner is not None:
                    sj = learner.pos[j]
                    aj, nj, _ = _agent_step(
                        learner.local,
                        j * n_cells,
                        sj,
                        learner.temperatures[t],
                        learner.uniforms[t, j],
                        learner.rew[sj],
                        learner.alphas[t],
                        learner.gamma,
                        learner.rows,
                        learner.cols,
                    )
                    exp_s[j], exp_a[j], exp_n[j] = sj, aj, nj
                    leg[j] = learner.move_ms[aj] * (nj != sj)
                    learner.visits[sj] += 1
                    if record_curve:
                        taken[t, j] = learner.rew[sj]
                    if learner.actions.shape[0] > 0:
                        learner.actions[t, j] = aj
                else:
                    leg[j] = vehicles.legs[j, t]
            if learner is not None:
                if i == 0:
                    s, a, s_next = exp_s[k], exp_a[k], exp_n[k]
                    reward, alpha = learner.rew[s], learner.alphas[step[k]]
                else:  # a finished vehicle's table too: nothing reads it again, and no branch is cheaper
                    o = j * n_cells
                    shared_update(learner.local, o + s, a, o + s_next, reward, alpha, learner.gamma)
        if learner is not None:
            team_dq = max(team_dq, shared_update(learner.g, s, a, s_next, reward, alpha, learner.gamma))
            touched[n_touched] = s
            n_touched += 1
            learner.pos[k] = s_next
        parts[k, 3] += d - ready[k]
        parts[k, 0] += leg[k]
        step[k] += 1
        if step[k] == n_steps[k]:
            total[k] = d + leg[k]
        else:
            ready[k] = d + leg[k] + sample_ms[k]
            decide_at[k] = ready[k]
            req[k] = (ready[k] + slot_ms - 1) // slot_ms
            tries[k] = 0
            parts[k, 1] += sample_ms[k]
        delivered += 1
        # numba drops a branch only on a bare `learner is None` test: a joint condition would
        # have it type `learner.g` on None.
        if learner is not None:  # noqa: SIM102
            if delivered == k_all * (team_step + 1):
                team_step += 1
                if _end_step(
                    learner.g,
                    learner.policy,
                    touched[:n_touched],
                    team_step,
                    team_dq < learner.value_tol,
                    learner.conv,
                    learner.rows,
                    learner.cols,
                ):
                    last_change_ms = d
                if team_step == learner.snap_at:
                    _copy_table(learner.snap_q, learner.g)
                n_touched = 0
                team_dq = 0.0
    if learner is not None:
        for t in range(taken.shape[0]):
            collected = 0.0
            for k in range(k_all):
                collected += taken[t, k]
            learner.curve[t] = collected
    return collisions, last_change_ms


@njit(cache=True, parallel=True, error_model="numpy")
def _advance_surface(
    runs: Runs, sched: Schedules, rec: Recorders, clock: Clock, uniforms: np.ndarray
) -> None:
    """Run every run whole in `surface` mode: one `surface_sim` per run, in parallel over runs."""
    # numba's parallel loops cannot read fields of a mixed record: unpack them once, here.
    q, pos, policy, visits, conv, rewards, reward_of_run, n_agents, gamma, value_tol, rows, cols = runs
    temperatures, alphas, t_idx, a_idx = sched
    curve, actions, snap_at, snap_q = rec
    move_ms, sample_ms, slot_ms, backoff = clock.move_ms, clock.sample_ms, clock.slot_ms, clock.backoff
    parts, total, conv_ms, collisions, keys = (
        clock.parts,
        clock.total,
        clock.conv_ms,
        clock.collisions,
        clock.keys,
    )
    steps = uniforms.shape[1]
    n_cells = q.shape[1]
    # Learning runs time their moves as they go: no per-run table of legs (a large allocation
    # per run, which threads contend for).
    no_legs = np.zeros((n_agents.max(), 0), dtype=np.int64)
    for i in prange(q.shape[0]):
        k_run = n_agents[i]
        vehicles = Vehicles(
            np.full(k_run, steps, dtype=np.int64),
            np.full(k_run, sample_ms, dtype=np.int64),
            np.zeros(k_run, dtype=np.int64),
            no_legs[:k_run],
            parts[i, :k_run],
            total[i, :k_run],
        )
        learner = Learner(
            q[i],
            np.zeros((k_run * n_cells, 4)),
            pos[i, :k_run],
            rewards[reward_of_run[i]],
            temperatures[t_idx[i]],
            alphas[a_idx[i]],
            gamma[i],
            uniforms[i],
            rows,
            cols,
            move_ms,
            value_tol[i],
            policy[i],
            visits[i],
            curve[i],
            actions[i],
            conv[i],
            snap_at,
            snap_q[i],
        )
        collided, changed_ms = surface_sim(vehicles, slot_ms, backoff, keys[i], learner)
        _store(collisions, i, collided)
        _store(conv_ms, i, changed_ms)
        for t in range(curve.shape[1]):
            curve[i, t] /= k_run


def converged_at(last_change: int, steps: int, window: int) -> int | None:
    """Steps to convergence: the last change if `window` or more unchanged steps follow it to the end, else None."""
    return last_change if steps - last_change >= window else None


def random_starts(seed: int, agents: int, n_cells: int) -> tuple[int, ...]:
    """Return `agents` start cells drawn uniformly from a generator seeded with [seed, 1]."""
    rng = np.random.default_rng([seed, 1])
    return tuple(int(c) for c in rng.integers(0, n_cells, size=agents))


def unobserved_fill(reward: np.ndarray, unobserved: str) -> float:
    """What an unobserved cell of `reward` pays: 0, or the mean or max of the observed cells (0 if none)."""
    check_choice("unobserved", unobserved, UNOBSERVED_FILLS)
    observed = reward[np.isfinite(reward)]
    if unobserved == "zero" or observed.size == 0:
        return 0.0
    # A correctly rounded sum: the mean does not depend on the order the cells are added in.
    return math.fsum(observed.tolist()) / observed.size if unobserved == "mean" else float(observed.max())


def prepare_reward(reward: np.ndarray, name: str, unobserved: str = UNOBSERVED) -> np.ndarray:
    """Return the reward as a contiguous float64 grid, unobserved (NaN) cells paid `unobserved_fill`."""
    arr = np.asarray(reward, dtype=np.float64)
    if arr.ndim != 2 or arr.size == 0:
        raise ConfigError(f"reward {name!r}: need a non-empty (rows, cols) array, got shape {arr.shape}")
    if np.isinf(arr).any():
        raise ConfigError(f"reward {name!r}: holds infinite values; use the raw reward or rescale")
    return np.ascontiguousarray(np.where(np.isnan(arr), unobserved_fill(arr, unobserved), arr))


@dataclass(frozen=True)
class BatchResult:
    """What a batch learned and measured, one row per run in the order the runs were given.

    Convergence steps count completed steps; `None` means the run never converged within
    its `steps` (never a number). The policy converges when the cell its greedy action leads to
    stops changing anywhere (`policy_*`); `action_*` counts any change of the greedy action index,
    also between two actions that lead to the same cell. `q` and `policy` are the team's table:
    the shared one (`ideal`, `underwater` after its last surfacing) or everything delivered
    (`surface`). `policy_loss` and `optimal_action_share` judge the final greedy policy against
    value iteration on the same MDP (`optimal.policy_quality`).
    """

    runs: tuple[RunSpec, ...]
    steps: int
    window: int
    starts: tuple[tuple[int, ...], ...]
    q: np.ndarray  # (runs, cells, 4) float64
    policy: np.ndarray  # (runs, cells) int8, greedy action after the last step
    visits: np.ndarray  # (runs, cells) int64, all agents
    policy_steps: tuple[int | None, ...]
    value_steps: tuple[int | None, ...]
    policy_last_change: tuple[int, ...]
    curve: np.ndarray | None  # (runs, steps) mean reward collected per agent, if recorded
    actions: np.ndarray | None  # (runs, steps, max agents) int8, −1 past a run's agents
    clock: MissionClock
    action_steps: tuple[int | None, ...] = ()
    action_last_change: tuple[int, ...] = ()
    policy_loss: np.ndarray | None = None  # (runs,) float64
    optimal_action_share: np.ndarray | None = None  # (runs,) float64
    snapshot_q: np.ndarray | None = None  # (runs, cells, 4): Q after `snapshot_at` steps, if asked


@dataclass(frozen=True)
class _Batch:
    """A checked batch: what every chunk of runs reads."""

    runs: Sequence[RunSpec]
    steps: int
    window: int
    schedule: Schedule
    comms: Comms
    kinds: list[str]
    rewards: np.ndarray  # (kinds, cells), unobserved cells filled
    tol_of_kind: list[float]
    starts: tuple[tuple[int, ...], ...]
    rows: int
    cols: int
    t_keys: list[tuple[float, int]]  # (half-life, updates per step) of each temperature table row
    a_keys: list[tuple[float, int]]
    snap_at: int
    period: int
    move_ms: np.ndarray
    sample_ms: int


@dataclass(frozen=True)
class _Outputs:
    """The per-run arrays the kernels fill, for the whole batch."""

    q: np.ndarray
    policy: np.ndarray
    visits: np.ndarray
    conv: np.ndarray  # (runs, 3): last next-cell change, last big ΔQ, last action-index change
    curve: np.ndarray
    actions: np.ndarray
    parts: np.ndarray
    total: np.ndarray
    surfacings: np.ndarray
    collisions: np.ndarray
    conv_ms: np.ndarray
    snap_q: np.ndarray


def _prepare(
    rewards: Mapping[str, np.ndarray],
    runs: Sequence[RunSpec],
    steps: int,
    schedule: Schedule,
    window: int,
    value_tol: float,
    comms: Comms,
    survey: Survey,
    snapshot_at: int | None,
    unobserved: str,
) -> _Batch:
    """Check the batch and turn it into the arrays and tables the kernels read."""
    if steps < 1 or window < 1:
        raise ConfigError(f"steps = {steps}, window = {window}: both must be >= 1")
    if snapshot_at is not None and not 1 <= snapshot_at <= steps:
        raise ConfigError(f"snapshot after {snapshot_at} steps: need 1 … {steps}")
    if not runs:
        raise ConfigError("no runs to do")
    kinds: list[str] = sorted({spec.reward for spec in runs})
    missing = [k for k in kinds if k not in rewards]
    if missing:
        raise ConfigError(f"reward {missing[0]!r} requested by a run but not given")
    grids = [prepare_reward(rewards[k], k, unobserved) for k in kinds]
    if len({g.shape for g in grids}) != 1:
        raise ConfigError(f"reward grids differ in shape: {[g.shape for g in grids]}")
    rows, cols = grids[0].shape
    n_cells = rows * cols
    starts = tuple(
        random_starts(spec.seed, spec.agents, n_cells) if spec.starts is None else spec.starts
        for spec in runs
    )
    for cells in starts:
        bad = [c for c in cells if not 0 <= c < n_cells]
        if bad:
            raise ConfigError(f"start cell {bad[0]} is off the {rows} × {cols} grid")
    return _Batch(
        runs=runs,
        steps=steps,
        window=window,
        schedule=schedule,
        comms=comms,
        kinds=kinds,
        rewards=np.ascontiguousarray(np.stack(grids).reshape(len(grids), n_cells)),
        tol_of_kind=[value_tol * (float(np.abs(g).max()) or 1.0) for g in grids],
        starts=starts,
        rows=rows,
        cols=cols,
        t_keys=sorted({(spec.t_half, spec.decay_scale) for spec in runs}),
        a_keys=sorted({(spec.a_half, spec.decay_scale) for spec in runs}),
        snap_at=snapshot_at or 0,
        period=comms.period_steps(survey.slot_s),
        move_ms=survey.move_ms(),
        sample_ms=to_ms(survey.sample_s),
    )


def _outputs(batch: _Batch, record_curve: bool, record_actions: bool) -> _Outputs:
    """Zeroed arrays for every run of `batch`."""
    n_runs, steps, n_cells = len(batch.runs), batch.steps, batch.rows * batch.cols
    k_max = max(spec.agents for spec in batch.runs)
    return _Outputs(
        q=np.zeros((n_runs, n_cells, 4)),
        policy=np.zeros((n_runs, n_cells), dtype=np.int8),
        visits=np.zeros((n_runs, n_cells), dtype=np.int64),
        conv=np.zeros((n_runs, 3), dtype=np.int64),
        curve=np.zeros((n_runs, steps if record_curve else 0)),
        actions=np.full((n_runs, steps if record_actions else 0, k_max), -1, dtype=np.int8),
        parts=np.zeros((n_runs, k_max, 4), dtype=np.int64),
        total=np.zeros((n_runs, k_max), dtype=np.int64),
        surfacings=np.zeros(n_runs, dtype=np.int64),
        collisions=np.zeros(n_runs, dtype=np.int64),
        conv_ms=np.zeros(n_runs, dtype=np.int64),
        snap_q=np.zeros((n_runs, n_cells if batch.snap_at else 0, 4)),
    )


def _chunks(batch: _Batch) -> list[np.ndarray]:
    """The runs' indices in chunks of similar agent counts, which keep the uniform buffer small and dense.

    The comms kernels run each run whole (a surface vehicle may be steps ahead of another), so
    their chunks hold only as many runs as the budget has room for all their uniforms.
    """
    runs, steps = batch.runs, batch.steps
    k_max = max(spec.agents for spec in runs)
    whole = batch.comms.mode != CommsMode.IDEAL
    chunk_runs = max(1, min(_RUN_CHUNK, _UNIFORM_BUDGET // (steps * k_max))) if whole else _RUN_CHUNK
    order = sorted(range(len(runs)), key=lambda i: runs[i].agents)
    return [np.array(order[lo : lo + chunk_runs]) for lo in range(0, len(runs), chunk_runs)]


def _tables(batch: _Batch, t0: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The temperature and learning-rate tables of steps t0 … t0 + n − 1 (rows: `t_keys`, `a_keys`)."""
    s = batch.schedule
    return tuple(  # type: ignore[return-value]
        _schedule_table(
            lo,
            hi,
            np.array([half for half, _ in keys], dtype=np.float64),
            np.array([scale for _, scale in keys], dtype=np.int64),
            t0,
            n,
        )
        for lo, hi, keys in ((s.t_min, s.t_max, batch.t_keys), (s.a_min, s.a_max, batch.a_keys))
    )


def _run_chunk(batch: _Batch, out: _Outputs, idx: np.ndarray, scratch: np.ndarray) -> None:
    """Run the runs `idx` of `batch` to the end in its comms mode, filling their rows of `out`.

    The uniforms are drawn into `scratch` (a bigger array is made when a chunk needs more).
    """
    runs, steps, comms = batch.runs, batch.steps, batch.comms
    chunk = [runs[i] for i in idx]
    k_chunk = max(spec.agents for spec in chunk)
    whole = comms.mode != CommsMode.IDEAL
    block = steps if whole else max(1, min(steps, _UNIFORM_BUDGET // (len(chunk) * k_chunk)))
    gens = [np.random.default_rng(spec.seed) for spec in chunk]
    pos = np.zeros((len(chunk), k_chunk), dtype=np.int64)
    for row, i in enumerate(idx):
        pos[row, : runs[i].agents] = batch.starts[i]
    state = Runs(
        q=out.q[idx],
        pos=pos,
        policy=out.policy[idx],
        visits=out.visits[idx],
        conv=out.conv[idx],
        rewards=batch.rewards,
        reward_of_run=np.array([batch.kinds.index(s.reward) for s in chunk], dtype=np.int64),
        n_agents=np.array([s.agents for s in chunk], dtype=np.int64),
        gamma=np.array([s.gamma for s in chunk], dtype=np.float64),
        value_tol=np.array([batch.tol_of_kind[batch.kinds.index(s.reward)] for s in chunk]),
        rows=batch.rows,
        cols=batch.cols,
    )
    rec = Recorders(out.curve[idx], out.actions[idx], batch.snap_at, out.snap_q[idx])
    parts = out.parts[idx]
    clock = Clock(
        move_ms=batch.move_ms,
        sample_ms=batch.sample_ms,
        surfacing_ms=to_ms(comms.surfacing_s),
        slot_ms=to_ms(comms.slot_s),
        backoff=comms.backoff_slots,
        period=batch.period,
        parts=parts,
        total=out.total[idx],
        moving=parts[:, :, 0].copy(),
        conv_ms=out.conv_ms[idx],
        surfacings=np.zeros(len(chunk), dtype=np.int64),
        collisions=np.zeros(len(chunk), dtype=np.int64),
        keys=np.array(
            [backoff_key(spec.seed) for spec in chunk] if comms.mode == CommsMode.SURFACE else [], dtype=np.uint64
        ),
    )
    t_idx = np.array([batch.t_keys.index((s.t_half, s.decay_scale)) for s in chunk], dtype=np.int64)
    a_idx = np.array([batch.a_keys.index((s.a_half, s.decay_scale)) for s in chunk], dtype=np.int64)
    kernel = {CommsMode.UNDERWATER: _advance_underwater, CommsMode.SURFACE: _advance_surface}.get(comms.mode)
    shape = (len(chunk), block, k_chunk)
    need = math.prod(shape)
    uniforms = (scratch[:need] if scratch.size >= need else np.empty(need)).reshape(shape)
    for t0 in range(0, steps, block):
        n = min(block, steps - t0)
        _draw(uniforms, [spec.agents for spec in chunk], gens, n)
        sched = Schedules(*_tables(batch, t0, n), t_idx, a_idx)
        if kernel is None:
            # The whole buffer, never a slice: one compiled layout for every block.
            _advance(state, sched, rec, clock, uniforms, t0, n)
        else:
            kernel(state, sched, rec, clock, uniforms)
    if comms.mode == CommsMode.IDEAL:
        # Nobody waits in the ideal mission: each vehicle's time is its cells and its moves.
        parts[:, :, 0] = clock.moving
        for row, spec in enumerate(chunk):
            parts[row, : spec.agents, 1] = steps * batch.sample_ms
        clock.total[:] = parts.sum(axis=2)
    out.q[idx], out.policy[idx], out.visits[idx], out.conv[idx] = (
        state.q,
        state.policy,
        state.visits,
        state.conv,
    )
    out.curve[idx], out.actions[idx], out.snap_q[idx] = rec.curve, rec.actions, rec.snap_q
    out.parts[idx], out.total[idx], out.conv_ms[idx] = parts, clock.total, clock.conv_ms
    out.surfacings[idx], out.collisions[idx] = clock.surfacings, clock.collisions


def _draw(uniforms: np.ndarray, agents: list[int], gens: list[np.random.Generator], n: int) -> None:
    """Draw run i's next `n` steps of uniforms (`agents[i]` a step, from `gens[i]`) into `uniforms[i]`.

    A run with the chunk's full number of agents is drawn in place, with no array to copy from:
    the draws are a serial part of the batch (about 15 % of the benchmark's batch on 2 threads).
    """
    for row, (k, gen) in enumerate(zip(agents, gens, strict=True)):
        if k == uniforms.shape[2]:
            gen.random(out=uniforms[row, :n])
        else:
            uniforms[row, :n, :k] = gen.random((n, k))


def _assemble(batch: _Batch, out: _Outputs, record_curve: bool, record_actions: bool) -> BatchResult:
    """Judge convergence and policy quality of every run and package the batch's result."""
    steps, window, runs = batch.steps, batch.window, batch.runs
    # Converged = the policy's last change, if it then held for a whole window to the run's end.
    policy_at = [converged_at(int(n), steps, window) for n in out.conv[:, 0]]
    policy_ms = np.array(
        [-1 if n is None else ms for n, ms in zip(policy_at, out.conv_ms, strict=True)], dtype=np.int64
    )
    clock = MissionClock(
        batch.comms, batch.period, out.parts, out.total, out.surfacings, out.collisions, policy_ms
    )
    paid = batch.rewards[[batch.kinds.index(spec.reward) for spec in runs]]
    quality = policy_quality(
        paid, np.array([spec.gamma for spec in runs]), out.policy, batch.rows, batch.cols
    )
    return BatchResult(
        runs=tuple(runs),
        steps=steps,
        window=window,
        starts=batch.starts,
        q=out.q,
        policy=out.policy,
        visits=out.visits,
        policy_steps=tuple(policy_at),
        value_steps=tuple(converged_at(int(n), steps, window) for n in out.conv[:, 1]),
        policy_last_change=tuple(int(c) for c in out.conv[:, 0]),
        curve=out.curve if record_curve else None,
        actions=out.actions if record_actions else None,
        clock=clock,
        action_steps=tuple(converged_at(int(n), steps, window) for n in out.conv[:, 2]),
        action_last_change=tuple(int(c) for c in out.conv[:, 2]),
        policy_loss=quality.policy_loss,
        optimal_action_share=quality.optimal_action_share,
        snapshot_q=out.snap_q if batch.snap_at else None,
    )


def run_batch(
    rewards: Mapping[str, np.ndarray],
    runs: Sequence[RunSpec],
    steps: int,
    *,
    schedule: Schedule | None = None,
    window: int = WINDOW,
    value_tol: float = VALUE_TOL,
    record_curve: bool = False,
    record_actions: bool = False,
    jobs: int | None = None,
    progress: Callable[[int], None] | None = None,
    comms: Comms | None = None,
    survey: Survey | None = None,
    snapshot_at: int | None = None,
    unobserved: str = UNOBSERVED,
) -> BatchResult:
    """Run every `RunSpec` for `steps` steps on its reward grid (`rewards[spec.reward]`).

    Args:
        rewards: reward grids by kind, all (rows, cols), NaN for unobserved cells.
        runs: the runs; each names its reward kind, agents, half-lives, γ, seed, starts.
        steps: steps per run (every agent acts once per step).
        jobs: threads for the compiled kernel (default: numba's default).
        progress: called with the number of runs just finished.
        comms: how agents share updates (default `ideal`: one synchronous table).
        survey: cell size, speed and sampling time for the mission clock (default 1 m cells).
        snapshot_at: also keep each run's (team) Q-table after this many steps, 1 … steps.
        unobserved: what unobserved cells pay, one of `params.UNOBSERVED_FILLS`.

    Raises:
        ConfigError: a reward kind is missing, a start cell is off the grid, or a
            count is not positive.
    """
    batch = _prepare(
        rewards,
        runs,
        steps,
        schedule or Schedule(),
        window,
        value_tol,
        comms or Comms(),
        survey or Survey(1.0, 1.0),
        snapshot_at,
        unobserved,
    )
    if jobs is not None:
        numba.set_num_threads(max(1, min(jobs, numba.config.NUMBA_NUM_THREADS)))  # type: ignore[attr-defined]
    out = _outputs(batch, record_curve, record_actions)
    # One buffer of uniforms for every chunk: a new one per chunk paid its page faults each time
    # (about 35 ms for a full 32 MiB buffer). Its pages are touched only as far as the draws fill it.
    scratch = np.empty(_UNIFORM_BUDGET)
    for idx in _chunks(batch):
        _run_chunk(batch, out, idx, scratch)
        if progress is not None:
            progress(len(idx))
    return _assemble(batch, out, record_curve, record_actions)


def concat_batches(parts: Sequence[BatchResult]) -> BatchResult:
    """Join the results of chunks of one batch, in order, into what one `run_batch` of all their runs returns.

    Each chunk pads its agent axis to its own widest run; the join pads every chunk to the
    widest of all, as one batch does (actions −1, times 0).

    Raises:
        ConfigError: no parts, or parts of batches with other steps, window, comms or recordings.
    """
    if not parts:
        raise ConfigError("no batches to join")
    first = parts[0]
    optional = ("curve", "actions", "snapshot_q", "policy_loss", "optimal_action_share")
    kinds = {
        (p.steps, p.window, p.clock.comms, p.clock.period, *(getattr(p, f) is None for f in optional))
        for p in parts
    }
    if len(kinds) != 1:
        raise ConfigError("batches to join differ in steps, window, comms or what they recorded")

    def rows(name: str) -> tuple[Any, ...]:
        return tuple(itertools.chain.from_iterable(getattr(p, name) for p in parts))

    clocks = [p.clock for p in parts]
    return BatchResult(
        runs=tuple(itertools.chain.from_iterable(p.runs for p in parts)),
        steps=first.steps,
        window=first.window,
        starts=tuple(itertools.chain.from_iterable(p.starts for p in parts)),
        q=_joined([p.q for p in parts]),
        policy=_joined([p.policy for p in parts]),
        visits=_joined([p.visits for p in parts]),
        policy_steps=rows("policy_steps"),
        value_steps=rows("value_steps"),
        policy_last_change=rows("policy_last_change"),
        curve=_maybe_joined([p.curve for p in parts]),
        actions=_maybe_joined([p.actions for p in parts], agent_axis=2, fill=-1),
        clock=MissionClock(
            first.clock.comms,
            first.clock.period,
            _joined([c.parts for c in clocks], agent_axis=1),
            _joined([c.total_ms for c in clocks], agent_axis=1),
            _joined([c.surfacings for c in clocks]),
            _joined([c.collisions for c in clocks]),
            _joined([c.policy_ms for c in clocks]),
        ),
        action_steps=rows("action_steps"),
        action_last_change=rows("action_last_change"),
        policy_loss=_maybe_joined([p.policy_loss for p in parts]),
        optimal_action_share=_maybe_joined([p.optimal_action_share for p in parts]),
        snapshot_q=_maybe_joined([p.snapshot_q for p in parts]),
    )


def _joined(arrays: Sequence[np.ndarray], agent_axis: int | None = None, fill: int = 0) -> np.ndarray:
    """The arrays' rows one after another, `agent_axis` padded with `fill` to the widest."""
    if agent_axis is not None:
        width = max(a.shape[agent_axis] for a in arrays)
        arrays = [
            np.pad(
                a,
                [
                    (0, width - a.shape[agent_axis]) if axis == agent_axis else (0, 0)
                    for axis in range(a.ndim)
                ],
                constant_values=fill,
            )
            for a in arrays
        ]
    return np.concatenate(arrays)


def _maybe_joined(
    arrays: Sequence[np.ndarray | None], agent_axis: int | None = None, fill: int = 0
) -> np.ndarray | None:
    """`_joined`, or None where the batch did not record it (every part alike)."""
    present = [a for a in arrays if a is not None]
    return _joined(present, agent_axis, fill) if present else None
