"""The plain, obviously-correct reference of docs/design.md §6: one run, pure Python, one agent at a time.

It shares nothing with the engine but the contract: one uniform per agent-step from
`np.random.default_rng(seed)`, inverse-CDF sampling of the max-subtracted softmax with the
weights summed in action order, unobserved (NaN) cells paid the mean (or 0, or the max) of the
observed cells, half-lives counted in steps or in agent updates; for the comms modes, the rules
of `docs/comms.md` (local tables, replay in ID-token order, the slotted channel, SplitMix64
back-offs keyed from `default_rng([seed, 2])`) and the millisecond mission clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

LEFT, RIGHT, UP, DOWN = 0, 1, 2, 3


@dataclass
class ReferenceRun:
    """Everything one reference run produced."""

    q: list[list[float]]
    visits: list[int]
    actions: list[list[int]]
    curve: list[float]
    policy_steps: int | None
    value_steps: int | None
    policy_last_change: int
    parts: list[list[int]] = field(
        default_factory=list
    )  # per vehicle: moving, sampling, surfacing, channel ms
    total: list[int] = field(default_factory=list)  # per vehicle: finishing time, ms
    surfacings: int = 0
    collisions: int = 0
    policy_ms: int = -1
    policy_changes: list[int] = field(
        default_factory=list
    )  # every step after which a cell's greedy next cell differed
    action_steps: int | None = None
    action_last_change: int = 0


@dataclass(frozen=True)
class Timing:
    """The clock's inputs in ms, and the comms settings."""

    mode: str = "ideal"
    period: int = 1
    move_ms: tuple[int, int, int, int] = (2000, 2000, 2000, 2000)
    sample_ms: int = 6000
    surfacing_ms: int = 10000
    slot_ms: int = 500
    backoff: int = 8


def decay(v_min: float, v_max: float, half: float, t: float) -> float:
    """Radioactive decay of docs/design.md §6."""
    return v_min + (v_max - v_min) * math.exp(-math.log(2.0) * t / half)


def elapsed(t: int, agents: int, decay_per: str) -> int:
    """What the half-lives count before step t: steps, or the updates of every agent in them."""
    return t * agents if decay_per == "update" else t


def softmax_action(q_row: list[float], temperature: float, u: float) -> int:
    """Pick the action whose cumulative-probability interval holds u."""
    m = max(q_row)
    weights = [math.exp((v - m) / temperature) for v in q_row]
    x = u * (((weights[0] + weights[1]) + weights[2]) + weights[3])
    cumulative = 0.0
    for a in range(3):
        cumulative = cumulative + weights[a]
        if x < cumulative:
            return a
    return 3


def step_cell(row: int, col: int, action: int, rows: int, cols: int) -> tuple[int, int]:
    """Move one cell; off the grid, stay."""
    new_row, new_col = row, col
    if action == LEFT:
        new_col = col - 1
    elif action == RIGHT:
        new_col = col + 1
    elif action == UP:
        new_row = row - 1
    elif action == DOWN:
        new_row = row + 1
    if 0 <= new_row < rows and 0 <= new_col < cols:
        return new_row, new_col
    return row, col


def greedy(q_row: list[float]) -> int:
    """argmax with ties to the lowest index."""
    return q_row.index(max(q_row))


def last_change(history: list[object]) -> int:
    """The last step n whose entry differs from step n − 1's (history[0] is before the first step); 0 if none."""
    return max((n for n in range(1, len(history)) if history[n] != history[n - 1]), default=0)


def last_true(flags: list[bool]) -> int:
    """The last step n whose flag is set (flags[0] is before the first step); 0 if none."""
    return max((n for n in range(1, len(flags)) if flags[n]), default=0)


def converged(last: int, steps: int, window: int) -> int | None:
    """docs/design.md §6: the step after which nothing changes, if it then holds for `window` steps to the run's end."""
    return last if steps - last >= window else None


