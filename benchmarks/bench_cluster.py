"""Stages on a Dask LocalCluster against the local path at equal cores, and how the sweep would scale.

Phase 1: 10⁵ runs (4 × 4 grid, 5 agents, tHalf = aHalf = 200), locally as `uwmarl sweep` runs
them today (one batch, numba on every core) and as chunks on a LocalCluster of as many
single-threaded worker processes. Ingest: reading 200 generated tlogs, one file per task,
in a local process pool (`--jobs`) and on the same cluster. JIT compilation and the workers'
start-up are left out (the cluster's is timed apart; the pool starts within its call, as
`--jobs` does); results travel back to the client in both.
"""

from __future__ import annotations

import functools
import math
import pickle
import resource
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numba
import numpy as np

from uwmarl_cli import synth
from uwmarl_cli.cluster import TASK_OVERHEAD_S, Cluster, connect, map_chunks, parse_scheduler, split_chunks
from uwmarl_cli.ingest import IngestOptions, read_file
from uwmarl_cli.marl import RunSpec, run_batch

CORES = numba.config.NUMBA_NUM_THREADS
RUNS = 100_000
STEPS = 200
AGENTS = 5
SURVEYS = 20  # distinct simulated dives ...
COPIES = 10  # ... each written this many times: 200 logs
DIVE_S = 120.0
T = TypeVar("T")
WORKERS_MODELLED = (1, 2, 4, 8, 16, 32, 64, 128)


def _rewards() -> dict[str, np.ndarray]:
    var = np.random.default_rng(1).gamma(1.0, 0.05, (4, 4))
    var[0, 3], var[1, 3] = 0.6, 0.3
    return {"raw": var, "expanded": 100.0 ** np.sqrt(var)}


def _costs(func: Callable[[], T], cluster: Cluster | None = None) -> tuple[float, float, T]:
    """Wall and CPU seconds of `func` (this process, its ended children, the cluster's workers), and its result.

    On a shared machine the wall time swings with the neighbours; the CPU time is the steadier figure.
    """

    def cpu() -> float:
        own = resource.getrusage(resource.RUSAGE_SELF)
        ended = resource.getrusage(resource.RUSAGE_CHILDREN)
        workers = sum(cluster.client.run(time.process_time).values()) if cluster is not None else 0.0
        return own.ru_utime + own.ru_stime + ended.ru_utime + ended.ru_stime + workers

    before, start = cpu(), time.perf_counter()
    out = func()
    wall = time.perf_counter() - start
    return wall, cpu() - before, out


def _write_logs(folder: Path) -> list[Path]:
    paths = []
    for seed in range(SURVEYS):
        data = synth.write_benchmark_tlog(folder / f"s{seed}-0.tlog", duration_s=DIVE_S, seed=seed).data
        paths.append(folder / f"s{seed}-0.tlog")
        for copy in range(1, COPIES):
            path = folder / f"s{seed}-{copy}.tlog"
            path.write_bytes(data)
            paths.append(path)
    return paths


