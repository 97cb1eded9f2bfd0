"""Stages on a Dask LocalCluster against the local path at equal cores, and how the sweep would scale.

Sweep: `run_sweep` of a study of 10⁵ runs (1, 2 and 5 agents, two half-lives each) on the
bundled Raritan site's grid, locally as `uwmarl sweep` runs it (one batch, numba on every core)
and with a `scheduler`, as chunks on a LocalCluster of as many single-threaded worker processes;
both give the same table, checked. Ingest: the whole stage (`ingest`: reading, merging onto one
timeline, writing samples.parquet and ingest.json) on 200 generated tlogs, in this process, in a
local process pool (`--jobs`) and with one file per task on the same cluster; the cluster's
files are checked byte for byte against the local ones. JIT compilation and the workers'
start-up are left out (the cluster's is timed apart; the pool starts within its call, as
`--jobs` does); results travel back to the client in all of them.

On a shared machine wall times swing with the neighbours, so CPU time is measured too: this
process's (the client, and the LocalCluster's scheduler) and the workers'. The scaling model
takes its numbers from those CPU times.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import pickle
import resource
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar

import numba

from uwmarl_cli import layout, synth
from uwmarl_cli.cluster import (
    TASK_OVERHEAD_S,
    Cluster,
    Scheduler,
    connect,
    map_chunks,
    parse_scheduler,
    split_chunks,
)
from uwmarl_cli.grid import GridOptions, grid_campaign, load_grid
from uwmarl_cli.ingest import IngestOptions, ingest, read_file
from uwmarl_cli.marl import run_batch
from uwmarl_cli.marl.options import SweepOptions
from uwmarl_cli.marl.sweep import planned_runs, rescaled_raw, reward_map, run_sweep
from uwmarl_cli.marl.train import grid_survey

T = TypeVar("T")
CORES = numba.config.NUMBA_NUM_THREADS
#: 32 runs a seed: 3125 seeds are 10⁵ runs.
STUDY = SweepOptions(
    agents=(1, 2, 5), a_half=(100.0, 200.0), t_half=(100.0, 200.0), seeds=3125, steps=500, jobs=CORES
)
IDLE_S = 5.0
SURVEYS = 20  # distinct simulated dives, ...
COPIES = 10  # ... each written this many times: 200 logs
DIVE_S = 120.0
WORKERS_MODELLED = (1, 2, 4, 8, 16, 32, 64, 128)


@dataclass(frozen=True)
class Cost(Generic[T]):
    """What one call took: wall seconds, CPU seconds here and on the workers, and its result."""

    wall_s: float
    own_cpu_s: float
    workers_cpu_s: float
    result: T

    @property
    def cpu_s(self) -> float:
        """CPU seconds in all."""
        return self.own_cpu_s + self.workers_cpu_s


def _cpu_here() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def _measure(func: Callable[[], T], cluster: Cluster | None = None) -> Cost[T]:
    def workers() -> float:
        return sum(cluster.client.run(time.process_time).values()) if cluster is not None else 0.0

    own, theirs, start = _cpu_here(), workers(), time.perf_counter()
    out = func()
    wall = time.perf_counter() - start
    return Cost(wall, _cpu_here() - own, workers() - theirs, out)


def _write_logs(folder: Path) -> list[Path]:
    paths = []
    for seed in range(SURVEYS):
        first = folder / f"s{seed}-0.tlog"
        data = synth.write_benchmark_tlog(first, duration_s=DIVE_S, seed=seed).data
        paths.append(first)
        for copy in range(1, COPIES):
            path = folder / f"s{seed}-{copy}.tlog"
            path.write_bytes(data)
            paths.append(path)
    return paths


def _ingest(
    logs: list[Path], output: Path, jobs: int = 1, scheduler: Scheduler | None = None
) -> dict[str, bytes]:
    """Ingest `logs` into `output` and return the files written, by name."""
    ingest(logs, output, IngestOptions(jobs=jobs, scheduler=scheduler))
    return {p.name: p.read_bytes() for p in sorted(output.iterdir()) if p.is_file()}


def run() -> None:
    """Print local and cluster costs of a 10⁵-run sweep and a 200-log ingest, the overhead, and the scaling model."""
    scheduler = parse_scheduler(f"local:{CORES}")
    with tempfile.TemporaryDirectory() as tmp:
        campaign = Path(tmp) / "raritan"
        ingest([layout.SAMPLE_CAMPAIGN_DIR / "raritan"], campaign)
        grid_campaign(campaign, GridOptions())
        maps = load_grid(campaign)
        runs = planned_runs(STUDY)
        rewards = {kind: reward_map(maps, kind) for kind in ("raw", "expanded")}
        rewards["rescaled"] = rescaled_raw(rewards["raw"], rewards["expanded"])
        learn = functools.partial(run_batch, rewards, steps=STUDY.steps, survey=grid_survey(maps.spec))
        learn(runs[:2])  # compile (cached on disk after the first time)
        local = _measure(functools.partial(run_sweep, maps, STUDY))

        folder = Path(tmp) / "logs"
        folder.mkdir()
        logs = _write_logs(folder)
        size_mb = sum(p.stat().st_size for p in logs) / 1e6
        here = _measure(functools.partial(_ingest, logs, Path(tmp) / "here"))
        pool = _measure(functools.partial(_ingest, logs, Path(tmp) / "pool", jobs=CORES))

        start = time.perf_counter()
        # The stages' own `connect` to this scheduler takes the connection held here.
        with connect(scheduler, timeout_s=60.0) as cluster:
            assert cluster is not None
            connect_s = time.perf_counter() - start
            # Each worker loads the kernels and the readers once, as it would for its first chunk.
            map_chunks(learn, [runs[:2]] * (4 * CORES), cluster=cluster)
            read = functools.partial(read_file, options=IngestOptions())
            map_chunks(read, logs[: 4 * CORES], cluster=cluster)
            on_cluster = dataclasses.replace(STUDY, scheduler=scheduler)
            remote = _measure(functools.partial(run_sweep, maps, on_cluster), cluster)
            remote_ingest = _measure(
                functools.partial(_ingest, logs, Path(tmp) / "cluster", scheduler=scheduler), cluster
            )
            idle = _measure(functools.partial(time.sleep, IDLE_S), cluster)
        sample = learn(runs[:1000])

    assert remote.result.table.equals(local.result.table), (
        "the cluster's sweep table differs from the local one"
    )
    assert remote_ingest.result == here.result == pool.result, "the cluster's ingest wrote other bytes"
    total = len(runs)
    agent_steps = sum(spec.agents for spec in runs) * STUDY.steps
    # Per run: the workers' CPU is its compute on one core and the sending of its result; what
    # a worker spends at rest is left out of it.
    client_idle, workers_idle = idle.own_cpu_s / idle.wall_s, idle.workers_cpu_s / idle.wall_s
    blob = pickle.dumps(sample)
    send_s = _measure(functools.partial(pickle.dumps, sample)).cpu_s / len(sample.runs)
    run_s = (remote.workers_cpu_s - workers_idle * remote.wall_s) / total - send_s
    chunks = split_chunks(runs, CORES, run_s)
    print(
        f"sweep (run_sweep, table and findings included), {total:,} runs × {STUDY.steps} steps, "
        f"1–5 agents, {CORES} cores ({len(chunks)} chunks of {len(chunks[0]):,} runs):"
    )
    _row(
        f"local, one batch, {CORES} numba threads",
        local,
        f"{agent_steps / local.wall_s / 1e6:5.1f} M agent-steps/s",
    )
    _row(
        f"LocalCluster, {CORES} worker processes",
        remote,
        f"{agent_steps / remote.wall_s / 1e6:5.1f} M agent-steps/s",
    )
    _overhead(remote.wall_s / local.wall_s, remote.cpu_s / local.cpu_s)
    print("  same runs table on the cluster as locally: yes")
    print(f"  LocalCluster start-up (not counted): {connect_s:.2f} s")
    files = len(logs)
    print(
        f"ingest (the stage, merge and writes included), {files} tlogs ({SURVEYS} dives × {COPIES} copies, "
        f"{size_mb:.0f} MB), one file per task:"
    )
    _row("in this process, one after another", here, f"{files / here.wall_s:5.1f} files/s")
    _row(f"local pool, --jobs {CORES}", pool, f"{files / pool.wall_s:5.1f} files/s (pool's CPU not seen)")
    _row(
        f"LocalCluster, {CORES} worker processes",
        remote_ingest,
        f"{files / remote_ingest.wall_s:5.1f} files/s",
    )
    _overhead(
        remote_ingest.wall_s / pool.wall_s,
        remote_ingest.cpu_s / here.cpu_s,
        "CPU over the ingest in this process",
    )
    print("  same samples.parquet, ingest.json and manifest.json on the cluster as locally: yes")

    # What Dask spends with nothing to do (event loops, heartbeats, monitors), per second of
    # wall time: on a busy machine the wall time, and so this cost, grows with the neighbours.
    print(
        f"Dask at rest: client and scheduler {client_idle:.1%} of a core, "
        f"workers {workers_idle / CORES:.1%} of a core each"
    )
    # What the client does per run, which no number of workers shares: take in its result
    # (unpickling), then tabulate it and judge the findings.
    client_s = (remote.own_cpu_s - client_idle * remote.wall_s) / total
    free = 1.0 - workers_idle / CORES  # of each worker's core, what is left for chunks
    print(
        f"scaling model of the sweep: per run {run_s * 1e6:.1f} µs of compute on one core, "
        f"{send_s * 1e6:.1f} µs to send its result ({len(blob) / len(sample.runs):.0f} bytes), "
        f"{client_s * 1e6:.1f} µs on the client (taking it in, the table, the findings); "
        f"{TASK_OVERHEAD_S * 1e3:.0f} ms per task"
    )
    print(
        "  T(W) = ceil(C/W) × (n × (compute + send) + task) / (1 − worker at rest) "
        "+ C × n × client / (1 − client at rest); C chunks of n runs (split_chunks)"
    )

    def predicted(runs_total: int, workers: int) -> tuple[int, float]:
        count = len(split_chunks(range(runs_total), workers, run_s))
        size = runs_total / count
        worker_s = math.ceil(count / workers) * (size * (run_s + send_s) + TASK_OVERHEAD_S) / free
        return count, worker_s + runs_total * client_s / (1.0 - client_idle)

    # One core does it all in (compute + client) per run; the client's part never divides.
    serial_s = run_s + client_s
    alone = predicted(total, CORES)[1] / (total * (run_s / CORES + client_s)) - 1
    print(
        f"  at equal cores on a machine of its own: cluster overhead {alone:+.1%} "
        "(against perfect local scaling of the compute)"
    )
    for runs_total in (total, 10 * total):
        for workers in WORKERS_MODELLED:
            count, seconds = predicted(runs_total, workers)
            print(
                f"  {runs_total:>9,} runs, {workers:4d} workers: {count:4d} chunks, {seconds:7.2f} s, "
                f"speed-up {runs_total * serial_s / seconds:5.1f} × over one core, "
                f"efficiency {runs_total * serial_s / workers / seconds:4.0%}"
            )


def _row(label: str, cost: Cost[Any], rate: str) -> None:
    print(
        f"  {label + ':':40s} {cost.wall_s:6.2f} s wall, CPU {cost.own_cpu_s:6.2f} s here "
        f"+ {cost.workers_cpu_s:6.2f} s workers  {rate}"
    )


def _overhead(wall: float, cpu: float, cpu_what: str = "CPU") -> None:
    print(
        f"  {'cluster overhead at equal cores:':40s} {wall - 1:+6.1%} wall, {cpu - 1:+6.1%} {cpu_what}  (target <= +10 %)"
    )
