"""`uwmarl sweep --scheduler`: chunks of runs on a Dask cluster write what the local sweep writes."""

from __future__ import annotations

import dataclasses
import os
import shutil
import signal
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from common import START_TIMEOUT_S
from typer.testing import CliRunner

from uwmarl_cli import layout
from uwmarl_cli.cli import app
from uwmarl_cli.cluster import Cluster, parse_scheduler, split_chunks
from uwmarl_cli.errors import ConfigError
from uwmarl_cli.grid import GridOptions, grid_campaign
from uwmarl_cli.ingest import ingest
from uwmarl_cli.marl.comms import Survey
from uwmarl_cli.marl.engine import BatchResult, concat_batches, run_batch
from uwmarl_cli.marl.options import Comms, SweepOptions
from uwmarl_cli.marl.params import RunSpec
from uwmarl_cli.marl.sweep import AGENT_STEP_S, planned_runs, sweep

#: A sweep of several chunks on two workers, with the underwater comms study; a few seconds of work.
CONFIG = SweepOptions(
    agents=(1, 3),
    a_half=(100.0, 200.0),
    t_half=(100.0, 200.0),
    seeds=12,
    steps=8000,
    comms="underwater",
    surface_every=(60.0,),
    jobs=1,
)
OPTIONS = [
    *("--agents", "1,3", "--a-half", "100,200", "--t-half", "100,200", "--seeds", "12", "--steps", "8000"),
    *("--comms", "underwater", "--surface-every", "60", "--jobs", "1"),
]


@pytest.fixture(scope="module")
def gridded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The bundled Raritan site, ingested and gridded once per module."""
    campaign = tmp_path_factory.mktemp("raritan") / "campaign"
    ingest([layout.SAMPLE_CAMPAIGN_DIR / "raritan"], campaign)
    grid_campaign(campaign, GridOptions())
    return campaign


@pytest.fixture
def campaign(gridded: Path, tmp_path: Path) -> Path:
    """A fresh copy of the gridded campaign for one test."""
    return Path(shutil.copytree(gridded, tmp_path / "campaign"))


def _written(folder: Path) -> dict[str, bytes]:
    """Every file of `folder`, by name."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def local_sweep(gridded: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    """What the sweep writes without a cluster, at the path every test's campaign copy has."""
    campaign = tmp_path_factory.mktemp("local") / "campaign"
    shutil.copytree(gridded, campaign)
    assert CliRunner().invoke(app, ["sweep", str(campaign), *OPTIONS]).exit_code == 0
    return _written(campaign / layout.SWEEP_DIR)


def test_the_sweep_cuts_its_runs_into_several_chunks_of_mixed_widths() -> None:
    runs = planned_runs(CONFIG)
    run_s = AGENT_STEP_S * CONFIG.steps * sum(spec.agents for spec in runs) / len(runs)
    widths = [max(spec.agents for spec in chunk) for chunk in split_chunks(runs, 2, run_s)]
    assert widths == [1, 3, 3, 3, 3, 5]  # one-agent runs first, the paper's five agents last


@pytest.mark.slow
def test_a_sweep_on_two_workers_writes_the_bytes_of_the_local_sweep(
    campaign: Path, local_sweep: dict[str, bytes]
) -> None:
    expected = local_sweep
    result = CliRunner().invoke(app, ["sweep", str(campaign), *OPTIONS, "--scheduler", "local:2"])
    assert result.exit_code == 0, result.output
    got = _written(campaign / layout.SWEEP_DIR)
    assert {"comms_runs.parquet", "manifest.json", "runs.parquet", "visits.npy"} <= set(got)
    assert list(got) == list(expected)
    assert [name for name in got if got[name] != expected[name]] == []


@pytest.mark.slow
def test_a_worker_killed_mid_sweep_changes_no_byte(
    campaign: Path, local2: Cluster, local_sweep: dict[str, bytes]
) -> None:
    expected = local_sweep
    victim = next(iter(local2.client.run(os.getpid).values()))
    finished: list[int] = []

    def kill_a_worker_when_the_first_chunk_is_in(runs: int) -> None:
        if not finished:
            os.kill(victim, signal.SIGKILL)
        finished.append(runs)

    # The scheduler of `local2`, whose open connection the sweep's own `connect` takes.
    on_local2 = dataclasses.replace(CONFIG, scheduler=parse_scheduler("local:2"))
    sweep(campaign, on_local2, progress=kill_a_worker_when_the_first_chunk_is_in)
    assert len(finished) >= 3  # chunks still came in after the kill
    assert sum(finished) == len(planned_runs(CONFIG))  # none lost, none counted twice
    local2.client.wait_for_workers(2, timeout=START_TIMEOUT_S)  # the nanny started another
    assert victim not in set(local2.client.run(os.getpid).values())
    got = _written(campaign / layout.SWEEP_DIR)
    assert list(got) == list(expected)
    assert [name for name in got if got[name] != expected[name]] == []


def test_an_unreachable_scheduler_is_a_one_line_error_before_any_work(campaign: Path) -> None:
    result = CliRunner().invoke(app, ["sweep", str(campaign), *OPTIONS, "--scheduler", "tcp://127.0.0.1:1"])
    assert result.exit_code == 1
    assert result.stderr.startswith(
        "error: --scheduler tcp://127.0.0.1:1: no Dask scheduler answered within 5 s ("
    )
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert not (campaign / layout.SWEEP_DIR).exists()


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
        RunSpec(agents=k, t_half=80, a_half=120, seed=s, reward=("raw", "expanded")[s % 2], gamma=0.9)
        for s, k in enumerate(agents)
    ]
    # A far-sighted run in the last chunk alone: the others' policy values must not depend on it.
    runs[-1] = dataclasses.replace(runs[-1], gamma=0.99)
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
