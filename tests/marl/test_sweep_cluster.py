"""`uwmarl sweep --scheduler`: chunks of runs on a Dask cluster write what the local sweep writes."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pytest

from uwmarl_cli.errors import ConfigError
from uwmarl_cli.marl.comms import Comms, Survey
from uwmarl_cli.marl.engine import BatchResult, concat_batches, run_batch
from uwmarl_cli.marl.params import RunSpec


def _rewards() -> dict[str, np.ndarray]:
    var = np.random.default_rng(3).gamma(1.0, 0.05, (4, 5))
    var[1, 4] = 0.5
    return {"raw": var, "expanded": 100.0 ** np.sqrt(var)}


def _assert_same(got: Any, expected: Any, what: str) -> None:
    """Equal arrays bit for bit (dtype and shape too), equal records field by field, else equal values."""
    if isinstance(expected, np.ndarray):
        assert isinstance(got, np.ndarray), what
        assert (got.dtype, got.shape) == (expected.dtype, expected.shape), what
        assert got.tobytes() == expected.tobytes(), what
    elif dataclasses.is_dataclass(expected) and not isinstance(expected, type):
        for field in dataclasses.fields(expected):
            _assert_same(getattr(got, field.name), getattr(expected, field.name), f"{what}.{field.name}")
    else:
        assert got == expected, what


@pytest.mark.parametrize("comms", [Comms("ideal"), Comms("underwater", 12.0), Comms("surface")])
def test_joined_chunks_equal_one_batch_of_all_runs_field_by_field(comms: Comms) -> None:
    agents = [1, 1, 3, 2, 5, 1, 4, 2, 1]
    runs = [
        RunSpec(agents=k, t_half=80, a_half=120, seed=s, reward=("raw", "expanded")[s % 2])
        for s, k in enumerate(agents)
    ]
    kwargs: dict[str, Any] = {
        "record_curve": True,
        "record_actions": True,
        "snapshot_at": 150,
        "comms": comms,
        "survey": Survey(2.0, 0.5),
    }
    whole = run_batch(_rewards(), runs, 300, **kwargs)
    # Chunks one, five and four agents wide: each pads less than the whole batch does.
    parts = [run_batch(_rewards(), runs[lo:hi], 300, **kwargs) for lo, hi in ((0, 2), (2, 5), (5, 9))]
    assert {p.clock.total_ms.shape[1] for p in parts} == {1, 5, 4}
    joined = concat_batches(parts)
    for field in dataclasses.fields(BatchResult):
        _assert_same(getattr(joined, field.name), getattr(whole, field.name), field.name)
    assert joined.actions is not None and (joined.actions[:2, :, 1:] == -1).all()
    if comms.mode == "underwater":
        assert joined.clock.surfacings[2:5].sum() > 0  # the chunk's own surfacings, carried over


def test_joining_nothing_or_chunks_of_different_batches_is_an_error() -> None:
    runs = [RunSpec(agents=2, t_half=80, a_half=80, seed=s) for s in range(2)]
    with pytest.raises(ConfigError, match=r"^no batches to join$"):
        concat_batches([])
    short, long = run_batch(_rewards(), runs, 100), run_batch(_rewards(), runs, 120)
    with pytest.raises(ConfigError) as raised:
        concat_batches([short, long])
    assert str(raised.value) == "batches to join differ in steps, window, comms or what they recorded"
