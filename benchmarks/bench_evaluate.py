"""`uwmarl evaluate` with its defaults: 3 scenarios × 6 methods × 4 budgets × 20 seeds, two worker processes."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from uwmarl_cli.evaluate import EvaluateOptions, evaluate


def run() -> None:
    """Print the wall time of the default evaluation (target ≤ 5 min on two cores) and its verdicts."""
    options = EvaluateOptions(jobs=2)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        result = evaluate(Path(tmp), options)
        seconds = time.perf_counter() - start
    runs = result.rows
    print(f"default evaluation, {runs} runs, --jobs 2: {seconds:.1f} s ({seconds / runs * 2:.2f} s of a core per run)")
    for line in result.summary.splitlines():
        if line.startswith("- ") or line.startswith("Best planner"):
            print(f"  {line.removeprefix('- ')}")
