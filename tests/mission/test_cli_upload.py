"""`uwmarl upload` end to end: a mission file goes to the ArduPilot-like peer and is verified."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from mission.vehicle_peer import PeerConfig, VehiclePeer
from uwmarl_cli.cli import app
from uwmarl_cli.mission import Mission, waypoint, write_plan

KEY = bytes(range(32))


def _plan(tmp_path: Path) -> Path:
    mission = Mission(
        40.485, -74.436, items=tuple(waypoint(40.485 + 1e-5 * i, -74.436, 2.0, 6) for i in range(3))
    )
    path = tmp_path / "sys1.plan"
    write_plan(path, mission)
    return path


def test_upload_command_uploads_and_verifies(tmp_path: Path, cli: CliRunner) -> None:
    plan = _plan(tmp_path)
    (tmp_path / "key").write_bytes(KEY)
    with VehiclePeer(PeerConfig(signing_key=KEY)) as peer:
        args = ["upload", str(plan), "--connect", peer.gcs_connect, "--timeout", "0.15", "--retries", "8"]
        result = cli.invoke(app, [*args, "--signing-key", str(tmp_path / "key")])
    assert result.exit_code == 0, result.output
    assert "uploaded 4 items (home included) to system 1/1" in result.stdout
    assert "signed: MAV_MISSION_ACCEPTED; read back and verified" in result.stdout
    assert "vehicle home: 40.4851000, -74.4361000" in result.stdout
    assert len(peer.stored) == 4


def test_upload_command_reports_a_denial_as_one_error_line(tmp_path: Path, cli: CliRunner) -> None:
    with VehiclePeer(PeerConfig(deny=True)) as peer:
        result = cli.invoke(
            app, ["upload", str(_plan(tmp_path)), "--connect", peer.gcs_connect, "--timeout", "0.15"]
        )
    assert result.exit_code == 1
    assert result.stderr.startswith("error: ")
    assert "MAV_MISSION_DENIED" in result.stderr
    assert result.stderr.count("\n") == 1


def test_upload_command_refuses_a_bad_connection_string(tmp_path: Path, cli: CliRunner) -> None:
    result = cli.invoke(app, ["upload", str(_plan(tmp_path)), "--connect", "bluetooth:rov"])
    assert result.exit_code == 1
    assert "error: --connect bluetooth:rov: expected udpout:HOST:PORT" in result.stderr
