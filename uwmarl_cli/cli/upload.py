"""`uwmarl upload`: send a mission file to a vehicle over MAVLink, read it back and compare."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def upload(
    mission_file: Annotated[
        Path,
        typer.Argument(
            help="A QGroundControl .plan or a QGC WPL 110 .waypoints file.", exists=True, dir_okay=False
        ),
    ],
    connect: Annotated[
        str,
        typer.Option(help="udpout:HOST:PORT, udpin:HOST:PORT, tcp:HOST:PORT or serial:DEV[,BAUD]."),
    ],
    target_system: Annotated[int, typer.Option(help="The vehicle's MAVLink system id.", min=1, max=255)] = 1,
    timeout: Annotated[
        float, typer.Option(help="Seconds each protocol step waits before a retry.", min=0.01)
    ] = 1.5,
    retries: Annotated[int, typer.Option(help="Retries of a step before the upload fails.", min=0)] = 5,
    signing_key: Annotated[
        Path | None,
        typer.Option(
            help="MAVLink 2 signing key: 32 raw bytes or 64 hex characters.", exists=True, dir_okay=False
        ),
    ] = None,
) -> None:
    """Upload a mission to a vehicle over MAVLink, then read it back and compare item by item."""
    from uwmarl_cli.mavlink.upload import upload_file

    report = upload_file(
        mission_file,
        connect,
        target_system=target_system,
        timeout_s=timeout,
        retries=retries,
        signing_key_path=signing_key,
    )
    lat, lon, _ = report.vehicle_home
    ack = "final ACK lost, read-back identical" if report.ack == "lost" else report.ack
    typer.echo(
        f"uploaded {report.items} items (home included) to system {report.target_system}/"
        f"{report.target_component} on {report.connect}{' signed' if report.signed else ''}: {ack}; "
        f"read back and verified ({report.timeouts} timeouts retried)"
    )
    typer.echo(f"vehicle home: {lat:.7f}, {lon:.7f}")
