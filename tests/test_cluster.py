"""Stages' work on a Dask cluster gives what the local path gives, also when a worker dies."""

from __future__ import annotations

import dataclasses
import functools
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import dask
import numpy as np
import pandas as pd
import pytest
from common import START_TIMEOUT_S

from uwmarl_cli import __version__, synth
from uwmarl_cli.cluster import (
    Cluster,
    ClusterError,
    Scheduler,
    connect,
    map_chunks,
    parse_scheduler,
    split_chunks,
)
from uwmarl_cli.errors import ConfigError, InputError
from uwmarl_cli.ingest import FileResult, IngestOptions, read_file
from uwmarl_cli.marl import BatchResult, RunSpec, run_batch

ROOT = Path(__file__).resolve().parent.parent


def _rewards() -> dict[str, np.ndarray]:
    var = np.random.default_rng(7).gamma(1.0, 0.05, (4, 4))
    var[0, 3] = 0.6
    return {"raw": var, "expanded": 100.0 ** np.sqrt(var)}


def _runs(n: int) -> list[RunSpec]:
    # Every agent count in every chunk of five or more, so each chunk pads to the same width.
    return [
        RunSpec(agents=1 + s % 5, t_half=100, a_half=150, seed=s, reward=("raw", "expanded")[s % 2])
        for s in range(n)
    ]


def _learn() -> functools.partial[BatchResult]:
    return functools.partial(run_batch, _rewards(), steps=400, record_curve=True)


def _assert_batches_equal(parts: list[BatchResult], whole: BatchResult) -> None:
    """The chunks' results, one after another, are the whole batch's, array for array and bit for bit."""
    for field in dataclasses.fields(BatchResult):
        mine, theirs = [getattr(p, field.name) for p in parts], getattr(whole, field.name)
        if field.name in ("steps", "window"):
            assert set(mine) == {theirs}, field.name
        elif field.name == "clock":
            for clock_field in dataclasses.fields(theirs):
                values = [getattr(c, clock_field.name) for c in mine]
                expected = getattr(theirs, clock_field.name)
                if isinstance(expected, np.ndarray):
                    _assert_same_array(np.concatenate(values), expected, f"clock.{clock_field.name}")
                else:
                    assert set(values) == {expected}, clock_field.name
        elif isinstance(theirs, tuple):
            assert sum(mine, ()) == theirs, field.name
        elif theirs is None:
            assert mine == [None] * len(parts), field.name
        else:
            _assert_same_array(np.concatenate(mine), theirs, field.name)


def _assert_same_array(got: np.ndarray, expected: np.ndarray, what: str) -> None:
    assert got.dtype == expected.dtype, what
    assert got.shape == expected.shape, what
    assert got.tobytes() == expected.tobytes(), what


def test_phase1_chunks_on_two_workers_equal_one_local_batch(local2: Cluster) -> None:
    runs = _runs(300)
    chunks = [runs[lo : lo + 30] for lo in range(0, len(runs), 30)]
    done: list[int] = []
    parts = map_chunks(_learn(), chunks, cluster=local2, progress=done.append)
    _assert_batches_equal(parts, run_batch(_rewards(), runs, 400, record_curve=True))
    assert sorted(done) == list(range(len(chunks)))


def test_the_local_pool_gives_what_the_cluster_gives(local2: Cluster) -> None:
    chunks = [_runs(40)[lo : lo + 10] for lo in range(0, 40, 10)]
    pooled = map_chunks(_learn(), chunks, jobs=2)
    here = map_chunks(_learn(), chunks)
    remote = map_chunks(_learn(), chunks, cluster=local2)
    for results in (pooled, remote):
        for a, b in zip(results, here, strict=True):
            _assert_batches_equal([a], b)


