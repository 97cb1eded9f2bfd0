"""Policy quality against value iteration, and convergence judged by the policy's effect."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uwmarl_cli.errors import ConfigError
from uwmarl_cli.marl import engine
from uwmarl_cli.marl.engine import run_batch
from uwmarl_cli.marl.optimal import optimal_values, policy_quality, policy_values, successors
from uwmarl_cli.marl.params import RunSpec

LEFT, RIGHT, UP, DOWN = 0, 1, 2, 3


def _exact_values(reward: np.ndarray, nxt: np.ndarray, gamma: float, policy: tuple[int, ...]) -> np.ndarray:
    """V^π by solving (I − γP) V = r: no iteration, no shared code with the module under test."""
    n = reward.size
    p = np.zeros((n, n))
    p[np.arange(n), nxt[np.arange(n), list(policy)]] = 1.0
    return np.linalg.solve(np.eye(n) - gamma * p, reward)


@settings(max_examples=25, deadline=None)
@given(
    st.sampled_from([(1, 3), (2, 2), (3, 1), (2, 3)]),
    st.sampled_from([0.0, 0.5, 0.9]),
    st.integers(0, 2**32 - 1),
)
def test_value_iteration_equals_the_best_of_every_policy_evaluated_exactly(
    shape: tuple[int, int], gamma: float, seed: int
) -> None:
    rows, cols = shape
    reward = np.random.default_rng(seed).random(rows * cols) * 10
    nxt = successors(rows, cols)
    every = np.array(
        [_exact_values(reward, nxt, gamma, pi) for pi in itertools.product(range(4), repeat=reward.size)]
    )
    np.testing.assert_allclose(optimal_values(reward, nxt, gamma), every.max(axis=0), rtol=1e-10, atol=1e-10)


def test_successors_follow_grid_orientation_and_walls() -> None:
    nxt = successors(2, 3)
    assert nxt[0].tolist() == [0, 1, 0, 3]  # top-left: Left and Up stay put
    assert nxt[5].tolist() == [4, 5, 2, 5]  # bottom-right: Right and Down stay put


def test_policy_loss_is_zero_for_the_optimal_policy_and_positive_for_a_wrong_one() -> None:
    # A corridor paying only at its east end: every cell's one optimal move is Right (the end
    # cell may go Right or Up or Down: all stay put).
    reward = np.array([[0.0, 0.0, 0.0, 1.0]])
    right = np.full((1, 4), RIGHT, dtype=np.int8)
    wrong = right.copy()
    wrong[0, 1] = LEFT
    quality = policy_quality(
        np.vstack([reward.ravel()] * 2), np.array([0.9, 0.9]), np.vstack([right, wrong]), 1, 4
    )
    assert quality.policy_loss[0] == 0.0
    assert quality.policy_loss[1] > 0.0
    assert quality.optimal_action_share.tolist() == [1.0, 0.75]


def test_policy_values_follow_the_policy() -> None:
    nxt = successors(1, 3)
    reward = np.array([[1.0, 0.0, 2.0]])
    stay = np.array([[LEFT, LEFT, RIGHT]], dtype=np.int8)  # 0 and 2 stay; 1 goes to 0
    v = policy_values(reward, nxt, np.array([0.5]), stay)
    np.testing.assert_allclose(v[0], [2.0, 1.0, 4.0], rtol=1e-12)


def test_flips_between_two_wall_moves_of_a_corner_are_no_policy_change() -> None:
    # 2 × 2 grid, cell 0 is the north-west corner: Left and Up both stay in it.
    policy = np.zeros(4, dtype=np.int8)
    conv = np.zeros(3, dtype=np.int64)
    q = np.zeros((4, 4))
    touched = np.array([0])
    greedy_by_step = [RIGHT, UP, LEFT, UP, LEFT]  # a real change at 1 and 2, then only wall flips
    changed = []
    for n, action in enumerate(greedy_by_step, start=1):
        q[0] = 0.0
        q[0, action] = 1.0
        changed.append(engine._end_step(q, policy, touched, n, True, conv, 2, 2))
    assert changed == [True, True, False, False, False]
    assert conv[0] == 2  # the last real change: the policy's next cell
    assert conv[2] == 5  # the action index kept flipping to the end


def test_a_run_in_a_corner_converges_by_next_cell_no_later_than_by_action_index() -> None:
    # The best cell is the north-east corner: once there, Up and Right both stay.
    reward = np.full((3, 3), 1.0)
    reward[0, 2] = 9.0
    runs = [RunSpec(agents=1, t_half=50, a_half=100, seed=s, reward="raw") for s in range(8)]
    result = run_batch({"raw": reward}, runs, 3000, window=100)
    for i in range(len(runs)):
        assert result.policy_last_change[i] <= result.action_last_change[i]
    assert any(p < a for p, a in zip(result.policy_last_change, result.action_last_change, strict=True))
    assert result.policy_loss is not None and result.optimal_action_share is not None
    assert ((result.policy_loss >= 0) & (result.optimal_action_share <= 1)).all()


def test_unobserved_cells_pay_zero_the_mean_or_the_max_of_the_observed() -> None:
    reward = np.array([[np.nan, 2.0], [4.0, np.nan]])
    spec = RunSpec(agents=2, t_half=20, a_half=20, seed=1, reward="raw", starts=(0, 3))
    paid = {}
    for fill in ("zero", "mean", "max"):
        result = run_batch({"raw": reward}, [spec], steps=1, record_curve=True, unobserved=fill)
        assert result.curve is not None
        paid[fill] = float(result.curve[0, 0])  # both agents start on unobserved cells
    assert paid == {"zero": 0.0, "mean": 3.0, "max": 4.0}
    with pytest.raises(ConfigError, match="unobserved = 'min': expected one of zero, mean, max"):
        run_batch({"raw": reward}, [spec], steps=1, unobserved="min")


def test_decay_per_update_is_per_step_for_one_agent_and_faster_for_many() -> None:
    reward = np.random.default_rng(4).random((3, 3))

    def q(agents: int, decay_per: str) -> np.ndarray:
        spec = RunSpec(agents=agents, t_half=30, a_half=30, seed=2, reward="raw", decay_per=decay_per)
        return run_batch({"raw": reward}, [spec], 200).q[0]

    assert np.array_equal(q(1, "update"), q(1, "step"))
    assert not np.array_equal(q(4, "update"), q(4, "step"))
    with pytest.raises(ConfigError, match="decay_per = 'day': expected one of step, update"):
        RunSpec(agents=1, t_half=5, a_half=5, seed=0, decay_per="day")
