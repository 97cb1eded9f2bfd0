"""The learned policy against the optimum: value iteration on the same MDP the agents learn.

The MDP is the engine's: a cell pays its reward when an agent acts in it, an action moves one
cell (a move off the grid stays), and values are discounted by γ per step. Its optimal values
V*(s) = r(s) + γ max_a V*(next(s, a)) come from value iteration; a greedy policy's values
V^π(s) = r(s) + γ V^π(next(s, π(s))) from iterating the same equation with its one action.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from uwmarl_cli.marl.params import ACTION_DCOL, ACTION_DROW

#: Iterate until γ^n times the largest |value| is below this fraction of it: far below any
#: difference between two policies' values that a float64 reward map can make.
_REL_TOL = 1e-13
#: Next cells within this fraction of the optimal values' spread count as equally good.
_TIE_TOL = 1e-9


def successors(rows: int, cols: int) -> np.ndarray:
    """Return the (cells, 4) cell each action leads to, row-major, moves off the grid staying put."""
    r, c = np.divmod(np.arange(rows * cols), cols)
    out = np.empty((rows * cols, 4), dtype=np.int64)
    for a in range(4):
        nr, nc = r + ACTION_DROW[a], c + ACTION_DCOL[a]
        inside = (nr >= 0) & (nr < rows) & (nc >= 0) & (nc < cols)
        out[:, a] = np.where(inside, nr * cols + nc, r * cols + c)
    return out


def _sweeps(gamma: float) -> int:
    """Iterations after which the discounted tail is below `_REL_TOL` of the values."""
    return 1 if gamma == 0.0 else max(1, math.ceil(math.log(_REL_TOL) / math.log(gamma)))


def optimal_values(reward: np.ndarray, nxt: np.ndarray, gamma: float) -> np.ndarray:
    """Return V* of the flat `reward` (cells,) under successors `nxt` (cells, 4), by value iteration."""
    v = np.zeros_like(reward)
    for _ in range(_sweeps(gamma)):
        v = reward + gamma * v[nxt].max(axis=1)
    return v


def policy_values(reward: np.ndarray, nxt: np.ndarray, gamma: np.ndarray, policy: np.ndarray) -> np.ndarray:
    """Return V^π per run: `reward` and `policy` (runs, cells), `gamma` (runs,), successors (cells, 4)."""
    follow = np.take_along_axis(nxt[None, :, :], policy[:, :, None].astype(np.int64), axis=2)[:, :, 0]
    out = np.empty_like(reward)
    # Each γ iterated its own number of sweeps: a run's values never depend on the other runs of
    # its batch, so chunks of a batch judge their runs exactly as the whole batch does.
    for g in np.unique(gamma):
        runs = np.flatnonzero(gamma == g)
        paid, step = reward[runs], follow[runs]
        rows = np.arange(runs.size)[:, None]
        v = np.zeros_like(paid)
        for _ in range(_sweeps(float(g))):
            v = paid + g * v[rows, step]
        out[runs] = v
    return out


@dataclass(frozen=True)
class PolicyQuality:
    """How close each run's greedy policy is to the optimal one, one value per run."""

    policy_loss: np.ndarray  # mean over cells of (V* − V^π), over the spread of V*; 0 = optimal
    optimal_action_share: np.ndarray  # share of cells whose greedy next cell is an optimal one


def policy_quality(
    reward: np.ndarray, gamma: np.ndarray, policy: np.ndarray, rows: int, cols: int
) -> PolicyQuality:
    """Judge each run's greedy `policy` (runs, cells) on its paid `reward` (runs, cells) and `gamma` (runs,)."""
    nxt = successors(rows, cols)
    n_runs = reward.shape[0]
    v_star = np.empty_like(reward)
    # Runs share a handful of (reward, γ) pairs: solve each MDP once.
    keys: dict[tuple[bytes, float], np.ndarray] = {}
    for i in range(n_runs):
        key = (reward[i].tobytes(), float(gamma[i]))
        if key not in keys:
            keys[key] = optimal_values(reward[i], nxt, float(gamma[i]))
        v_star[i] = keys[key]
    v_pi = policy_values(reward, nxt, gamma, policy)
    spread = v_star.max(axis=1) - v_star.min(axis=1)
    scale = np.where(spread > 0, spread, 1.0)
    loss = np.clip(v_star - v_pi, 0.0, None).mean(axis=1) / scale
    ahead = v_star[
        np.arange(n_runs)[:, None, None], nxt[None, :, :]
    ]  # (runs, cells, 4): V* of each next cell
    chosen = np.take_along_axis(ahead, policy[:, :, None].astype(np.int64), axis=2)[:, :, 0]
    optimal = chosen >= ahead.max(axis=2) - _TIE_TOL * scale[:, None]
    return PolicyQuality(loss, optimal.mean(axis=1))