def _write_logs(folder: Path, count: int) -> list[Path]:
    """`count` small generated tlogs, the last damaged the way real telemetry is."""
    folder.mkdir()
    paths = []
    for seed in range(count):
        path = folder / f"dive{seed}.tlog"
        encoded = synth.write_benchmark_tlog(path, duration_s=20.0 + seed, seed=seed)
        if seed == count - 1:
            data, _ = synth.damage_tlog(encoded, np.random.default_rng(seed))
            path.write_bytes(data)
        paths.append(path)
    return paths


def _assert_files_equal(got: FileResult, expected: FileResult) -> None:
    plain = [f.name for f in dataclasses.fields(FileResult) if f.name != "streams"]
    assert [getattr(got, n) for n in plain] == [getattr(expected, n) for n in plain]
    assert len(got.streams) == len(expected.streams)
    for mine, theirs in zip(got.streams, expected.streams, strict=True):
        assert (mine.vehicle, mine.source_file, mine.notes, mine.extra) == (
            theirs.vehicle,
            theirs.source_file,
            theirs.notes,
            theirs.extra,
        )
        for frame in ("positions", "variables", "depths", "energy"):
            pd.testing.assert_frame_equal(getattr(mine, frame), getattr(theirs, frame), check_exact=True)


def test_a_folder_of_tlogs_read_on_two_workers_equals_reading_it_here(
    local2: Cluster, tmp_path: Path
) -> None:
    paths = _write_logs(tmp_path / "logs", 6)
    read = functools.partial(read_file, options=IngestOptions())
    remote = map_chunks(read, paths, cluster=local2)
    here = map_chunks(read, paths)
    assert [r.path for r in remote] == paths
    assert remote[-1].report["bytes_skipped"] > 0  # the damaged log was read as damaged, there too
    for got, expected in zip(remote, here, strict=True):
        _assert_files_equal(got, expected)


def test_a_connect_inside_one_to_the_same_scheduler_is_that_connection(local2: Cluster) -> None:
    with connect(parse_scheduler("local:2")) as inner:  # the fixture's scheduler, parsed again
        assert inner is local2
    assert local2.client.status == "running"  # the inner connect closed nothing


def test_a_worker_killed_mid_map_changes_nothing(local2: Cluster) -> None:
    runs = _runs(240)
    chunks = [runs[lo : lo + 20] for lo in range(0, len(runs), 20)]
    before = local2.client.run(os.getpid)
    done: list[int] = []

    def kill_one_worker_on_first_result(index: int) -> None:
        if not done:
            os.kill(next(iter(before.values())), signal.SIGKILL)
        done.append(index)

    parts = map_chunks(_learn(), chunks, cluster=local2, progress=kill_one_worker_on_first_result)
    _assert_batches_equal(parts, run_batch(_rewards(), runs, 400, record_curve=True))
    assert sorted(done) == list(range(len(chunks)))  # each chunk reported once: nothing lost or twice
    local2.client.wait_for_workers(2, timeout=START_TIMEOUT_S)  # the nanny restarted it
    after = set(local2.client.run(os.getpid).values())
    assert next(iter(before.values())) not in after


def test_a_uwmarl_error_in_a_chunk_is_raised_as_itself(local2: Cluster, tmp_path: Path) -> None:
    notes = tmp_path / "notes.txt"
    notes.write_text("deck notes, not a log\n")
    paths = [*_write_logs(tmp_path / "logs", 2), notes]
    with pytest.raises(InputError, match=r"notes\.txt") as raised:
        map_chunks(functools.partial(read_file, options=IngestOptions()), paths, cluster=local2)
    assert raised.value.path == notes


