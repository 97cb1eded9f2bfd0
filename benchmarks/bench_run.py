"""`uwmarl run` on the bundled sample campaign (two sites): a first run, then a run that reuses every stage."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from uwmarl_cli.run import run_pipeline, sample_sites


def run() -> None:
    """Print the wall time of the default demo run and of the rerun with unchanged inputs."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "demo-campaign"
        for label in ("first run (every stage computed)", "second run (every stage reused)"):
            start = time.perf_counter()
            result = run_pipeline(sample_sites(), out)
            seconds = time.perf_counter() - start
            counts = {s: sum(o.status == s for o in result.outcomes) for s in ("computed", "reused")}
            print(f"{label}: {seconds:.2f} s ({counts['computed']} computed, {counts['reused']} reused)")
