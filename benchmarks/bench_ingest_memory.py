"""Peak memory of `uwmarl ingest` as a multiple of the input's size: a 5-million-row survey CSV, a 10-hour tlog.

Each ingest runs as its own process and its peak resident set size is read from the kernel
(rusage of the finished child), start-up included. The target is at most 2x the file's size.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from uwmarl_cli.synth import write_benchmark_tlog

CSV_ROWS = 5_000_000
TLOG_HOURS = 10.0
T0_S = 1_563_285_600  # 2019-07-16 14:00 UTC


def write_survey(path: Path, rows: int) -> None:
    """A survey CSV at 10 Hz: epoch seconds, a lawnmower at 0.5 m/s over a 200 m x 200 m site, depth, temperature."""
    k = np.arange(rows)
    rng = np.random.default_rng(5)
    along = 0.05 * k  # metres travelled
    east = 200.0 - np.abs(along % 400.0 - 200.0)
    north = 5.0 * (along // 200.0 % 40.0)
    pd.DataFrame(
        {
            "time": T0_S + k / 10.0,
            "lat": 40.52 + north / 111_320.0,
            "lon": -74.53 + east / (111_320.0 * np.cos(np.radians(40.52))),
            "depth_m": 1.0 + np.abs(np.sin(k / 300.0)),
            "temperature_c": 12.0 + np.sin(k / 1e5) + rng.normal(0.0, 0.01, rows),
        }
    ).to_csv(path, index=False, float_format="%.7f")


#: Runs a command and prints its peak RSS (kB). A small process of its own, because a child forked
#: straight from this one (which holds the generated logs) would start with their pages counted.
_LAUNCHER = (
    "import resource, subprocess, sys; "
    "done = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE); "
    "sys.stderr.write(done.stderr.decode()) if done.returncode else None; "
    "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(done.returncode)"
)


def peak_rss_bytes(argv: list[str]) -> tuple[int, float]:
    """Run `argv` to completion; return its peak resident set size (bytes) and its wall time (s)."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", _LAUNCHER, *argv], capture_output=True, text=True)
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv)} failed: {done.stderr}")
    return int(done.stdout.split()[-1]) * 1024, elapsed  # Linux reports kilobytes


def run(csv_rows: int = CSV_ROWS, tlog_hours: float = TLOG_HOURS) -> None:
    """Print each ingest's peak RSS, the file's size and their ratio."""
    tmp = Path(tempfile.mkdtemp(prefix="uwmarl-bench-"))
    uwmarl = str(Path(sys.executable).with_name("uwmarl"))
    try:
        survey = tmp / "survey.csv"
        write_survey(survey, csv_rows)
        tlog = tmp / "long.tlog"
        write_benchmark_tlog(tlog, duration_s=tlog_hours * 3600.0)
        for label, path in ((f"CSV, {csv_rows:,} rows", survey), (f"tlog, {tlog_hours:g} hours", tlog)):
            out = tmp / "campaign"
            shutil.rmtree(out, ignore_errors=True)
            peak, elapsed = peak_rss_bytes([uwmarl, "ingest", str(path), "-o", str(out)])
            size = path.stat().st_size
            print(
                f"{label:>22}: file {size / 1e6:7.1f} MB, peak RSS {peak / 1e6:7.1f} MB = "
                f"{peak / size:4.2f} x the file (target <= 2 x), {elapsed:5.1f} s"
            )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
