"""`uwmarl upload` end to end: a mission file goes to the ArduPilot-like peer and is verified."""

from __future__ import annotations

import json
from pathlib import Path

from typer.testing import CliRunner

from mission.vehicle_peer import PeerConfig, VehiclePeer
from uwmarl_cli.cli import app
from uwmarl_cli.mission import Mission, waypoint, write_plan
from uwmarl_cli.mission.qgc_plan import plan_json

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
    with VehiclePeer(PeerConfig.fast(signing_key=KEY)) as peer:
        args = ["upload", str(plan), "--connect", peer.gcs_connect, "--timeout", "0.15", "--retries", "8"]
        result = cli.invoke(app, [*args, "--signing-key", str(tmp_path / "key")])
    assert result.exit_code == 0, result.output
    assert "uploaded 4 items (home included) to system 1/1" in result.stdout
    assert "signed: MAV_MISSION_ACCEPTED; read back and verified" in result.stdout
    assert "vehicle home: 40.4851000, -74.4361000" in result.stdout
    assert len(peer.stored) == 4


def test_upload_command_reports_a_denial_as_one_error_line(tmp_path: Path, cli: CliRunner) -> None:
    with VehiclePeer(PeerConfig.fast(deny=True)) as peer:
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


def test_an_empty_mission_is_refused_unless_clear_is_given(tmp_path: Path, cli: CliRunner) -> None:
    empty = tmp_path / "empty.plan"
    # The project's writers refuse an empty mission; a ground station may still save one.
    empty.write_text(json.dumps(plan_json(Mission(40.485, -74.436, items=()))))
    with VehiclePeer(PeerConfig.fast()) as peer:
        args = ["upload", "--connect", peer.gcs_connect, "--timeout", "0.15", "--retries", "8"]
        assert cli.invoke(app, [*args, str(_plan(tmp_path))]).exit_code == 0
        refused = cli.invoke(app, [*args, str(empty)])
        assert refused.exit_code == 1
        assert refused.stderr == (
            f"error: {empty}: the mission has no items: uploading it would erase the vehicle's mission; "
            "`uwmarl upload --clear` does that on purpose\n"
        )
        assert len(peer.stored) == 4 and peer.cleared == 0
        cleared = cli.invoke(app, [*args, str(empty), "--clear"])
        assert cleared.exit_code == 0, cleared.output
        assert cleared.stdout.startswith("cleared the mission of system 1/1 on ")
        assert "MAV_MISSION_ACCEPTED; read back and verified" in cleared.stdout
        assert peer.cleared == 1 and len(peer.stored) == 1
        with_items = cli.invoke(app, [*args, str(_plan(tmp_path)), "--clear"])
    assert with_items.exit_code == 1
    assert (
        with_items.stderr
        == f"error: --clear: erases the vehicle's mission; {tmp_path / 'sys1.plan'} has 3 items\n"
    )
    assert len(peer.stored) == 1


def test_an_endless_timeout_is_one_error_line(tmp_path: Path, cli: CliRunner) -> None:
    result = cli.invoke(
        app, ["upload", str(_plan(tmp_path)), "--connect", "udpout:127.0.0.1:9", "--timeout", "inf"]
    )
    assert result.exit_code == 1
    assert result.stderr == "error: --timeout inf: expected a finite number of seconds > 0\n"


def test_a_mission_file_or_clear_is_needed(cli: CliRunner) -> None:
    result = cli.invoke(app, ["upload", "--connect", "udpout:127.0.0.1:9"])
    assert result.exit_code == 1
    assert result.stderr == "error: upload needs a mission file, or --clear to erase the vehicle's mission\n"
