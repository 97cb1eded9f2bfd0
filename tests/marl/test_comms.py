"""Communications and the mission clock: engine against the reference, the proofs of issue 8."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from uwmarl_cli.errors import ConfigError, OptionError
from uwmarl_cli.marl.comms import Survey, backoff_key, backoff_uniform
from uwmarl_cli.marl.engine import BatchResult, run_batch
from uwmarl_cli.marl.options import Comms, to_ms
from uwmarl_cli.marl.params import RunSpec

from .reference import Timing, reference_run, splitmix_uniform
from .strategies import grid_runs

SURVEY = Survey(cell_width_m=2.0, cell_height_m=1.5, speed_m_s=0.5, sample_s=6.0)


def _timing(comms: Comms) -> Timing:
    move = tuple(int(v) for v in SURVEY.move_ms())
    return Timing(
        comms.mode,
        comms.period_steps(SURVEY.slot_s),
        (move[0], move[1], move[2], move[3]),
        to_ms(SURVEY.sample_s),
        to_ms(comms.surfacing_s),
        to_ms(comms.slot_s),
        comms.backoff_slots,
    )


def _learned(result: BatchResult, i: int) -> tuple[object, ...]:
    """Everything a run learned and measured, apart from the clock."""
    assert result.actions is not None and result.curve is not None
    agents = result.runs[i].agents
    return (
        result.q[i].tobytes(),
        result.actions[i, :, :agents].tobytes(),
        result.visits[i].tobytes(),
        result.curve[i].tobytes(),
        result.policy_steps[i],
        result.value_steps[i],
        result.policy_last_change[i],
    )


@st.composite
def _problems(draw: st.DrawFn) -> tuple[np.ndarray, RunSpec, int, Comms]:
    reward, spec, steps = draw(grid_runs(max_agents=5))
    comms = Comms(
        mode=draw(st.sampled_from(["ideal", "underwater", "surface"])),
        surface_every_s=draw(st.sampled_from([None, 25.0, 60.0, 130.0])),
        surfacing_s=draw(st.sampled_from([0.0, 10.0, 7.3])),
        slot_s=draw(st.sampled_from([0.5, 1.0, 3.7])),
        backoff_slots=draw(st.integers(1, 8)),
    )
    return reward, spec, steps, comms


@settings(max_examples=40, deadline=None)
@given(_problems())
def test_engine_equals_reference_in_every_comms_mode_clock_included(
    problem: tuple[np.ndarray, RunSpec, int, Comms],
) -> None:
    reward, spec, steps, comms = problem
    result = run_batch(
        {"raw": reward},
        [spec],
        steps,
        window=10,
        value_tol=1e-3,
        record_curve=True,
        record_actions=True,
        comms=comms,
        survey=SURVEY,
    )
    ref = reference_run(
        reward,
        list(result.starts[0]),
        steps,
        spec.t_half,
        spec.a_half,
        spec.gamma,
        spec.seed,
        10,
        1e-3,
        timing=_timing(comms),
        decay_per=spec.decay_per,
    )
    assert result.actions is not None and result.curve is not None
    assert np.array_equal(result.q[0], np.array(ref.q))
    assert np.array_equal(result.actions[0, :, : spec.agents], np.array(ref.actions))
    assert np.array_equal(result.visits[0], np.array(ref.visits))
    assert np.array_equal(result.curve[0], np.array(ref.curve))
    assert (result.policy_steps[0], result.value_steps[0], result.policy_last_change[0]) == (
        ref.policy_steps,
        ref.value_steps,
        ref.policy_last_change,
    )
    assert (result.action_steps[0], result.action_last_change[0]) == (
        ref.action_steps,
        ref.action_last_change,
    )
    if result.policy_steps[0] is not None:
        assert result.policy_steps[0] == result.policy_last_change[0]
    clock = result.clock
    assert clock.parts[0, : spec.agents].tolist() == ref.parts
    assert clock.total_ms[0, : spec.agents].tolist() == ref.total
    assert (int(clock.surfacings[0]), int(clock.collisions[0]), int(clock.policy_ms[0])) == (
        ref.surfacings,
        ref.collisions,
        ref.policy_ms,
    )


def _batch(comms: Comms, steps: int = 400) -> BatchResult:
    rng = np.random.default_rng(3)
    raw = rng.random((3, 4))
    raw[2, 0] = np.nan
    runs = [
        RunSpec(agents=k, t_half=th, a_half=ah, seed=seed, reward="raw")
        for k, th, ah, seed in [(1, 50, 50, 1), (2, 20, 200, 2), (5, 200, 50, 3), (8, 100, 100, 4)]
    ]
    return run_batch(
        {"raw": raw},
        runs,
        steps,
        window=30,
        record_curve=True,
        record_actions=True,
        comms=comms,
        survey=SURVEY,
    )


def test_ideal_is_the_engine_without_comms_bit_for_bit() -> None:
    plain = _batch(Comms())
    rng = np.random.default_rng(3)
    raw = rng.random((3, 4))
    raw[2, 0] = np.nan
    default = run_batch(
        {"raw": raw}, list(plain.runs), 400, window=30, record_curve=True, record_actions=True
    )
    assert [_learned(plain, i) for i in range(4)] == [_learned(default, i) for i in range(4)]


def test_underwater_surfacing_every_cell_equals_ideal_exactly() -> None:
    ideal = _batch(Comms("ideal"))
    one_slot = _batch(Comms("underwater", surface_every_s=SURVEY.slot_s))
    default = _batch(Comms("underwater"))
    for i in range(4):
        assert _learned(one_slot, i) == _learned(ideal, i) == _learned(default, i)
    assert one_slot.clock.period == 1
    assert list(one_slot.clock.surfacings) == [0, 400, 400, 400]  # one vehicle has nobody to meet


def test_underwater_with_longer_intervals_learns_differently_and_surfaces_less() -> None:
    ideal = _batch(Comms("ideal"))
    sparse = _batch(Comms("underwater", surface_every_s=10 * SURVEY.slot_s))
    assert sparse.clock.period == 10
    # Alone, a local table is the shared table; the team's policy is judged only at surfacings.
    assert _learned(sparse, 0)[:4] == _learned(ideal, 0)[:4]
    ideal_steps, sparse_steps = ideal.policy_steps[0], sparse.policy_steps[0]
    assert ideal_steps is not None and sparse_steps == 10 * math.ceil(ideal_steps / 10)
    assert all(_learned(sparse, i) != _learned(ideal, i) for i in (1, 2, 3))
    assert list(sparse.clock.surfacings) == [0, 40, 40, 40]


def test_one_surface_vehicle_learns_as_ideal_and_pays_two_slots_or_more_per_cell() -> None:
    ideal = _batch(Comms("ideal"))
    surface = _batch(Comms("surface"))
    assert _learned(surface, 0) == _learned(ideal, 0)
    channel = int(surface.clock.parts[0, 0, 3])
    assert channel >= 400 * 2 * to_ms(0.5)
    assert surface.clock.collisions[0] == 0


@pytest.mark.parametrize("mode", ["ideal", "underwater", "surface"])
def test_time_accounting_adds_up_exactly_per_vehicle(mode: str) -> None:
    comms = Comms(mode, surface_every_s=3 * SURVEY.slot_s, surfacing_s=9.7, slot_s=0.7)
    result = _batch(comms)
    clock = result.clock
    for i, spec in enumerate(result.runs):
        parts = clock.parts[i, : spec.agents]
        assert np.array_equal(parts.sum(axis=1), clock.total_ms[i, : spec.agents])
        assert (parts[:, 1] == 400 * to_ms(SURVEY.sample_s)).all()
        assert (parts[:, 2] == clock.surfacings[i] * to_ms(9.7)).all()
        assert result.actions is not None
        acts = result.actions[i, :, : spec.agents]
        # Moving time is never more than every action moving, and is zero only if nobody moved.
        most = SURVEY.move_ms()[acts.astype(np.int64)].sum(axis=0)
        assert (parts[:, 0] <= most).all() and (parts[:, 0] > 0).all()
        assert (clock.total_ms[i, spec.agents :] == 0).all()
    if mode == "ideal":
        assert (clock.parts[:, :, 2:] == 0).all()


def test_collisions_and_backoff_are_deterministic_under_a_seed() -> None:
    comms = Comms("surface", backoff_slots=3)
    first, again = _batch(comms, steps=300), _batch(comms, steps=300)
    assert np.array_equal(first.clock.collisions, again.clock.collisions)
    assert np.array_equal(first.clock.total_ms, again.clock.total_ms)
    assert np.array_equal(first.q, again.q)
    assert first.clock.collisions[3] > 0  # eight vehicles on one channel do collide
    other_seed = run_batch(
        {"raw": np.random.default_rng(3).random((3, 4))},
        [RunSpec(agents=8, t_half=100, a_half=100, seed=s, reward="raw") for s in (4, 5)],
        300,
        comms=comms,
        survey=SURVEY,
    )
    assert other_seed.clock.collisions[0] != other_seed.clock.collisions[1]


def test_more_backoff_slots_spread_retries_and_cost_channel_time() -> None:
    tight = _batch(Comms("surface", backoff_slots=1), steps=200)
    wide = _batch(Comms("surface", backoff_slots=16), steps=200)
    # With a one-slot first window every collided pair retries together and collides again.
    assert tight.clock.collisions[3] > wide.clock.collisions[3]


def test_backoff_stream_matches_the_plain_splitmix_and_is_uniform() -> None:
    key = backoff_key(12)
    draws = [backoff_uniform(key, np.uint64(n)) for n in range(2000)]
    assert draws[:50] == [splitmix_uniform(int(key), n) for n in range(50)]
    assert min(draws) >= 0.0 and max(draws) < 1.0
    assert abs(float(np.mean(draws)) - 0.5) < 0.03
    assert backoff_key(12) != backoff_key(13)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"mode": "radio"}, "comms = 'radio': expected one of ideal, surface, underwater"),
        ({"surface_every_s": 0.0}, "surface_every_s = 0.0: need a number of seconds > 0 and at most a year"),
        (
            {"surface_every_s": 1e300},
            "surface_every_s = 1e+300: need a number of seconds > 0 and at most a year",
        ),
        ({"surfacing_s": -1.0}, "surfacing_s = -1.0: need seconds >= 0 and at most a year"),
        ({"surfacing_s": math.inf}, "surfacing_s = inf: need seconds >= 0 and at most a year"),
        ({"slot_s": 0.0}, "slot_s = 0.0: need a radio slot of at least 0.001 s and at most a year"),
        ({"slot_s": -math.inf}, "slot_s = -inf: need a radio slot of at least 0.001 s and at most a year"),
        ({"slot_s": math.nan}, "slot_s = nan: need a radio slot of at least 0.001 s and at most a year"),
        ({"backoff_slots": 0}, "backoff_slots = 0: need at least 1"),
    ],
)
def test_bad_comms_settings_name_the_field(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(OptionError, match=f"^{re.escape(message)}$"):
        Comms(**kwargs)  # type: ignore[arg-type]


def test_interval_rounds_down_to_whole_survey_slots() -> None:
    slot = SURVEY.slot_s  # 6 s sampling + 2 m at 0.5 m/s
    assert slot == 10.0
    assert Comms("underwater").period_steps(slot) == 1
    assert Comms("underwater", surface_every_s=30.0).period_steps(slot) == 3
    assert Comms("underwater", surface_every_s=29.9).period_steps(slot) == 2
    assert Comms("underwater", surface_every_s=3.0).period_steps(slot) == 1


@pytest.mark.parametrize(
    "comms", [Comms(), Comms("underwater", surface_every_s=3 * SURVEY.slot_s), Comms("surface")]
)
def test_snapshot_is_the_team_table_after_that_many_steps_of_the_same_run(comms: Comms) -> None:
    reward = np.random.default_rng(8).random((3, 4))
    runs = [
        RunSpec(agents=k, t_half=30, a_half=30, seed=s, reward="raw") for k, s in ((1, 0), (3, 1), (4, 2))
    ]
    whole = run_batch({"raw": reward}, runs, 200, comms=comms, survey=SURVEY, snapshot_at=200)
    assert whole.snapshot_q is not None and np.array_equal(whole.snapshot_q, whole.q)
    early = run_batch({"raw": reward}, runs, 200, comms=comms, survey=SURVEY, snapshot_at=37)
    assert early.snapshot_q is not None and np.array_equal(early.q, whole.q)
    if comms.mode != "surface":
        # Synchronous modes: a shorter run is the exact prefix of a longer one with the same seed.
        assert np.array_equal(
            early.snapshot_q, run_batch({"raw": reward}, runs, 37, comms=comms, survey=SURVEY).q
        )
    else:
        assert not np.array_equal(early.snapshot_q, whole.q)
    with pytest.raises(ConfigError, match=r"snapshot after 201 steps: need 1 … 200"):
        run_batch({"raw": reward}, runs, 200, snapshot_at=201)
