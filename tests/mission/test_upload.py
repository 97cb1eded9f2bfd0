"""Mission upload over loopback UDP against a vehicle-side peer that behaves like ArduPilot."""

from __future__ import annotations

import math
import socket
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from mission.vehicle_peer import PeerConfig, VehiclePeer
from uwmarl_cli.cli import app
from uwmarl_cli.errors import ConfigError, InputError, MissionError, OptionError, UploadError
from uwmarl_cli.mavlink.upload import clear_mission, read_signing_key, upload, upload_file
from uwmarl_cli.mission import Mission, MissionItem, waypoint, write_waypoints

KEY = bytes(range(32))
# Against `PeerConfig.fast`: the step timeout 1.5 × the peer's re-request period, as with
# ArduPilot (1.5 s against 1 s), and the patience (timeout × (retries + 1)) above its cancel.
FAST = {"timeout_s": 0.15, "retries": 8}


def _mission(n: int = 8) -> Mission:
    items = [waypoint(40.4850 + 1e-5 * i, -74.4360 + 2e-5 * i, 1.0 + 0.25 * i, hold_s=6) for i in range(n)]
    items.insert(2, MissionItem(command=178, frame=2, param1=1, param2=0.6, param3=-1))
    return Mission(home_lat_deg=40.4850, home_lon_deg=-74.4360, items=tuple(items))


def _assert_vehicle_holds(peer: VehiclePeer, mission: Mission) -> None:
    """The peer's stored items are the mission's, field by field (item 0 is the vehicle's home)."""
    assert len(peer.stored) == len(mission.items) + 1
    for seq, item in enumerate(mission.items, start=1):
        got = peer.stored[seq]
        assert (got.seq, got.command, got.frame, got.autocontinue) == (seq, item.command, item.frame, 1)
        assert (got.x, got.y) == (round(item.lat_deg * 1e7), round(item.lon_deg * 1e7))
        assert got.z == pytest.approx(item.alt_m, abs=1e-6)
        assert (got.param1, got.param2, got.param3, got.param4) == pytest.approx(item.params[:4], abs=1e-6)


