"""The batch engine against the plain reference, and the algorithm's rules one by one."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uwmarl_cli.errors import ConfigError, OptionError
from uwmarl_cli.marl import engine
from uwmarl_cli.marl.engine import boltzmann_action, move, random_starts, run_batch
from uwmarl_cli.marl.params import UNOBSERVED, UNOBSERVED_FILLS, RunSpec, Schedule, radioactive_decay

from .reference import reference_run
from .strategies import grid_runs

LEFT, RIGHT, UP, DOWN = 0, 1, 2, 3


def _assert_same_as_reference(
    rewards: dict[str, np.ndarray],
    runs: list[RunSpec],
    steps: int,
    window: int,
    value_tol: float,
    unobserved: str = UNOBSERVED,
) -> None:
    result = run_batch(
        rewards,
        runs,
        steps,
        window=window,
        value_tol=value_tol,
        record_curve=True,
        record_actions=True,
        unobserved=unobserved,
    )
    for i, spec in enumerate(runs):
        ref = reference_run(
            rewards[spec.reward],
            list(result.starts[i]),
            steps,
            spec.t_half,
            spec.a_half,
            spec.gamma,
            spec.seed,
            window,
            value_tol,
            decay_per=spec.decay_per,
            unobserved=unobserved,
        )
        assert np.array_equal(result.q[i], np.array(ref.q)), f"run {i}: Q-tables differ"
        assert result.actions is not None and result.curve is not None
        assert np.array_equal(result.actions[i, :, : spec.agents], np.array(ref.actions))
        assert np.array_equal(result.visits[i], np.array(ref.visits))
        assert np.array_equal(result.curve[i], np.array(ref.curve))
        assert result.policy_steps[i] == ref.policy_steps
        assert result.value_steps[i] == ref.value_steps
        assert result.policy_last_change[i] == ref.policy_last_change
        assert (result.action_steps[i], result.action_last_change[i]) == (
            ref.action_steps,
            ref.action_last_change,
        )
        if result.policy_steps[i] is not None:
            assert result.policy_steps[i] == result.policy_last_change[i]


@settings(max_examples=40, deadline=None)
@given(grid_runs(max_agents=4), st.sampled_from(UNOBSERVED_FILLS))
def test_engine_equals_reference_exactly(problem: tuple[np.ndarray, RunSpec, int], unobserved: str) -> None:
    reward, spec, steps = problem
    _assert_same_as_reference(
        {"raw": reward}, [spec], steps, window=10, value_tol=1e-3, unobserved=unobserved
    )


def test_mixed_batch_across_chunks_and_blocks_equals_reference(monkeypatch: pytest.MonkeyPatch) -> None:
    # Tiny chunks and uniform blocks make runs cross chunk and block boundaries.
    monkeypatch.setattr(engine, "_RUN_CHUNK", 3)
    monkeypatch.setattr(engine, "_UNIFORM_BUDGET", 40)
    rng = np.random.default_rng(7)
    raw = rng.random((3, 4))
    raw[1, 1] = np.nan
    rewards = {"raw": raw, "expanded": 100.0 ** np.sqrt(raw)}
    runs = [
        RunSpec(agents=k, t_half=th, a_half=ah, seed=seed, reward=kind)
        for k, th, ah, seed, kind in [
            (5, 20, 50, 1, "expanded"),
            (1, 200, 5, 2, "raw"),
            (3, 5, 200, 3, "expanded"),
            (2, 50, 50, 4, "raw"),
            (1, 5, 5, 5, "expanded"),
            (4, 100, 20, 6, "raw"),
            (2, 10, 10, 7, "expanded"),
        ]
    ]
    runs += [RunSpec(agents=3, t_half=20, a_half=50, seed=8, reward="raw", decay_per="update")]
    _assert_same_as_reference(rewards, runs, steps=300, window=25, value_tol=1e-4)


def test_decay_starts_at_max_halves_the_gap_each_half_life_and_tends_to_min() -> None:
    assert radioactive_decay(0.01, 1000.0, 200.0, 0) == 1000.0
    assert radioactive_decay(0.01, 1000.0, 200.0, 200) == pytest.approx(0.01 + 999.99 / 2, rel=1e-12)
    assert radioactive_decay(0.01, 1000.0, 200.0, 600) == pytest.approx(0.01 + 999.99 / 8, rel=1e-12)
    assert radioactive_decay(0.001, 1.0, 50.0, 10_000) == pytest.approx(0.001, rel=1e-9)


@settings(max_examples=50)
@given(st.floats(1, 1e4), st.floats(0, 1e5), st.floats(0, 1e5))
def test_decay_never_increases_and_stays_in_range(half: float, t1: float, t2: float) -> None:
    early, late = sorted((t1, t2))
    assert 0.01 <= radioactive_decay(0.01, 1000.0, half, late) <= radioactive_decay(0.01, 1000.0, half, early)


def test_softmax_at_lowest_temperature_is_finite_and_greedy() -> None:
    q = np.array([[0.0, 500.0, 499.99, -300.0]])
    picks = {boltzmann_action(q, 0, 0.01, u) for u in np.linspace(0, 1, 1000, endpoint=False)}
    with np.errstate(over="ignore"):
        assert np.isinf(np.exp(q[0] / 0.01)).any()  # the textbook form overflows here
    # exp(-1) of the mass goes to the runner-up 0.01 below the best; nothing else gets any.
    assert picks == {1, 2}


def test_softmax_samples_each_action_with_its_probability() -> None:
    q = np.array([[1.0, 2.0, 0.5, 2.0]])
    temperature = 0.7
    p = np.exp((q[0] - q[0].max()) / temperature)
    p /= p.sum()
    us = (np.arange(100_000) + 0.5) / 100_000
    counts = np.bincount([boltzmann_action(q, 0, temperature, u) for u in us], minlength=4)
    np.testing.assert_allclose(counts / us.size, p, atol=2e-5)


@pytest.mark.parametrize(
    ("cell", "action", "expected"),
    [
        ((0, 0), LEFT, (0, 0)),
        ((0, 0), UP, (0, 0)),
        ((0, 0), RIGHT, (0, 1)),
        ((0, 0), DOWN, (1, 0)),
        ((2, 3), RIGHT, (2, 3)),
        ((2, 3), DOWN, (2, 3)),
        ((2, 3), LEFT, (2, 2)),
        ((2, 3), UP, (1, 3)),
        ((1, 2), UP, (0, 2)),
        ((1, 2), DOWN, (2, 2)),
        ((1, 2), LEFT, (1, 1)),
        ((1, 2), RIGHT, (1, 3)),
    ],
)
def test_moves_follow_grid_orientation_and_walls_keep_the_agent(
    cell: tuple[int, int], action: int, expected: tuple[int, int]
) -> None:
    rows, cols = 3, 4
    assert move(cell[0] * cols + cell[1], action, rows, cols) == expected[0] * cols + expected[1]


def test_second_agent_sees_first_agents_update_within_a_step() -> None:
    # Grid [[1, 0]]. Agent 1 in cell 0 goes Right: Q(0,Right) = r0 = 1 (α_0 = 1). Agent 2 in
    # cell 1 goes Left into cell 0: its target must use agent 1's fresh max Q(0,·) = 1.
    # At T_0 = T_max with an all-zero row the four actions are equally likely: action = ⌊4u⌋.
    seed = next(
        s for s in range(10_000) if [int(4 * u) for u in np.random.default_rng(s).random(2)] == [RIGHT, LEFT]
    )
    spec = RunSpec(agents=2, t_half=100, a_half=100, seed=seed, gamma=0.9, reward="raw", starts=(0, 1))
    result = run_batch({"raw": np.array([[1.0, 0.0]])}, [spec], steps=1)
    assert result.q[0, 0, RIGHT] == 1.0
    assert result.q[0, 1, LEFT] == pytest.approx(0.9 * 1.0)


@pytest.mark.parametrize(
    ("shape", "goal", "best"),
    [((1, 5), 4, RIGHT), ((1, 5), 0, LEFT), ((5, 1), 0, UP), ((5, 1), 4, DOWN)],
)
def test_policy_converges_to_the_analytic_optimum_on_a_corridor(
    shape: tuple[int, int], goal: int, best: int
) -> None:
    # One rewarding cell at the end of a corridor: from every other cell the only optimal
    # action is the one towards it (Q* = γ^d / (1 − γ) falls with the distance d).
    reward = np.zeros(shape)
    reward.flat[goal] = 1.0
    spec = RunSpec(agents=3, t_half=50, a_half=300, seed=11, reward="raw")
    result = run_batch({"raw": reward}, [spec], steps=4000, window=200)
    converged = result.policy_steps[0]
    assert converged is not None and converged <= 4000 - 200
    others = [s for s in range(5) if s != goal]
    assert list(result.policy[0, others]) == [best] * 4


def test_convergence_is_the_last_policy_change_not_the_first_quiet_window() -> None:
    # With a short window, runs often rest longer than the window early and change again later:
    # those must report their last change, not the end of their first rest.
    reward = np.random.default_rng(3).random((3, 3))
    window, steps = 15, 400
    runs = [RunSpec(agents=1, t_half=40, a_half=40, seed=s, reward="raw", starts=(0,)) for s in range(12)]
    result = run_batch({"raw": reward}, runs, steps, window=window)
    rested_early = 0
    for i, spec in enumerate(runs):
        ref = reference_run(reward, [0], steps, spec.t_half, spec.a_half, spec.gamma, spec.seed, window, 1e-4)
        changes = [0, *ref.policy_changes]
        rested_early += any(b - a >= window for a, b in itertools.pairwise(changes))
        expected = changes[-1] if steps - changes[-1] >= window else None
        assert (result.policy_steps[i], result.policy_last_change[i]) == (expected, changes[-1])
    assert rested_early > 0


def test_run_too_short_for_the_window_reports_no_convergence() -> None:
    spec = RunSpec(agents=2, t_half=10, a_half=10, seed=3, reward="raw")
    result = run_batch({"raw": np.arange(4.0).reshape(2, 2)}, [spec], steps=50, window=100)
    assert result.policy_steps == (None,)
    assert result.value_steps == (None,)


def test_run_whose_policy_keeps_changing_never_converges() -> None:
    # Temperature held at its maximum and the learning rate at its minimum: actions stay
    # uniformly random and Q creeps up by visit counts, so the greedy policy keeps flipping.
    spec = RunSpec(agents=1, t_half=10, a_half=10, seed=5, reward="raw")
    hot = Schedule(t_min=1000.0, t_max=1000.0, a_min=0.001, a_max=0.001)
    reward = np.random.default_rng(0).random((4, 4))
    result = run_batch({"raw": reward}, [spec], steps=3000, window=200, schedule=hot)
    assert result.policy_steps == (None,)
    assert result.policy_last_change[0] > 3000 - 200


def test_unobserved_cells_pay_nothing_and_keep_q_finite() -> None:
    reward = np.array([[np.nan, 2.0], [np.nan, np.nan]])
    spec = RunSpec(agents=2, t_half=20, a_half=20, seed=1, reward="raw", starts=(0, 2))
    result = run_batch({"raw": reward}, [spec], steps=500, record_curve=True)
    assert np.isfinite(result.q).all()
    assert result.curve is not None and set(np.unique(result.curve)) <= {0.0, 1.0, 2.0}


def test_random_starts_are_seeded_and_leave_exploration_unchanged() -> None:
    reward = np.random.default_rng(2).random((4, 4))
    drawn = RunSpec(agents=4, t_half=50, a_half=50, seed=9, reward="raw")
    given_cells = RunSpec(
        agents=4, t_half=50, a_half=50, seed=9, reward="raw", starts=random_starts(9, 4, 16)
    )
    a, b = run_batch({"raw": reward}, [drawn, given_cells], steps=200).q
    assert np.array_equal(a, b)
    assert random_starts(9, 4, 16) != random_starts(10, 4, 16)


def test_start_cell_off_the_grid_is_refused() -> None:
    spec = RunSpec(agents=1, t_half=5, a_half=5, seed=0, reward="raw", starts=(4,))
    with pytest.raises(ConfigError, match=r"start cell 4 is off the 2 × 2 grid"):
        run_batch({"raw": np.ones((2, 2))}, [spec], steps=5)


def test_missing_or_infinite_reward_is_refused() -> None:
    spec = RunSpec(agents=1, t_half=5, a_half=5, seed=0, reward="expanded")
    with pytest.raises(ConfigError, match="reward 'expanded' requested by a run but not given"):
        run_batch({"raw": np.ones((2, 2))}, [spec], steps=5)
    with pytest.raises(ConfigError, match="reward 'expanded': holds infinite values"):
        run_batch({"expanded": np.array([[np.inf, 1.0]])}, [spec], steps=5)


def test_invalid_run_settings_name_the_parameter() -> None:
    with pytest.raises(OptionError, match=r"^agents = 0: need 1 to 10,000 agents"):
        RunSpec(agents=0, t_half=5, a_half=5, seed=0)
    with pytest.raises(OptionError, match=r"^agents = 100000000000000000000: need 1 to 10,000 agents"):
        RunSpec(agents=10**20, t_half=5, a_half=5, seed=0)
    with pytest.raises(OptionError, match=r"^gamma = 1\.0"):
        RunSpec(agents=1, t_half=5, a_half=5, seed=0, gamma=1.0)
    with pytest.raises(ConfigError, match="2 start cells given for 1 agents"):
        RunSpec(agents=1, t_half=5, a_half=5, seed=0, starts=(0, 1))
