"""Stages on a Dask LocalCluster against the local path at equal cores, and how the sweep would scale.

Phase 1: 10⁵ runs (4 × 4 grid, 5 agents, tHalf = aHalf = 200), locally as `uwmarl sweep` runs
them today (one batch, numba on every core) and as chunks on a LocalCluster of as many
single-threaded worker processes. Ingest: reading 200 generated tlogs, one file per task, in a
local process pool (`--jobs`) and on the same cluster. JIT compilation and the workers' start-up
are left out (the cluster's is timed apart; the pool starts within its call, as `--jobs` does);
results travel back to the client in both.

On a shared machine wall times swing with the neighbours, so CPU time is measured too: this
process's (the client, and the LocalCluster's scheduler) and the workers'. The scaling model
takes its numbers from those CPU times.
"""

from __future__ import annotations

import functools
import math
import pickle
import resource
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Generic, TypeVar

import numba
import numpy as np

from uwmarl_cli import synth
from uwmarl_cli.cluster import TASK_OVERHEAD_S, Cluster, connect, map_chunks, parse_scheduler, split_chunks
from uwmarl_cli.ingest import IngestOptions, read_file
from uwmarl_cli.marl import RunSpec, run_batch

T = TypeVar("T")
CORES = numba.config.NUMBA_NUM_THREADS
RUNS = 100_000
STEPS = 500
IDLE_S = 5.0
AGENTS = 5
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


def _rewards() -> dict[str, np.ndarray]:
    var = np.random.default_rng(1).gamma(1.0, 0.05, (4, 4))
    var[0, 3], var[1, 3] = 0.6, 0.3
    return {"raw": var, "expanded": 100.0 ** np.sqrt(var)}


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