@pytest.fixture
def silent_port() -> Iterator[int]:
    """A bound loopback UDP port where nothing ever answers."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    yield sock.getsockname()[1]
    sock.close()


def test_clean_upload_reads_back_identical() -> None:
    mission = _mission()
    with VehiclePeer(PeerConfig.fast()) as peer:
        report = upload(mission, peer.gcs_connect, **FAST)
    assert report.ack == "MAV_MISSION_ACCEPTED"
    assert report.items == len(mission.items) + 1
    assert (report.target_system, report.target_component) == (1, 1)
    assert report.vehicle_home == pytest.approx(PeerConfig().home)  # ArduPilot keeps its own home
    assert peer.completed_uploads == 1
    _assert_vehicle_holds(peer, mission)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_twenty_percent_loss_both_ways_still_completes_identical(seed: int) -> None:
    mission = _mission()
    with VehiclePeer(PeerConfig.fast(loss=0.2, seed=seed)) as peer:
        report = upload(mission, peer.gcs_connect, **FAST)
    assert report.ack in ("MAV_MISSION_ACCEPTED", "lost")
    assert peer.dropped > 0  # the loss was real
    assert peer.completed_uploads >= 1
    _assert_vehicle_holds(peer, mission)


@pytest.mark.parametrize(
    ("config", "ack"),
    [
        # Older firmware requests items with MISSION_REQUEST; it still gets MISSION_ITEM_INT.
        (PeerConfig.fast(use_mission_request=True), "MAV_MISSION_ACCEPTED"),
        # A final ACK lost on the link: the read-back decides.
        (PeerConfig.fast(drop_final_ack=True), "lost"),
        # ArduPilot's late MAV_MISSION_ERROR for a duplicate last item must not fail the read-back.
        (PeerConfig.fast(late_error_ack=True), "MAV_MISSION_ACCEPTED"),
    ],
    ids=["mission-request", "lost-final-ack", "late-error-ack"],
)
def test_vehicle_quirks_still_end_in_a_verified_mission(config: PeerConfig, ack: str) -> None:
    mission = _mission(3)
    with VehiclePeer(config) as peer:
        report = upload(mission, peer.gcs_connect, timeout_s=0.15, retries=2)
    assert report.ack == ack
    _assert_vehicle_holds(peer, mission)


def test_denial_names_the_mission_result() -> None:
    with (
        VehiclePeer(PeerConfig.fast(deny=True)) as peer,
        pytest.raises(UploadError, match="MAV_MISSION_DENIED") as info,
    ):
        upload(_mission(), peer.gcs_connect, **FAST)
    assert "refused the mission" in str(info.value)
    assert peer.stored[1:] == []


def test_too_many_items_is_no_space() -> None:
    with (
        VehiclePeer(PeerConfig.fast(max_items=4)) as peer,
        pytest.raises(UploadError, match="MAV_MISSION_NO_SPACE"),
    ):
        upload(_mission(), peer.gcs_connect, **FAST)


def test_no_heartbeat_is_a_clear_error(silent_port: int) -> None:
    with pytest.raises(UploadError, match=r"no HEARTBEAT from system 1 within 0\.8 s"):
        upload(_mission(), f"udpout:127.0.0.1:{silent_port}", timeout_s=0.1, retries=3)


def test_wrong_system_id_says_which_systems_were_heard() -> None:
    with (
        VehiclePeer(PeerConfig.fast()) as peer,
        pytest.raises(UploadError, match=r"no HEARTBEAT from system 7 .*heard only systems \[1\]"),
    ):
        upload(_mission(), peer.gcs_connect, target_system=7, timeout_s=0.1, retries=3)


def test_corrupted_read_back_is_a_mismatch_naming_item_and_field() -> None:
    with (
        VehiclePeer(PeerConfig.fast(corrupt_readback_item=4)) as peer,
        pytest.raises(
            UploadError,
            match=r"read-back mismatch at item 4: param1 is 7\.0 on the vehicle, 6\.0 in the mission",
        ),
    ):
        upload(_mission(), peer.gcs_connect, **FAST)


def test_link_dying_mid_upload_is_a_timeout_naming_the_item_never_success() -> None:
    with (
        VehiclePeer(PeerConfig.fast(silent_after_item=4)) as peer,
        pytest.raises(UploadError, match=r"did not request item 5 of 10 .*the mission is not uploaded"),
    ):
        upload(_mission(), peer.gcs_connect, timeout_s=0.1, retries=3)
    assert peer.completed_uploads == 0


def test_vehicle_cancelling_after_silence_is_reported() -> None:
    # The uplink dies after item 2: the vehicle keeps asking for item 3, hears nothing, and cancels;
    # the upload starts again, and the vehicle never asks for item 0 of it.
    with (
        VehiclePeer(PeerConfig.fast(deaf_after_item=2)) as peer,
        pytest.raises(
            UploadError,
            match=r"did not request item 0 of 10 \(home included\) within 1\.35 s; before that, the vehicle "
            r"cancelled the upload \(it heard nothing for too long\) waiting for item 3 of 10; "
            r"the mission is not uploaded$",
        ),
    ):
        upload(_mission(), peer.gcs_connect, **FAST)
    assert peer.completed_uploads == 0


def test_an_upload_the_vehicle_cancelled_is_sent_again_and_verified() -> None:
    # The uplink is gone long enough after item 2 for the vehicle to cancel, then comes back.
    mission = _mission()
    with VehiclePeer(PeerConfig.fast(deaf_after_item=2, deaf_for_s=1.0)) as peer:
        report = upload(mission, peer.gcs_connect, **FAST)
    assert report.restarts == 1
    assert peer.completed_uploads == 1
    _assert_vehicle_holds(peer, mission)


def test_a_read_back_that_fails_after_an_accepted_upload_says_the_copy_is_unverified() -> None:
    mission = _mission(14)
    with (
        VehiclePeer(PeerConfig.fast(readback_silent_from=12)) as peer,
        pytest.raises(
            UploadError,
            match=r"the vehicle accepted the mission; read-back failed at item 12 of 16 \(no answer within "
            r"1\.35 s\): the vehicle's copy is unverified$",
        ),
    ):
        upload(mission, peer.gcs_connect, **FAST)
    assert peer.completed_uploads == 1  # it does hold the mission: the error says no more than is known
    _assert_vehicle_holds(peer, mission)


def _outcome(mission: Mission, config: PeerConfig, **options: Any) -> bool:
    """Upload over a lossy link: True when verified (the vehicle then holds it), False on an honest failure."""
    with VehiclePeer(config) as peer:
        try:
            upload(mission, peer.gcs_connect, **options)
        except UploadError:
            return False
        finally:
            assert peer.dropped > 0  # the loss was real
    _assert_vehicle_holds(peer, mission)  # never a success the vehicle does not hold
    return True


@pytest.mark.parametrize(
    ("loss", "mean_burst"), [(0.3, None), (0.5, 3.0)], ids=["30%-independent", "50%-bursts-of-3"]
)
def test_a_lossy_link_both_ways_still_verifies_the_mission(loss: float, mean_burst: float | None) -> None:
    # The benchmark runs 20 seeds of a 100-item mission; a few seeds of 40 items here.
    mission = _mission(40)
    results = [
        _outcome(mission, PeerConfig.fast(loss=loss, mean_burst=mean_burst, seed=seed), **FAST)
        for seed in (1, 2, 3)
    ]
    assert sum(results) >= 2


def test_a_lossy_link_at_ardupilots_own_timings_verifies_the_mission() -> None:
    # Re-request every 1 s, cancel after 8 s; the uploader's defaults (1.5 s, 5 retries).
    mission = _mission(20)
    assert _outcome(mission, PeerConfig(loss=0.3, seed=4))


def test_bursty_loss_drops_its_share_in_runs_of_the_mean_length() -> None:
    import numpy as np

    from mission.vehicle_peer import LossyLink

    link = LossyLink(0.5, 3.0, np.random.default_rng(0))
    lost = np.array([link.drops() for _ in range(200_000)])
    assert lost.mean() == pytest.approx(0.5, abs=0.01)
    starts = np.flatnonzero(np.diff(lost.astype(int)) == 1)
    assert lost.sum() / len(starts) == pytest.approx(3.0, rel=0.03)


def test_an_empty_mission_is_refused_and_clear_erases_the_vehicles_mission(tmp_path: Path) -> None:
    empty = Mission(home_lat_deg=40.485, home_lon_deg=-74.436, items=())
    with VehiclePeer(PeerConfig.fast()) as peer:
        with pytest.raises(MissionError, match="no items: uploading it would erase the vehicle's mission"):
            upload(empty, peer.gcs_connect, **FAST)
        upload(_mission(2), peer.gcs_connect, **FAST)
        assert len(peer.stored) == 4
        report = clear_mission(peer.gcs_connect, **FAST)
    assert report.ack == "MAV_MISSION_ACCEPTED" and report.items == 1
    assert peer.cleared == 1 and len(peer.stored) == 1  # ArduPilot keeps its home
    assert report.vehicle_home == pytest.approx(PeerConfig().home)


@pytest.mark.parametrize("timeout", [math.inf, math.nan, 0.0])
def test_a_timeout_that_is_not_a_finite_positive_number_is_refused(timeout: float) -> None:
    with pytest.raises(OptionError, match=r"^timeout_s = .*: expected a finite number of seconds > 0$"):
        upload(_mission(1), "udpout:127.0.0.1:14550", timeout_s=timeout)


def test_signed_upload_is_accepted_with_the_right_key() -> None:
    mission = _mission(3)
    with VehiclePeer(PeerConfig.fast(signing_key=KEY)) as peer:
        report = upload(mission, peer.gcs_connect, signing_key=KEY, **FAST)
    assert report.signed
    _assert_vehicle_holds(peer, mission)


@pytest.mark.parametrize("key", [None, bytes(32)], ids=["unsigned", "wrong-key"])
def test_vehicle_requiring_signing_refuses_unsigned_and_wrong_key(key: bytes | None) -> None:
    with (
        VehiclePeer(PeerConfig.fast(signing_key=KEY)) as peer,
        pytest.raises(UploadError, match=r"did not request item 0 .*signing"),
    ):
        upload(_mission(3), peer.gcs_connect, signing_key=key, timeout_s=0.1, retries=2)
    assert peer.rejected > 0
    assert peer.completed_uploads == 0


def test_ground_station_can_listen_with_udpin() -> None:
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    mission = _mission(2)
    with VehiclePeer(PeerConfig.fast(), listen=f"udpout:127.0.0.1:{port}") as peer:
        report = upload(mission, f"udpin:127.0.0.1:{port}", **FAST)
    assert report.ack == "MAV_MISSION_ACCEPTED"
    _assert_vehicle_holds(peer, mission)


def test_invalid_mission_is_refused_before_anything_is_sent() -> None:
    bad = Mission(
        40.485, -74.436, items=(MissionItem(command=16, lat_deg=40.485, lon_deg=-74.436, alt_m=3.0),)
    )
    with (
        VehiclePeer(PeerConfig.fast()) as peer,
        pytest.raises(MissionError, match=r"item 1 \(NAV_WAYPOINT\): altitude 3.0 m"),
    ):
        upload(bad, peer.gcs_connect, **FAST)
    assert peer.completed_uploads == 0


@pytest.mark.parametrize(
    ("connect", "message"),
    [
        ("udp:127.0.0.1:14550", "expected udpout:HOST:PORT, udpin:HOST:PORT"),
        ("udpout:127.0.0.1", "expected udpout:HOST:PORT with a port in 1..65535"),
        ("tcp:host:99999", "expected tcp:HOST:PORT"),
        ("serial:/dev/ttyACM0,fast", "baud rate 'fast'"),
    ],
)
def test_bad_connection_strings_are_config_errors(connect: str, message: str) -> None:
    with pytest.raises(OptionError, match=f"^connect = {connect}: {message}"):
        upload(_mission(1), connect)


def test_upload_file_reads_the_mission_and_a_hex_key(tmp_path: Path) -> None:
    mission = _mission(2)
    write_waypoints(tmp_path / "sys1.waypoints", mission)
    (tmp_path / "key.hex").write_text(KEY.hex() + "\n")
    with VehiclePeer(PeerConfig.fast(signing_key=KEY)) as peer:
        report = upload_file(
            tmp_path / "sys1.waypoints", peer.gcs_connect, signing_key_path=tmp_path / "key.hex", **FAST
        )
    assert report.signed and report.items == len(mission.items) + 1
    _assert_vehicle_holds(peer, mission)


def test_upload_file_names_its_parameters_not_the_commands_flags(tmp_path: Path) -> None:
    mission, path = _mission(2), tmp_path / "sys1.waypoints"
    write_waypoints(path, mission)
    with pytest.raises(OptionError) as refused:
        upload_file(path, "udpout:127.0.0.1:9", clear=True)
    assert (
        str(refused.value)
        == f"clear = True: erases the vehicle's mission; {path} has {len(mission.items)} items"
    )
    with pytest.raises(ConfigError, match=r"^upload_file needs a mission file, or clear = True to erase"):
        upload_file(None, "udpout:127.0.0.1:9")
    with pytest.raises(OptionError, match=r"^max_time_s = 0: expected a finite number of seconds > 0$"):
        upload(_mission(1), "udpout:127.0.0.1:9", max_time_s=0.0)
    with pytest.raises(OptionError, match=r"^target_system = 0: a MAVLink system id is 1\.\.255$"):
        upload(_mission(1), "udpout:127.0.0.1:9", target_system=0)


def test_signing_key_files(tmp_path: Path) -> None:
    (tmp_path / "raw").write_bytes(KEY)
    (tmp_path / "hex").write_text(KEY.hex().upper())
    (tmp_path / "bad").write_text("not a key")
    assert read_signing_key(tmp_path / "raw") == read_signing_key(tmp_path / "hex") == KEY
    with pytest.raises(InputError, match="32 raw bytes or 64 hex characters, this file has 9 bytes"):
        read_signing_key(tmp_path / "bad")
    with pytest.raises(InputError, match="cannot read signing key"):
        read_signing_key(tmp_path / "absent")


def test_a_refused_tcp_connection_is_one_line_on_stderr_and_nothing_on_stdout(
    cli: CliRunner, tmp_path: Path
) -> None:
    with socket.socket() as probe:  # a port nobody listens on: bound, never listening
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
        write_waypoints(tmp_path / "sys1.waypoints", _mission(1))
        result = cli.invoke(
            app, ["upload", str(tmp_path / "sys1.waypoints"), "--connect", f"tcp:127.0.0.1:{port}"]
        )
    assert result.exit_code == 1
    assert result.stdout == ""  # pymavlink's "... sleeping" between its attempts stays out
    (line,) = result.stderr.strip().splitlines()
    assert line.startswith(f"error: cannot open tcp:127.0.0.1:{port}: ") and "Connection refused" in line
