"""Phase-1 engine speed: agent-steps/s of the numba batch engine vs the pure-Python reference.

4 × 4 grid, 5 agents, the paper's pick tHalf = aHalf = 200, expanded reward. JIT compile time
is excluded (a warm-up call compiles first). Also times the comms modes against ideal on the same
runs and by team size, and the default sweep's learning runs.
"""

from __future__ import annotations

import math
import time

import numba
import numpy as np

from benchmarks._timing import best_of
from tests.marl.reference import reference_run
from uwmarl_cli.marl import RunSpec, run_batch
from uwmarl_cli.marl.comms import Survey
from uwmarl_cli.marl.options import Comms, SweepOptions
from uwmarl_cli.marl.params import RESCALED
from uwmarl_cli.marl.sweep import planned_runs, rescaled_raw

ROWS = COLS = 4
AGENTS = 5
STEPS = 4000


def _rewards() -> dict[str, np.ndarray]:
    var = np.random.default_rng(1).gamma(1.0, 0.05, (ROWS, COLS))
    var[0, 3], var[1, 3] = 0.6, 0.3  # one high-variance patch, as on a real site
    return {"raw": var, "expanded": 100.0 ** np.sqrt(var)}


def run() -> None:
    """Print engine and reference agent-steps/s (one run each way) and the default sweep's time."""
    rewards = _rewards()
    runs = [RunSpec(agents=AGENTS, t_half=200, a_half=200, seed=s) for s in range(512)]
    run_batch(rewards, runs[:2], 10)  # compile (cached on disk after the first time)
    # Best of three per thread count: the machine is shared, and one timing swings with the neighbours.
    rates, cpu_rates = {}, {}
    for jobs in (1, numba.config.NUMBA_NUM_THREADS):
        for _ in range(3):
            start, start_cpu = time.perf_counter(), time.process_time()
            run_batch(rewards, runs, STEPS, jobs=jobs)
            wall, cpu = time.perf_counter() - start, time.process_time() - start_cpu
            rates[jobs] = max(rates.get(jobs, 0.0), len(runs) * STEPS * AGENTS / wall)
            cpu_rates[jobs] = max(cpu_rates.get(jobs, 0.0), len(runs) * STEPS * AGENTS / cpu)
    engine_rate = max(rates.values())

    spec = runs[0]
    ref_steps = 2000
    seconds = best_of(
        3,
        lambda: reference_run(
            rewards["expanded"],
            [0, 5, 10, 15, 3],
            ref_steps,
            spec.t_half,
            spec.a_half,
            spec.gamma,
            spec.seed,
            100,
            1e-4,
        ),
    )
    reference_rate = ref_steps * AGENTS / seconds

    for jobs, rate in rates.items():
        print(
            f"engine    {rate / 1e6:8.1f} M agent-steps/s  ({jobs} thread(s), {len(runs)} runs × {STEPS} steps, "
            f"{ROWS} × {COLS}, {AGENTS} agents, JIT excluded, best of 3; {cpu_rates[jobs] / 1e6:.1f} M per CPU-second)"
        )
    print(f"reference {reference_rate / 1e6:8.2f} M agent-steps/s  (pure Python, one run, best of 3)")
    print(f"speed-up  {engine_rate / reference_rate:8.0f} ×")

    # The comms simulation against ideal on the same runs (2 threads), interleaved and best of three:
    # the machine is shared, so wall time alone swings with the neighbours; CPU time (summed over
    # threads) is the steadier comparison.
    survey = Survey(2.0, 2.0)
    settings = {
        "ideal": Comms(),
        "underwater, every cell": Comms("underwater"),
        "underwater, every 10 cells": Comms("underwater", surface_every_s=10 * survey.slot_s),
        "surface": Comms("surface"),
    }
    wall: dict[str, float] = {}
    cpu: dict[str, float] = {}
    for comms in settings.values():
        run_batch(rewards, runs[:2], 10, comms=comms, survey=survey)  # compile
    for _ in range(3):
        for name, comms in settings.items():
            start, start_cpu = time.perf_counter(), time.process_time()
            run_batch(rewards, runs, STEPS, comms=comms, survey=survey)
            wall[name] = min(wall.get(name, math.inf), time.perf_counter() - start)
            cpu[name] = min(cpu.get(name, math.inf), time.process_time() - start_cpu)
    for name in settings:
        print(
            f"comms {name:26s} {len(runs) * STEPS * AGENTS / wall[name] / 1e6:6.1f} M agent-steps/s  "
            f"({wall[name] / wall['ideal']:.2f} × ideal's wall time, {cpu[name] / cpu['ideal']:.2f} × its CPU time)"
        )

    # How the surface simulation's cost grows with the team: each delivery updates every other
    # vehicle's table, so per agent-step it does work in proportion to the vehicles (CPU time,
    # best of three, the same 2560 agent-runs × 4000 steps at each size).
    ratios = []
    for k in (2, 10, 20):
        team = [RunSpec(agents=k, t_half=200, a_half=200, seed=s) for s in range(2560 // k)]
        cpu_k: dict[str, float] = {}
        for _ in range(3):
            for name in ("ideal", "surface"):
                start_cpu = time.process_time()
                run_batch(rewards, team, STEPS, comms=settings[name], survey=survey)
                cpu_k[name] = min(cpu_k.get(name, math.inf), time.process_time() - start_cpu)
        ratios.append(f"{k} vehicles {cpu_k['surface'] / cpu_k['ideal']:.2f} ×")
    print(f"comms surface vs ideal by team size (CPU time): {', '.join(ratios)}")

    config = SweepOptions()
    planned = planned_runs(config)
    rewards[RESCALED] = rescaled_raw(rewards["raw"], rewards["expanded"])
    start, start_cpu = time.perf_counter(), time.process_time()
    run_batch(rewards, planned, config.steps, window=config.window)
    print(
        f"default sweep: {len(planned)} runs × {config.steps} steps (main study and controls) learned in "
        f"{time.perf_counter() - start:.1f} s, {time.process_time() - start_cpu:.1f} s of CPU "
        "(figures, findings and files not included)"
    )
