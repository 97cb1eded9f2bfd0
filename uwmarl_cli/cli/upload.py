"""`uwmarl upload`: send a mission file to a vehicle over MAVLink, read it back and compare."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from uwmarl_cli.errors import ConfigError


def upload(
    connect: Annotated[
        str,
        typer.Option(help="udpout:HOST:PORT, udpin:HOST:PORT, tcp:HOST:PORT or serial:DEV[,BAUD]."),
    ],
    mission_file: Annotated[
        Path | None,
        typer.Argument(
            help="A QGroundControl .plan or a QGC WPL 110 .waypoints file.", exists=True, dir_okay=False
        ),
    ] = None,
    target_system: Annotated[int, typer.Option(help="The vehicle's MAVLink system id.", min=1, max=255)] = 1,
    timeout: Annotated[
        float,
        typer.Option(
            help="A step waits timeout/20 to timeout/2 s, as the measured round trip says.", min=0.01
        ),
    ] = 1.5,
    retries: Annotated[
        int, typer.Option(help="The vehicle silent for timeout × (retries + 1) ends the upload.", min=0)
    ] = 5,
    max_time: Annotated[
        float | None,
        typer.Option(
            help="Seconds the whole upload and read-back may take (default: from the mission's size)."
        ),
    ] = None,
    signing_key: Annotated[
        Path | None,
        typer.Option(
            help="MAVLink 2 signing key: 32 raw bytes or 64 hex characters.", exists=True, dir_okay=False
        ),
    ] = None,
    clear: Annotated[
        bool, typer.Option(help="Erase the vehicle's mission (no file, or one without items).")
    ] = False,
) -> None:
    """Upload a mission to a vehicle over MAVLink, then read it back and compare item by item."""
    from uwmarl_cli.mavlink.upload import upload_file

    if mission_file is None and not clear:
        raise ConfigError("upload needs a mission file, or --clear to erase the vehicle's mission")
    report = upload_file(
        mission_file,
        connect,
        target_system=target_system,
        timeout_s=timeout,
        retries=retries,
        max_time_s=max_time,
        signing_key_path=signing_key,
        clear=clear,
    )
    ack = "final ACK lost, read-back identical" if report.ack == "lost" else report.ack
    done = "cleared the mission of" if clear else f"uploaded {report.items} items (home included) to"
    link = f"{report.timeouts} timeouts retried"
    if report.restarts:
        link += f", {report.restarts} restart(s) after the vehicle cancelled"
    if report.round_trip_s is not None:
        link += f", round trip {report.round_trip_s * 1000:.0f} ms"
    typer.echo(
        f"{done} system {report.target_system}/{report.target_component} on {report.connect}"
        f"{' signed' if report.signed else ''}: {ack}; read back and verified in {report.elapsed_s:.1f} s ({link})"
    )
    if report.vehicle_home is not None:
        lat, lon, _ = report.vehicle_home
        typer.echo(f"vehicle home: {lat:.7f}, {lon:.7f}")
