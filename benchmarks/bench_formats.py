"""Ingest throughput: BlueOS MCAP (only the needed channels decoded) against decoding every JSON message,
and a campaign folder of 24 logs read with --jobs 1 and --jobs 2."""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import numpy as np

from uwmarl_cli.ingest import IngestOptions, ingest, read_file
from uwmarl_cli.ingest.mcap_writer import write_blueos_mcap
from uwmarl_cli.mavlink.writer import Message, Stream, encode_streams

T0_NS = 1_563_285_600_000_000_000
MINUTES = 5
CAMPAIGN_FILES = 24


def _blueos_records(minutes: int) -> list[tuple[int, Message]]:
    """A BlueOS recording: Bar30 at 100 Hz, attitude at 50 Hz, position at 10 Hz, heartbeat at 1 Hz."""
    records: list[tuple[int, Message]] = []
    for k in range(minutes * 60 * 100):
        t = T0_NS + k * 10_000_000
        records.append(
            (
                t,
                Message(
                    "SCALED_PRESSURE2", {"press_abs": 1013.0 + k % 500 / 50, "temperature": 1200 + k % 300}
                ),
            )
        )
        if k % 2 == 0:
            records.append((t + 1, Message("ATTITUDE", {"roll": 0.01, "pitch": -0.02, "yaw": k / 1e4})))
        if k % 10 == 0:
            records.append(
                (
                    t + 2,
                    Message(
                        "GLOBAL_POSITION_INT",
                        {"lat": 405_200_000 + k, "lon": -745_300_000, "time_boot_ms": k * 10},
                    ),
                )
            )
            records.append((t + 3, Message("VFR_HUD", {"alt": -1.0, "heading": 90})))
        if k % 100 == 0:
            records.append((t + 4, Message("HEARTBEAT", {"type": 12, "autopilot": 3, "base_mode": 209})))
    return records


def _naive_decode(path: Path) -> int:
    """Decode every message's JSON, the firehose included, as a reader that does not filter would."""
    from mcap.reader import make_reader

    n = 0
    with path.open("rb") as fh:
        for _schema, _channel, message in make_reader(fh).iter_messages(log_time_order=False):
            json.loads(message.data)
            n += 1
    return n


def _tlog(path: Path, index: int) -> None:
    n = 6000  # 10 minutes at 10 Hz
    t = (T0_NS // 1000 + index * 3_600_000_000) + np.arange(n, dtype=np.int64) * 100_000
    k = np.arange(n)
    streams = [
        Stream(
            "GLOBAL_POSITION_INT",
            t,
            {"lat": 405_200_000 + 7 * k, "lon": -745_300_000 + 3 * k, "time_boot_ms": k * 100},
        ),
        Stream("SCALED_PRESSURE2", t + 50, {"press_abs": 1013.0 + k / 100, "temperature": 1200 + k % 100}),
        Stream("ATTITUDE", t + 60, {"roll": 0.01 * np.sin(k), "yaw": k / 1e3}),
    ]
    path.write_bytes(encode_streams(streams).data)


def run() -> None:
    """Print BlueOS-MCAP messages/s against naive JSON decoding, and a campaign at --jobs 1 and 2."""
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        mcap_path = root / "dive.mcap"
        write_blueos_mcap(mcap_path, _blueos_records(MINUTES))
        start = time.perf_counter()
        result = read_file(mcap_path, IngestOptions())
        ours = time.perf_counter() - start
        messages = result.report["messages"]
        start = time.perf_counter()
        naive_n = _naive_decode(mcap_path)
        naive = time.perf_counter() - start
        size_mb = mcap_path.stat().st_size / 1e6
        print(f"BlueOS MCAP {size_mb:.1f} MB, {messages} messages ({MINUTES} min, firehose included)")
        print(f"  uwmarl ingest read (needed channels only): {ours:.2f} s  {messages / ours:,.0f} messages/s")
        print(
            f"  decode every JSON message:                 {naive:.2f} s  {naive_n / naive:,.0f} messages/s"
        )
        print(f"  speed-up: {naive / ours:.1f}x")

        logs = root / "campaign"
        logs.mkdir()
        for i in range(CAMPAIGN_FILES):
            (logs / f"day{i // 6}").mkdir(exist_ok=True)
            _tlog(logs / f"day{i // 6}" / f"dive{i}.tlog", i)
        total_mb = sum(p.stat().st_size for p in logs.rglob("*.tlog")) / 1e6
        timings = {}
        for jobs in (1, 2):
            start = time.perf_counter()
            out = ingest([logs], root / f"out{jobs}", IngestOptions(jobs=jobs))
            timings[jobs] = time.perf_counter() - start
            samples = out.report["samples"]
        print(f"campaign: {CAMPAIGN_FILES} tlogs, {total_mb:.1f} MB, {samples} samples")
        for jobs, seconds in timings.items():
            print(f"  --jobs {jobs}: {seconds:.2f} s")
        print(f"  speed-up: {timings[1] / timings[2]:.2f}x")
