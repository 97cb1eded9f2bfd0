"""tlog reading: pymavlink `recv_match(type=…)` against our reader, and the whole `uwmarl ingest`."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pymavlink import mavutil

from benchmarks._timing import best_of
from uwmarl_cli.ingest import IngestOptions
from uwmarl_cli.ingest.mavlink_streams import wanted_types
from uwmarl_cli.mavlink.tlog import read_tlog
from uwmarl_cli.synth import write_benchmark_tlog


def _pymavlink(path: Path, types: list[str]) -> int:
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    n = 0
    while conn.recv_match(type=types) is not None:
        n += 1
    return n


def run() -> None:
    """Print the reader's throughput on a generated 1-hour BlueROV2 log, beside pymavlink's."""
    tmp = Path(tempfile.mkdtemp(prefix="uwmarl-bench-"))
    try:
        path = tmp / "one-hour.tlog"
        start = time.perf_counter()
        encoded = write_benchmark_tlog(path, duration_s=3600.0)
        size_mb = path.stat().st_size / 1e6
        print(
            f"log: {size_mb:.1f} MB, {len(encoded.time_us)} frames, {len(encoded.frame_counts())} types "
            f"(generated in {time.perf_counter() - start:.1f} s)"
        )
        types = wanted_types(IngestOptions())
        wanted = sum(n for name, n in encoded.frame_counts().items() if name in types)
        read_tlog(path, types)  # load the compiled kernels once
        t_pymav = best_of(1, lambda: _pymavlink(path, types))
        t_ours = best_of(3, lambda: read_tlog(path, types))
        t_all = best_of(3, lambda: read_tlog(path))
        print(f"samples' {len(types)} message types ({wanted} frames), every CRC checked:")
        print(f"  pymavlink recv_match(type=...): {t_pymav:7.3f} s  {size_mb / t_pymav:7.1f} MB/s")
        print(f"  uwmarl read_tlog(types):        {t_ours:7.3f} s  {size_mb / t_ours:7.1f} MB/s")
        print(f"  speed-up:                       {t_pymav / t_ours:7.1f} x")
        print(f"  uwmarl read_tlog(all types):    {t_all:7.3f} s  {size_mb / t_all:7.1f} MB/s")
        uwmarl = Path(sys.executable).with_name("uwmarl")
        # As a user's machine runs it: with the modules' bytecode cached after the first run.
        env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}

        def ingest() -> None:
            out = tmp / "campaign"
            shutil.rmtree(out, ignore_errors=True)
            subprocess.run(
                [str(uwmarl), "ingest", str(path), "-o", str(out)], check=True, capture_output=True, env=env
            )

        def import_pandas() -> None:
            subprocess.run([sys.executable, "-c", "import pandas"], check=True, env=env)

        ingest()
        print(f"  whole `uwmarl ingest` process:  {best_of(3, ingest):7.3f} s (best of 3, start-up included)")
        print(f"  of which pandas' import alone:  {best_of(3, import_pandas):7.3f} s (a process that imports it)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