def test_a_chunk_that_kills_every_worker_it_runs_on_is_a_one_line_error() -> None:
    # The scheduler gives up on a chunk after `allowed-failures` deaths: none allowed here.
    with (
        dask.config.set({"distributed.scheduler.allowed-failures": 0}),
        connect(parse_scheduler("local:1"), timeout_s=START_TIMEOUT_S) as cluster,
        pytest.raises(ClusterError) as raised,
    ):
        map_chunks(os._exit, [1], cluster=cluster)  # the worker's process ends, as if out of memory
    message = str(raised.value)
    assert "\n" not in message
    assert message.startswith("chunk 1 of 1: 1 worker(s) died running it (the last: tcp://127.0.0.1:")
    assert message.endswith("); out of memory? see that worker's log")


def test_scheduler_texts_parse_to_an_address_or_a_local_cluster() -> None:
    assert parse_scheduler(None) is None
    assert parse_scheduler("") is None
    assert parse_scheduler("tcp://10.0.0.5:8786") == Scheduler(
        "tcp://10.0.0.5:8786", "`scheduler`", "tcp://10.0.0.5:8786"
    )
    assert parse_scheduler("tcp://lab-ws3.local:8786", "campaign.toml").address == "tcp://lab-ws3.local:8786"
    assert parse_scheduler("local:3") == Scheduler("local:3", "`scheduler`", local_workers=3)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "10.0.0.5:8786",
            "`scheduler` '10.0.0.5:8786': give tcp://HOST:PORT (a running `dask scheduler`) or local:N",
        ),
        ("tcp://10.0.0.5:99999", "`scheduler` 'tcp://10.0.0.5:99999': give tcp://HOST:PORT"),
        ("tcp://10.0.0.5", "`scheduler` 'tcp://10.0.0.5': give tcp://HOST:PORT"),
        ("local:0", "`scheduler` 'local:0': local:N needs N >= 1 worker processes"),
        ("local:two", "`scheduler` 'local:two': local:N needs N >= 1 worker processes"),
    ],
)
def test_a_bad_scheduler_text_is_a_one_line_error(text: str, message: str) -> None:
    with pytest.raises(ConfigError) as raised:
        parse_scheduler(text)
    assert str(raised.value).startswith(message)


def test_without_the_dask_extra_a_scheduler_says_how_to_install_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # how Python marks a module as not importable
    with pytest.raises(ConfigError) as raised:
        parse_scheduler("local:2", "campaign.toml [campaign] scheduler")
    assert str(raised.value) == (
        "campaign.toml [campaign] scheduler local:2: needs Dask; install the extra: pip install 'uwmarl[dask]'"
    )


def test_chunks_are_contiguous_and_long_enough_to_hide_the_task_overhead() -> None:
    items = list(range(10_000))
    chunks = split_chunks(items, cores=4, item_s=1e-3)
    assert [i for c in chunks for i in c] == items
    assert len(chunks) == 16  # four per core
    assert max(map(len, chunks)) - min(map(len, chunks)) <= 1
    many = list(range(1_000_000))
    tiny = split_chunks(many, cores=64, item_s=1e-6)  # 1 µs items: 256 chunks would be 4 ms each
    assert [i for c in tiny for i in c] == many
    assert {len(c) for c in tiny} == {100_000}  # 0.1 s each: the 1 ms overhead is 1 % of a chunk
    assert split_chunks(items[:3], cores=8, item_s=10.0) == [[0], [1], [2]]
    assert split_chunks([], cores=2, item_s=1.0) == []


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _Processes:
    """`dask scheduler` and `dask worker` processes on the loopback, ended with the test."""

    def __init__(self) -> None:
        self.port = _free_port()
        self.address = f"tcp://127.0.0.1:{self.port}"
        self.started: list[subprocess.Popen[bytes]] = []
        # `python -m` puts its working folder first on the path: a checkout's own build metadata
        # (uwmarl.egg-info) there would hide the environment the test gives the worker.
        self.cwd = tempfile.mkdtemp(prefix="uwmarl-dask-")

    def _start(self, args: list[str], pythonpath: str) -> None:
        env = {**os.environ, "PYTHONPATH": pythonpath}
        self.started.append(
            subprocess.Popen(
                [sys.executable, "-m", "dask", *args],
                env=env,
                cwd=self.cwd,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
        )

    def scheduler(self) -> None:
        """Start the scheduler and return once it listens."""
        self._start(
            ["scheduler", "--host", "127.0.0.1", "--port", str(self.port), "--no-dashboard"], str(ROOT)
        )
        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=1.0).close()
                return
            except OSError:
                if time.monotonic() > deadline or self.started[-1].poll() is not None:
                    raise
                time.sleep(0.1)

    def worker(self, name: str, pythonpath: str = str(ROOT)) -> None:
        self._start(
            [
                "worker",
                self.address,
                "--name",
                name,
                "--nthreads",
                "1",
                "--host",
                "127.0.0.1",
                "--no-dashboard",
            ],
            pythonpath,
        )

    def end(self) -> None:
        for process in self.started:
            os.killpg(process.pid, signal.SIGTERM)
        for process in self.started:
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
        shutil.rmtree(self.cwd, ignore_errors=True)