def _ideal_run(
    reward: np.ndarray,
    starts: list[int],
    steps: int,
    t_half: float,
    a_half: float,
    gamma: float,
    seed: int,
    window: int,
    value_tol: float,
    t_range: tuple[float, float] = (0.01, 1000.0),
    a_range: tuple[float, float] = (0.001, 1.0),
    timing: Timing | None = None,
    decay_per: str = "step",
    unobserved: str = "mean",
) -> ReferenceRun:
    """Run the paper's algorithm once with one synchronous table, the slow and obvious way."""
    timing = timing or Timing()
    moving = [0] * len(starts)
    rows, cols = reward.shape
    r, tolerance = _paid(reward, value_tol, unobserved)
    q = [[0.0, 0.0, 0.0, 0.0] for _ in r]
    visits = [0] * len(r)
    cells = [(s // cols, s % cols) for s in starts]
    rng = np.random.default_rng(seed)
    policies: list[object] = [[greedy(row) for row in q]]
    big, team_ms = [False], [0]
    actions, curve = [], []
    for t in range(steps):
        u = elapsed(t, len(starts), decay_per)
        temperature = decay(t_range[0], t_range[1], t_half, u)
        alpha = decay(a_range[0], a_range[1], a_half, u)
        biggest_change = 0.0
        collected = 0.0
        step_actions = []
        for k in range(len(cells)):
            row, col = cells[k]
            s = row * cols + col
            a = softmax_action(q[s], temperature, float(rng.random()))
            next_row, next_col = step_cell(row, col, a, rows, cols)
            s_next = next_row * cols + next_col
            old = q[s][a]
            q[s][a] = old + alpha * ((r[s] + gamma * max(q[s_next])) - old)
            biggest_change = max(biggest_change, abs(q[s][a] - old))
            collected += r[s]
            visits[s] += 1
            if (next_row, next_col) != (row, col):
                moving[k] += timing.move_ms[a]
            cells[k] = (next_row, next_col)
            step_actions.append(a)
        actions.append(step_actions)
        curve.append(collected / len(cells))
        policies.append([greedy(row) for row in q])
        big.append(biggest_change >= tolerance)
        team_ms.append(max(m + (t + 1) * timing.sample_ms for m in moving))
    parts = [[m, steps * timing.sample_ms, 0, 0] for m in moving]
    return _finish(
        q,
        visits,
        actions,
        curve,
        policies,
        big,
        team_ms,
        window,
        parts,
        [sum(p) for p in parts],
        0,
        0,
        reward.shape,
    )


def _finish(
    q: list[list[float]],
    visits: list[int],
    actions: list[list[int]],
    curve: list[float],
    policies: list[object],
    big: list[bool],
    team_ms: list[int],
    window: int,
    parts: list[list[int]],
    total: list[int],
    surfacings: int,
    collisions: int,
    shape: tuple[int, int],
) -> ReferenceRun:
    """Judge convergence on the per-step histories (index 0 before the first step) and package the run.

    The policy is the cell each greedy action leads to: two actions that lead to the same cell are
    one policy. The action index history is judged on its own.
    """
    rows, cols = shape
    steps = len(policies) - 1
    heading = [
        [step_cell(s // cols, s % cols, a, rows, cols) for s, a in enumerate(greedy_actions)]  # type: ignore[arg-type]
        for greedy_actions in policies
    ]
    changed = last_change(heading)
    policy_steps = converged(changed, steps, window)
    action_changed = last_change(policies)
    return ReferenceRun(
        q,
        visits,
        actions,
        curve,
        policy_steps,
        converged(last_true(big), steps, window),
        changed,
        parts,
        total,
        surfacings,
        collisions,
        -1 if policy_steps is None else team_ms[changed],
        [n for n in range(1, steps + 1) if heading[n] != heading[n - 1]],
        converged(action_changed, steps, window),
        action_changed,
    )


def reference_run(
    reward: np.ndarray,
    starts: list[int],
    steps: int,
    t_half: float,
    a_half: float,
    gamma: float,
    seed: int,
    window: int,
    value_tol: float,
    timing: Timing | None = None,
    decay_per: str = "step",
    unobserved: str = "mean",
) -> ReferenceRun:
    """Run the paper's algorithm once in the comms mode of `timing` (default ideal)."""
    timing = timing or Timing()
    run = {"ideal": _ideal_run, "underwater": _underwater_run, "surface": _surface_run}[timing.mode]
    return run(
        reward,
        starts,
        steps,
        t_half,
        a_half,
        gamma,
        seed,
        window,
        value_tol,
        timing=timing,
        decay_per=decay_per,
        unobserved=unobserved,
    )


def splitmix_uniform(key: int, n: int) -> float:
    """The n-th uniform of the SplitMix64 stream `key`."""
    mask = (1 << 64) - 1
    z = (key + (n + 1) * 0x9E3779B97F4A7C15) & mask
    z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & mask
    z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & mask
    z = z ^ (z >> 31)
    return (z >> 11) / 2.0**53


def _paid(reward: np.ndarray, value_tol: float, unobserved: str) -> tuple[list[float], float]:
    """Each cell's reward, row-major (unobserved NaN pays the fill), and the ΔQ tolerance relative to the largest."""
    seen = [float(v) for v in reward.ravel() if not math.isnan(v)]
    fill = 0.0
    if seen and unobserved == "mean":
        fill = math.fsum(seen) / len(seen)
    elif seen and unobserved == "max":
        fill = max(seen)
    r = [fill if math.isnan(v) else float(v) for v in reward.ravel()]
    largest = max(abs(v) for v in r)
    return r, value_tol * (largest if largest != 0 else 1.0)


def _q_update(
    q: list[list[float]], s: int, a: int, s_next: int, r: float, alpha: float, gamma: float
) -> float:
    """One Q-learning update of table q; return |ΔQ|."""
    old = q[s][a]
    q[s][a] = old + alpha * ((r + gamma * max(q[s_next])) - old)
    return abs(q[s][a] - old)


def _underwater_run(
    reward: np.ndarray,
    starts: list[int],
    steps: int,
    t_half: float,
    a_half: float,
    gamma: float,
    seed: int,
    window: int,
    value_tol: float,
    timing: Timing,
    decay_per: str = "step",
    unobserved: str = "mean",
) -> ReferenceRun:
    """Local tables; every `period` cells all surface, replay their logs onto the shared table in ID order."""
    rows, cols = reward.shape
    r, tolerance = _paid(reward, value_tol, unobserved)
    n = len(starts)
    shared = [[0.0] * 4 for _ in r]
    local = [[row[:] for row in shared] for _ in range(n)]
    logs: list[list[tuple[int, int, int, float]]] = [[] for _ in range(n)]
    visits = [0] * len(r)
    cells = list(starts)
    rng = np.random.default_rng(seed)
    policies: list[object] = [[greedy(row) for row in shared]]
    big, team_ms = [False], [0]
    actions, curve = [], []
    clock = [0] * n
    parts = [[0, 0, 0, 0] for _ in range(n)]
    surfacings = 0
    for t in range(steps):
        temperature = decay(0.01, 1000.0, t_half, elapsed(t, n, decay_per))
        alpha = decay(0.001, 1.0, a_half, elapsed(t, n, decay_per))
        surfacing = (t + 1) % timing.period == 0
        us = [float(rng.random()) for _ in range(n)]
        for k in range(n):
            clock[k] += timing.sample_ms
            parts[k][1] += timing.sample_ms
        if surfacing and n >= 2:
            surfacings += 1
            ascent = timing.surfacing_ms // 2
            up = [c + ascent for c in clock]
            end = max(up) + n * timing.slot_ms
            for k in range(n):
                parts[k][3] += end - up[k]
                parts[k][2] += timing.surfacing_ms
                clock[k] = end + timing.surfacing_ms - ascent
        biggest, collected, step_actions = 0.0, 0.0, []
        for k in range(n):
            table = shared if surfacing else local[k]
            if surfacing:
                for s_old, a_old, n_old, alpha_old in logs[k]:
                    biggest = max(biggest, _q_update(shared, s_old, a_old, n_old, r[s_old], alpha_old, gamma))
                logs[k] = []
            s = cells[k]
            a = softmax_action(table[s], temperature, us[k])
            row, col = step_cell(s // cols, s % cols, a, rows, cols)
            s_next = row * cols + col
            change = _q_update(table, s, a, s_next, r[s], alpha, gamma)
            if surfacing:
                biggest = max(biggest, change)
            else:
                logs[k].append((s, a, s_next, alpha))
            collected += r[s]
            visits[s] += 1
            if s_next != s:
                clock[k] += timing.move_ms[a]
                parts[k][0] += timing.move_ms[a]
            cells[k] = s_next
            step_actions.append(a)
        actions.append(step_actions)
        curve.append(collected / n)
        if surfacing:
            local = [[row[:] for row in shared] for _ in range(n)]
        # The shared table only changes at a surfacing; between them its policy stands still.
        policies.append([greedy(row) for row in shared])
        big.append(surfacing and biggest >= tolerance)
        team_ms.append(max(clock))
    return _finish(
        shared,
        visits,
        actions,
        curve,
        policies,
        big,
        team_ms,
        window,
        parts,
        clock,
        surfacings,
        0,
        (rows, cols),
    )


def _surface_run(
    reward: np.ndarray,
    starts: list[int],
    steps: int,
    t_half: float,
    a_half: float,
    gamma: float,
    seed: int,
    window: int,
    value_tol: float,
    timing: Timing,
    decay_per: str = "step",
    unobserved: str = "mean",
) -> ReferenceRun:
    """The slotted channel, event by event: request, data on success, binary exponential back-off on a collision."""
    rows, cols = reward.shape
    r, tolerance = _paid(reward, value_tol, unobserved)
    n = len(starts)
    uniforms = np.random.default_rng(seed).random((steps, n))
    key = int(np.random.default_rng([seed, 2]).integers(0, 2**63))
    team = [[0.0] * 4 for _ in r]
    local = [[[0.0] * 4 for _ in r] for _ in range(n)]
    visits = [0] * len(r)
    cells = list(starts)
    step = [0] * n
    state = ["work"] * n
    ready = [timing.sample_ms] * n
    request = [0] * n
    tries = [0] * n
    pending: list[tuple[int, int, int, int, int]] = [(0, 0, 0, 0, 0)] * n  # s, a, s', t, leg ms
    parts = [[0, timing.sample_ms, 0, 0] for _ in range(n)]
    total = [0] * n
    actions = [[-1] * n for _ in range(steps)]
    collected = [[0.0] * n for _ in range(steps)]  # by step and vehicle, summed in vehicle order
    busy_until, sender, deliver_at = 0, None, 0
    delivered, draws, collisions = 0, 0, 0
    policies: list[object] = [[greedy(row) for row in team]]
    big, team_ms = [False], [0]
    biggest = 0.0
    while True:
        events = []
        if sender is not None:
            events.append((deliver_at, 0, sender))
        events += [(ready[k], 1, k) for k in range(n) if state[k] == "work"]
        events += [(request[k] * timing.slot_ms, 2, k) for k in range(n) if state[k] == "request"]
        if not events:
            break
        now, kind, k = min(events)
        if kind == 0:
            s, a, s_next, t, leg = pending[k]
            alpha = decay(0.001, 1.0, a_half, elapsed(t, n, decay_per))
            for j in range(n):
                if j != k and state[j] != "done":
                    _q_update(local[j], s, a, s_next, r[s], alpha, gamma)
            biggest = max(biggest, _q_update(team, s, a, s_next, r[s], alpha, gamma))
            cells[k] = s_next
            parts[k][3] += now - ready[k]
            parts[k][0] += leg
            step[k] += 1
            if step[k] == steps:
                state[k], total[k] = "done", now + leg
            else:
                state[k], ready[k] = "work", now + leg + timing.sample_ms
                parts[k][1] += timing.sample_ms
            sender = None
            delivered += 1
            if delivered % n == 0:  # a team step: one delivery per vehicle
                policies.append([greedy(row) for row in team])
                big.append(biggest >= tolerance)
                team_ms.append(now)
                biggest = 0.0
        elif kind == 1:
            t, s = step[k], cells[k]
            u = elapsed(t, n, decay_per)
            a = softmax_action(local[k][s], decay(0.01, 1000.0, t_half, u), float(uniforms[t, k]))
            row, col = step_cell(s // cols, s % cols, a, rows, cols)
            s_next = row * cols + col
            _q_update(local[k], s, a, s_next, r[s], decay(0.001, 1.0, a_half, u), gamma)
            pending[k] = (s, a, s_next, t, timing.move_ms[a] if s_next != s else 0)
            visits[s] += 1
            collected[t][k] = r[s]
            actions[t][k] = a
            state[k], request[k], tries[k] = "request", -(-now // timing.slot_ms), 0
        else:
            slot = now // timing.slot_ms
            senders = [j for j in range(n) if state[j] == "request" and request[j] == slot]
            if slot < busy_until:
                for j in senders:
                    request[j] = busy_until
            elif len(senders) == 1:
                state[k], sender = "send", k
                busy_until = slot + 2
                deliver_at = busy_until * timing.slot_ms
            else:
                collisions += 1
                for j in senders:
                    tries[j] += 1
                    width = timing.backoff * 2 ** min(tries[j] - 1, 10)
                    request[j] = slot + 1 + int(splitmix_uniform(key, draws) * width)
                    draws += 1
    curve = []
    for row in collected:
        total_reward = 0.0
        for value in row:
            total_reward += value
        curve.append(total_reward / n)
    return _finish(
        team,
        visits,
        actions,
        curve,
        policies,
        big,
        team_ms,
        window,
        parts,
        total,
        0,
        collisions,
        (rows, cols),
    )