def run() -> None:
    """Print local and cluster times for a 10⁵-run sweep and a 200-log read, the overhead, and the scaling model."""
    rewards = _rewards()
    runs = [RunSpec(agents=AGENTS, t_half=200, a_half=200, seed=s) for s in range(RUNS)]
    learn = functools.partial(run_batch, rewards, steps=STEPS)
    run_batch(rewards, runs[:2], 10)  # compile (cached on disk after the first time)

    local_s, local_cpu, _ = _costs(functools.partial(run_batch, rewards, runs, STEPS, jobs=CORES))
    chunks = split_chunks(runs, CORES, local_cpu / RUNS)

    with tempfile.TemporaryDirectory() as tmp:
        logs = _write_logs(Path(tmp))
        size_mb = sum(p.stat().st_size for p in logs) / 1e6
        read = functools.partial(read_file, options=IngestOptions())
        pool_s, pool_cpu, _ = _costs(functools.partial(map_chunks, read, logs, jobs=CORES))

        start = time.perf_counter()
        with connect(parse_scheduler(f"local:{CORES}"), timeout_s=60.0) as cluster:
            assert cluster is not None
            connect_s = time.perf_counter() - start
            # Each worker loads the kernels and the readers once, as it would for its first chunk.
            map_chunks(learn, [runs[:2]] * (4 * CORES), cluster=cluster)
            map_chunks(read, logs[: 4 * CORES], cluster=cluster)
            cluster_s, cluster_cpu, parts = _costs(
                functools.partial(map_chunks, learn, chunks, cluster=cluster), cluster
            )
            cluster_read_s, cluster_read_cpu, _ = _costs(
                functools.partial(map_chunks, read, logs, cluster=cluster), cluster
            )
    blob = pickle.dumps(parts[0])
    start = time.perf_counter()
    pickle.loads(blob)
    receive_s = time.perf_counter() - start

    agent_steps = RUNS * STEPS * AGENTS
    print(
        f"sweep, {RUNS:,} runs × {STEPS} steps, {AGENTS} agents, {CORES} cores "
        f"({len(chunks)} chunks of {len(chunks[0]):,} runs):"
    )
    _row(
        f"local, one batch, {CORES} numba threads",
        local_s,
        local_cpu,
        f"{agent_steps / local_s / 1e6:5.1f} M agent-steps/s",
    )
    _row(
        f"LocalCluster, {CORES} worker processes",
        cluster_s,
        cluster_cpu,
        f"{agent_steps / cluster_s / 1e6:5.1f} M agent-steps/s",
    )
    _overhead(cluster_s / local_s, cluster_cpu / local_cpu)
    print(f"  LocalCluster start-up (not counted): {connect_s:.2f} s")
    files = len(logs)
    print(
        f"ingest read, {files} tlogs ({SURVEYS} dives × {COPIES} copies, {size_mb:.0f} MB), one file per task:"
    )
    _row(f"local pool, --jobs {CORES}", pool_s, pool_cpu, f"{files / pool_s:5.1f} files/s")
    _row(
        f"LocalCluster, {CORES} worker processes",
        cluster_read_s,
        cluster_read_cpu,
        f"{files / cluster_read_s:5.1f} files/s",
    )
    _overhead(cluster_read_s / pool_s, cluster_read_cpu / pool_cpu)

    # From CPU time, steadier than wall time on a shared machine: what one run costs on one
    # core, and what the cluster adds per chunk (scheduling, moving arguments and results).
    run_s = local_cpu / RUNS
    per_chunk = (cluster_cpu - local_cpu) / len(chunks)
    print(
        f"scaling model of the sweep: {run_s * 1e6:.1f} µs per run on one core; {per_chunk * 1e3:.1f} ms per chunk "
        f"added by the cluster (the scheduler's own ≈ {TASK_OVERHEAD_S * 1e3:.0f} ms); {receive_s * 1e3:.1f} ms "
        "for the client to take in one chunk's result"
    )
    print(
        "  T(W) = max(ceil(C/W) × (runs per chunk × run + chunk overhead), C × receive); C = len(split_chunks(runs, W))"
    )
    for total in (RUNS, 10 * RUNS):
        for workers in WORKERS_MODELLED:
            count = len(split_chunks(range(total), workers, run_s))
            receive = receive_s * total / RUNS / count * len(chunks)
            predicted = max(math.ceil(count / workers) * (total / count * run_s + per_chunk), count * receive)
            ideal = total * run_s / workers
            print(
                f"  {total:>9,} runs, {workers:4d} workers: {count:4d} chunks, {predicted:7.2f} s, "
                f"speed-up {total * run_s / predicted:5.1f} ×, efficiency {ideal / predicted:4.0%}"
            )


def _row(label: str, wall_s: float, cpu_s: float, rate: str) -> None:
    print(f"  {label + ':':40s} {wall_s:6.2f} s wall, {cpu_s:6.2f} s CPU  {rate}")


def _overhead(wall: float, cpu: float) -> None:
    print(
        f"  {'cluster overhead at equal cores:':40s} {wall - 1:+6.1%} wall, {cpu - 1:+6.1%} CPU  (target <= +10 %)"
    )