@pytest.fixture
def processes() -> Iterator[_Processes]:
    started = _Processes()
    try:
        yield started
    finally:
        started.end()


def test_a_separate_scheduler_and_worker_reached_by_address_give_the_local_result(
    processes: _Processes,
) -> None:
    processes.scheduler()
    processes.worker("lab-1")
    runs = _runs(60)
    chunks = [runs[:25], runs[25:]]
    with connect(parse_scheduler(processes.address), timeout_s=START_TIMEOUT_S) as cluster:
        assert cluster is not None
        assert (cluster.address, cluster.cores) == (processes.address, 1)
        parts = map_chunks(_learn(), chunks, cluster=cluster)
    _assert_batches_equal(parts, run_batch(_rewards(), runs, 400, record_curve=True))


def test_a_worker_with_another_uwmarl_is_named_before_any_work(processes: _Processes, tmp_path: Path) -> None:
    # The worker's environment has uwmarl 9.9.9 installed ahead of this one: the metadata an
    # install of that version writes, found first on its path.
    other = tmp_path / "site"
    (other / "uwmarl-9.9.9.dist-info").mkdir(parents=True)
    (other / "uwmarl-9.9.9.dist-info" / "METADATA").write_text(
        "Metadata-Version: 2.1\nName: uwmarl\nVersion: 9.9.9\n"
    )
    processes.scheduler()
    processes.worker("old-ws", pythonpath=os.pathsep.join([str(other), str(ROOT)]))
    with (
        pytest.raises(ClusterError) as raised,
        connect(parse_scheduler(processes.address), timeout_s=START_TIMEOUT_S),
    ):
        pytest.fail("connected to a cluster with another uwmarl")
    message = str(raised.value)
    assert "\n" not in message
    assert message.startswith(
        f"`scheduler` {processes.address}: every worker must run uwmarl {__version__} like this one"
    )
    assert "old-ws (tcp://127.0.0.1:" in message
    assert message.endswith("has 9.9.9")


def test_a_scheduler_without_workers_is_a_one_line_error(processes: _Processes) -> None:
    processes.scheduler()
    with pytest.raises(ClusterError) as raised, connect(parse_scheduler(processes.address), timeout_s=1.0):
        pytest.fail("connected to a cluster without workers")
    assert str(raised.value) == (
        f"`scheduler` {processes.address}: the scheduler has no worker after 1 s; "
        f"start one with `dask worker {processes.address}` on each machine"
    )


def test_an_unreachable_scheduler_is_a_one_line_error() -> None:
    address = f"tcp://127.0.0.1:{_free_port()}"  # nothing listens there
    with pytest.raises(ClusterError) as raised, connect(parse_scheduler(address), timeout_s=1.0):
        pytest.fail("connected to nothing")
    message = str(raised.value)
    assert "\n" not in message
    assert message.startswith(f"`scheduler` {address}: no Dask scheduler answered within 1 s (")
