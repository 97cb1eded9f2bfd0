"""The plain, obviously-correct reference of DESIGN §6: one run, pure Python, one agent at a time.

It shares nothing with the engine but the contract: one uniform per agent-step from
`np.random.default_rng(seed)`, inverse-CDF sampling of the max-subtracted softmax with the
weights summed in action order, unobserved (NaN) cells paid 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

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


def decay(v_min: float, v_max: float, half: float, t: float) -> float:
    """Radioactive decay of DESIGN §6."""
    return v_min + (v_max - v_min) * math.exp(-math.log(2.0) * t / half)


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
    t_range: tuple[float, float] = (0.01, 1000.0),
    a_range: tuple[float, float] = (0.001, 1.0),
) -> ReferenceRun:
    """Run the paper's algorithm once, the slow and obvious way."""
    rows, cols = reward.shape
    r = [0.0 if math.isnan(v) else float(v) for v in reward.ravel()]
    largest = max(abs(v) for v in r)
    tolerance = value_tol * (largest if largest != 0 else 1.0)
    q = [[0.0, 0.0, 0.0, 0.0] for _ in r]
    visits = [0] * len(r)
    cells = [(s // cols, s % cols) for s in starts]
    rng = np.random.default_rng(seed)
    previous_policy = [greedy(row) for row in q]
    last_change, policy_steps = 0, None
    last_big, value_steps = 0, None
    actions, curve = [], []
    for t in range(steps):
        temperature = decay(t_range[0], t_range[1], t_half, t)
        alpha = decay(a_range[0], a_range[1], a_half, t)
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
            cells[k] = (next_row, next_col)
            step_actions.append(a)
        actions.append(step_actions)
        curve.append(collected / len(cells))
        policy = [greedy(row) for row in q]
        if policy != previous_policy:
            last_change = t + 1
        previous_policy = policy
        if policy_steps is None and t + 1 - last_change >= window:
            policy_steps = last_change
        if biggest_change >= tolerance:
            last_big = t + 1
        if value_steps is None and t + 1 - last_big >= window:
            value_steps = last_big
    return ReferenceRun(q, visits, actions, curve, policy_steps, value_steps, last_change)
