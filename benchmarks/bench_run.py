"""`uwmarl run` on the bundled sample campaign (every site): the demo, its rerun, and the run with `--sweep`."""

from __future__ import annotations

import tempfile
import time
from collections import defaultdict
from pathlib import Path

from uwmarl_cli.marl.options import SweepOptions
from uwmarl_cli.run import RunOptions, StageOutcome, run_pipeline, sample_sites


def timed_run(out: Path, options: RunOptions) -> tuple[float, dict[str, float], dict[str, int]]:
    """Run the sample campaign into `out`: wall seconds, seconds per stage (all sites), outcomes by status."""
    per_stage: dict[str, float] = defaultdict(float)
    statuses: dict[str, int] = defaultdict(int)
    start = last = time.perf_counter()

    def on_stage(outcome: StageOutcome) -> None:
        nonlocal last
        now = time.perf_counter()
        per_stage[outcome.stage] += now - last
        statuses[outcome.status] += 1
        last = now

    run_pipeline(sample_sites(), out, options, on_stage=on_stage)
    return time.perf_counter() - start, dict(per_stage), dict(statuses)


def run() -> None:
    """Print the wall time of `make demo`, of its rerun with unchanged inputs, and of `uwmarl run --sweep`."""
    sites = len(sample_sites())
    cases = (
        ("demo, first run", "demo", RunOptions()),
        ("demo, second run (unchanged inputs)", "demo", RunOptions()),
        ("--sweep, first run (default study)", "sweep", RunOptions(sweep=SweepOptions())),
    )
    with tempfile.TemporaryDirectory() as tmp:
        for label, folder, options in cases:
            seconds, per_stage, statuses = timed_run(Path(tmp) / folder, options)
            stages = ", ".join(f"{stage} {s:.1f}" for stage, s in per_stage.items())
            done = ", ".join(f"{n} {status}" for status, n in sorted(statuses.items()))
            print(f"{label}, {sites} sites: {seconds:.2f} s ({done}); per stage, s: {stages}")