def run() -> None:
    """Print local and cluster costs of a 10⁵-run sweep and a 200-log read, the overhead, and the scaling model."""
    rewards = _rewards()
    runs = [RunSpec(agents=AGENTS, t_half=200, a_half=200, seed=s) for s in range(RUNS)]
    learn = functools.partial(run_batch, rewards, steps=STEPS)
    run_batch(rewards, runs[:2], 10)  # compile (cached on disk after the first time)

    local = _measure(functools.partial(run_batch, rewards, runs, STEPS, jobs=CORES))
    run_s = local.cpu_s / RUNS
    chunks = split_chunks(runs, CORES, run_s)

    with tempfile.TemporaryDirectory() as tmp:
        logs = _write_logs(Path(tmp))
        size_mb = sum(p.stat().st_size for p in logs) / 1e6
        read = functools.partial(read_file, options=IngestOptions())
        here = _measure(functools.partial(map_chunks, read, logs))
        pool = _measure(functools.partial(map_chunks, read, logs, jobs=CORES))

        start = time.perf_counter()
        with connect(parse_scheduler(f"local:{CORES}"), timeout_s=60.0) as cluster:
            assert cluster is not None
            connect_s = time.perf_counter() - start
            # Each worker loads the kernels and the readers once, as it would for its first chunk.
            map_chunks(learn, [runs[:2]] * (4 * CORES), cluster=cluster)
            map_chunks(read, logs[: 4 * CORES], cluster=cluster)
            remote = _measure(functools.partial(map_chunks, learn, chunks, cluster=cluster), cluster)
            remote_read = _measure(functools.partial(map_chunks, read, logs, cluster=cluster), cluster)
            idle = _measure(functools.partial(time.sleep, IDLE_S), cluster)

    agent_steps = RUNS * STEPS * AGENTS
    print(
        f"sweep, {RUNS:,} runs × {STEPS} steps, {AGENTS} agents, {CORES} cores "
        f"({len(chunks)} chunks of {len(chunks[0]):,} runs):"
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
    print(f"  LocalCluster start-up (not counted): {connect_s:.2f} s")
    files = len(logs)
    print(
        f"ingest read, {files} tlogs ({SURVEYS} dives × {COPIES} copies, {size_mb:.0f} MB), one file per task:"
    )
    _row("in this process, one after another", here, f"{files / here.wall_s:5.1f} files/s")
    _row(f"local pool, --jobs {CORES}", pool, f"{files / pool.wall_s:5.1f} files/s (pool's CPU not seen)")
    _row(f"LocalCluster, {CORES} worker processes", remote_read, f"{files / remote_read.wall_s:5.1f} files/s")
    _overhead(
        remote_read.wall_s / pool.wall_s, remote_read.cpu_s / here.cpu_s, "CPU over the reads in this process"
    )

    # What Dask spends with nothing to do (event loops, heartbeats, monitors), per second of
    # wall time: on a busy machine the wall time, and so this cost, grows with the neighbours.
    client_idle, workers_idle = idle.own_cpu_s / idle.wall_s, idle.workers_cpu_s / idle.wall_s
    print(
        f"Dask at rest: client and scheduler {client_idle:.1%} of a core, "
        f"workers {workers_idle / CORES:.1%} of a core each"
    )
    # Per run: its compute on one core; what a worker adds to send its result (pickling it)
    # and what the client spends to take it in (unpickling), which no number of workers
    # shares; per chunk, the scheduler's task cost, on the client's machine too.
    blob = pickle.dumps(remote.result[0])
    send_s = _measure(functools.partial(pickle.dumps, remote.result[0])).cpu_s / len(chunks[0])
    take_s = _measure(functools.partial(pickle.loads, blob)).cpu_s / len(chunks[0])
    free = 1.0 - workers_idle / CORES  # of each worker's core, what is left for chunks
    print(
        f"scaling model of the sweep: per run {run_s * 1e6:.1f} µs of compute on one core, "
        f"{send_s * 1e6:.1f} µs to send its result ({len(blob) / len(chunks[0]):.0f} bytes), "
        f"{take_s * 1e6:.1f} µs for the client to take it; {TASK_OVERHEAD_S * 1e3:.0f} ms per task"
    )
    print(
        "  T(W) = max(ceil(C/W) × (n × (compute + send) + task) / (1 − worker at rest), "
        "C × (n × take + task) / (1 − client at rest)); C chunks of n runs (split_chunks)"
    )

    def predicted(total: int, workers: int) -> tuple[int, float]:
        count = len(split_chunks(range(total), workers, run_s))
        size = total / count
        worker_s = math.ceil(count / workers) * (size * (run_s + send_s) + TASK_OVERHEAD_S) / free
        client_s = count * (size * take_s + TASK_OVERHEAD_S) / (1.0 - client_idle)
        return count, max(worker_s, client_s)

    alone = predicted(RUNS, CORES)[1] / (run_s * RUNS / CORES) - 1
    print(
        f"  at equal cores on a machine of its own: cluster overhead {alone:+.1%} (against perfect local scaling)"
    )
    for total in (RUNS, 10 * RUNS):
        for workers in WORKERS_MODELLED:
            count, seconds = predicted(total, workers)
            print(
                f"  {total:>9,} runs, {workers:4d} workers: {count:4d} chunks, {seconds:7.2f} s, "
                f"speed-up {total * run_s / seconds:5.1f} ×, efficiency {total * run_s / workers / seconds:4.0%}"
            )


def _row(label: str, cost: Cost[object], rate: str) -> None:
    print(
        f"  {label + ':':40s} {cost.wall_s:6.2f} s wall, CPU {cost.own_cpu_s:6.2f} s here "
        f"+ {cost.workers_cpu_s:6.2f} s workers  {rate}"
    )


def _overhead(wall: float, cpu: float, cpu_what: str = "CPU") -> None:
    print(
        f"  {'cluster overhead at equal cores:':40s} {wall - 1:+6.1%} wall, {cpu - 1:+6.1%} {cpu_what}  (target <= +10 %)"
    )
