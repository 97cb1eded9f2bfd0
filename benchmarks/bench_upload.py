"""Mission upload + read-back time for a 200-cell survey over loopback UDP, clean and at 20 % loss.

The vehicle is the ArduPilot-like test peer at ArduPilot's own timings scaled by 1/10
(re-request 0.1 s, cancel 0.8 s) with the uploader's step timeout scaled the same (0.15 s).
"""

from __future__ import annotations

import time

from tests.mission.vehicle_peer import PeerConfig, VehiclePeer
from uwmarl_cli.mavlink.upload import upload
from uwmarl_cli.mission import Mission, waypoint

CELLS = 200
SEEDS = (1, 2, 3)


def run() -> None:
    """Print items/s and timeouts for each link condition."""
    items = tuple(
        waypoint(40.485 + 1e-5 * (i // 20), -74.436 + 1e-5 * (i % 20), 2.0, 6) for i in range(CELLS)
    )
    mission = Mission(40.485, -74.436, items)
    for loss in (0.0, 0.2):
        for seed in SEEDS:
            with VehiclePeer(PeerConfig(loss=loss, seed=seed)) as peer:
                start = time.perf_counter()
                report = upload(mission, peer.gcs_connect, timeout_s=0.15, retries=8)
                elapsed = time.perf_counter() - start
            print(
                f"loss {loss:.0%} seed {seed}: {report.items} items up and back in {elapsed:.2f} s "
                f"({2 * report.items / elapsed:.0f} items/s), {report.timeouts} timeouts, ack {report.ack}"
            )
