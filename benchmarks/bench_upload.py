"""A 100-item mission uploaded and read back over loopback UDP through a lossy link, 20 seeds per condition.

The vehicle is the ArduPilot-like test peer. The seed loops run its clock four times faster than
ArduPilot's (re-request 0.25 s, cancel 2 s) against the uploader's defaults scaled the same (step
timeout 0.375 s, 5 retries); one more row runs ArduPilot's own 1 s / 8 s against the defaults.
Loss hits each direction on its own: independent, or in Gilbert–Elliott bursts of mean length 3.
A "false success" would be an upload that reports success while the vehicle holds something else.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

from tests.mission.vehicle_peer import PeerConfig, VehiclePeer
from uwmarl_cli.errors import UploadError
from uwmarl_cli.mavlink.upload import upload
from uwmarl_cli.mission import Mission, waypoint

ITEMS = 100
SEEDS = range(1, 21)
#: (label, share lost each way, mean burst length or None for independent loss)
CONDITIONS = (
    ("0 %", 0.0, None),
    ("30 % independent", 0.3, None),
    ("50 % bursts of 3", 0.5, 3.0),
    ("60 % bursts of 3", 0.6, 3.0),
)
TIMES = 4
FASTER = {"timeout_s": 1.5 / TIMES, "retries": 5}


def _holds(peer: VehiclePeer, mission: Mission) -> bool:
    """Whether the peer's stored mission is `mission`, item by item (item 0 is the vehicle's home)."""
    if len(peer.stored) != len(mission.items) + 1:
        return False
    return all(
        (got.command, got.x, got.y, round(got.z, 2))
        == (i.command, round(i.lat_deg * 1e7), round(i.lon_deg * 1e7), i.alt_m)
        for got, i in zip(peer.stored[1:], mission.items, strict=True)
    )


def _trial(mission: Mission, config: PeerConfig, options: dict[str, Any]) -> tuple[bool, bool, float, int]:
    """One upload: (verified, a false success, seconds, restarts); a failure prints what it said."""
    with VehiclePeer(config) as peer:
        start = time.perf_counter()
        try:
            report = upload(mission, peer.gcs_connect, **options)
        except UploadError as exc:
            print(f"  seed {config.seed} not verified: {str(exc).partition(': ')[2]}", flush=True)
            return False, False, time.perf_counter() - start, 0
        seconds = time.perf_counter() - start
    return True, not _holds(peer, mission), seconds, report.restarts


def _row(label: str, mission: Mission, configs: list[PeerConfig], options: dict[str, Any]) -> None:
    trials = [_trial(mission, config, options) for config in configs]
    verified = sum(t[0] for t in trials)
    times = [t[2] for t in trials if t[0]]
    timing = f"median {statistics.median(times):.1f} s, max {max(times):.1f} s" if times else "no success"
    print(
        f"{label:<34} verified {verified}/{len(trials)}, false successes {sum(t[1] for t in trials)}, "
        f"{timing}, restarts {sum(t[3] for t in trials)}",
        flush=True,
    )


def run() -> None:
    """Print, per link condition, how many seeds verified, false successes, and the time up and back."""
    items = tuple(
        waypoint(40.485 + 1e-5 * (i // 10), -74.436 + 1e-5 * (i % 10), 2.0, 6) for i in range(ITEMS)
    )
    mission = Mission(40.485, -74.436, items)
    for label, loss, burst in CONDITIONS:
        configs = [PeerConfig.fast(TIMES, loss=loss, mean_burst=burst, seed=seed) for seed in SEEDS]
        _row(f"{label}, clock x{TIMES}:", mission, configs, FASTER)
    _row("50 % bursts of 3, ArduPilot's clock:", mission, [PeerConfig(loss=0.5, mean_burst=3.0, seed=1)], {})
