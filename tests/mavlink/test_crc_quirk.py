"""The sender CRC quirk: MAVLink 2 frames whose CRC covers the untruncated payload are intact, not damage."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink.generator.mavcrc import x25crc

from uwmarl_cli.ingest import IngestOptions, ingest, parse_variable
from uwmarl_cli.mavlink._dialect import ardupilotmega
from uwmarl_cli.mavlink.tlog import decode_tlog
from uwmarl_cli.mavlink.writer import Message, encode_records

T0_US = 1_683_220_541_000_000  # 2023-05-04 17:15:41 UTC
_STAMP = 8
_HEADER = 10


def _sonar(k: int, distance_cm: int = 2325) -> Message:
    """A Ping sonar altimeter reading as BlueOS sends it: component 194, trailing extension fields zero."""
    return Message(
        "DISTANCE_SENSOR",
        {
            "time_boot_ms": 201_509 + k,
            "min_distance": 20,
            "max_distance": 5000,
            "current_distance": distance_cm + k,
            "type": 1,
            "id": 1,
            "orientation": 25,
            "covariance": 255,
            "horizontal_fov": 0.52,
            "vertical_fov": 0.52,
        },
        system_id=1,
        component_id=194,
    )


def _untruncated_crc(frame: bytes) -> int:
    """The CRC a sender computes before truncating: full length in the header, payload zero-padded."""
    length = frame[1]
    layout = ardupilotmega().by_id[int.from_bytes(frame[7:10], "little")]
    full = layout.wire_length
    crc = x25crc(bytes([full]) + frame[2:_HEADER] + frame[_HEADER : _HEADER + length] + bytes(full - length))
    crc.accumulate(bytes([layout.crc_extra]))
    return int(crc.crc)


def _with_quirk(record: bytes) -> bytes:
    """A record whose frame carries the CRC of its untruncated payload (as QGroundControl logs rust-mavlink's)."""
    frame = record[_STAMP:]
    end = _HEADER + frame[1]
    return record[:_STAMP] + frame[:end] + struct.pack("<H", _untruncated_crc(frame))


def _record(time_us: int, message: Message) -> bytes:
    return encode_records([(time_us, message)])


def _mixed_log(quirked: set[int], n: int = 30) -> tuple[bytes, list[bytes]]:
    """A log of sonar frames (those in `quirked` with the quirk) between autopilot heartbeats."""
    parts = []
    for k in range(n):
        t = T0_US + k * 200_000
        sonar = _record(t, _sonar(k))
        parts.append(_with_quirk(sonar) if k in quirked else sonar)
        parts.append(
            _record(t + 100_000, Message("HEARTBEAT", {"type": 12, "autopilot": 3, "custom_mode": k}))
        )
    return b"".join(parts), parts


def _decode(data: bytes):  # type: ignore[no-untyped-def]
    return decode_tlog(np.frombuffer(data, np.uint8), "mem")


def test_quirk_matches_the_crc_a_real_rust_mavlink_sender_computed() -> None:
    # A DISTANCE_SENSOR frame captured from BlueOS's rust-mavlink sender (sequence 0x3b), sent
    # untruncated (39 bytes), ended in CRC 0x1af8; logged truncated, it must still match it.
    record = _record(T0_US, _sonar(0))
    frame = record[_STAMP:]
    assert frame[1] == 22  # pymavlink truncated the 17 trailing zero bytes
    header = bytes([0xFD, 22, 0, 0, 0x3B, 1, 194, 0x84, 0, 0])
    assert _untruncated_crc(header + frame[_HEADER : _HEADER + 22]) == 0x1AF8


def test_quirk_frames_are_read_and_counted_per_sender_not_as_damage() -> None:
    quirked = set(range(0, 30, 2))
    data, _ = _mixed_log(quirked)
    tlog = _decode(data)
    clean = _decode(_mixed_log(set())[0])
    assert tlog.report.bad_crc == 0 and tlog.report.bytes_skipped == 0 and not tlog.report.damaged
    assert tlog.report.sender_crc_quirk == {"sys1/comp194": {"DISTANCE_SENSOR": len(quirked)}}
    ours, reference = tlog.get("DISTANCE_SENSOR"), clean.get("DISTANCE_SENSOR")
    assert ours is not None and reference is not None
    assert np.array_equal(ours.values, reference.values) and np.array_equal(ours.time_us, reference.time_us)
    assert ours["current_distance"].tolist() == [2325 + k for k in range(30)]
    assert set(ours.compid.tolist()) == {194}
    assert clean.report.sender_crc_quirk == {}


@pytest.mark.parametrize("byte", [_HEADER, _HEADER + 8, _HEADER + 21])
def test_a_flipped_payload_bit_in_a_quirk_frame_is_still_damage(byte: int) -> None:
    quirked = set(range(30))
    _, parts = _mixed_log(quirked)
    damaged_index = 2 * 7  # the eighth sonar record
    bad = bytearray(parts[damaged_index])
    bad[_STAMP + byte] ^= 0x04
    damaged = b"".join([*parts[:damaged_index], bytes(bad), *parts[damaged_index + 1 :]])
    tlog = _decode(damaged)
    assert tlog.report.bad_crc == 1
    assert tlog.report.bytes_skipped == len(bad)
    assert tlog.report.sender_crc_quirk == {"sys1/comp194": {"DISTANCE_SENSOR": 29}}
    table = tlog.get("DISTANCE_SENSOR")
    assert table is not None and len(table) == 29
    assert 2325 + 7 not in table["current_distance"].tolist()
    heartbeat = tlog.get("HEARTBEAT")
    assert heartbeat is not None and len(heartbeat) == 30


def test_an_untruncated_frame_with_a_wrong_crc_is_damage() -> None:
    # A frame already at its full length has no other computation to match.
    message = Message("HEARTBEAT", {"type": 12, "autopilot": 3, "custom_mode": 7, "mavlink_version": 3})
    record = bytearray(_record(T0_US, message))
    assert record[_STAMP + 1] == ardupilotmega().layout("HEARTBEAT").wire_length
    record[-1] ^= 0x01
    quirk = _with_quirk(_record(T0_US + 1, _sonar(0)))
    tlog = _decode(bytes(record) + quirk)
    assert tlog.report.bad_crc == 1
    assert tlog.report.sender_crc_quirk == {"sys1/comp194": {"DISTANCE_SENSOR": 1}}


def test_ingest_reads_quirk_frames_as_a_note_that_strict_accepts(tmp_path: Path) -> None:
    parts = []
    for k in range(20):
        t = T0_US + k * 200_000
        fix = {"time_boot_ms": k * 200, "lat": 483_861_000 + 10 * k, "lon": -1_246_306_000}
        parts.append(_record(t, Message("GLOBAL_POSITION_INT", fix)))
        reading = {"time_boot_ms": k * 200 + 50, "press_abs": 1013.0, "temperature": 1250 + k}
        parts.append(_record(t + 50_000, Message("SCALED_PRESSURE2", reading)))
        parts.append(_with_quirk(_record(t + 80_000, _sonar(k))))
    log = tmp_path / "dive.tlog"
    log.write_bytes(b"".join(parts))
    result = ingest([log], tmp_path / "out", IngestOptions(strict=True))
    assert len(result.samples) == 20 and result.warnings == []
    (note,) = result.notes
    assert note == (
        f"{log}: sender CRC quirk: 20 frames from sys1/comp194 (DISTANCE_SENSOR 20) read as intact: "
        "their CRC covers the payload before its trailing zeros were cut"
    )
    report = json.loads((tmp_path / "out" / "ingest.json").read_text())
    assert report["notes"] == [note]
    assert report["files"][0]["report"]["sender_crc_quirk"] == {"sys1/comp194": {"DISTANCE_SENSOR": 20}}
    assert report["files"][0]["report"]["bad_crc"] == 0


def test_the_sonar_gives_altitude_and_water_depth(tmp_path: Path) -> None:
    parts = []
    for k in range(20):
        t = T0_US + k * 200_000
        fix = {"time_boot_ms": k * 200, "lat": 483_861_000 + 10 * k, "lon": -1_246_306_000}
        parts.append(_record(t, Message("GLOBAL_POSITION_INT", fix)))
        # 1013.25 hPa at the surface, then 2 m down in fresh water.
        press = 1013.25 + (2.0 if k else 0.0) * 997.0 * 9.80665 / 100.0
        reading = {"time_boot_ms": k * 200 + 50, "press_abs": press, "temperature": 1250 + k}
        parts.append(_record(t + 50_000, Message("SCALED_PRESSURE2", reading)))
        parts.append(_with_quirk(_record(t + 80_000, _sonar(k, distance_cm=500))))
        forward = Message("DISTANCE_SENSOR", {**_sonar(k).fields, "orientation": 0, "current_distance": 90})
        parts.append(_record(t + 90_000, forward))
    log = tmp_path / "dive.tlog"
    log.write_bytes(b"".join(parts))
    options = IngestOptions(variables=(parse_variable("altitude_m"), parse_variable("water_depth_m")))
    samples = ingest([log], tmp_path / "out", options).samples
    k = (samples["time_ns"].to_numpy() // 1000 - T0_US - 80_000) // 200_000
    expected_m = (500 + k) / 100.0  # the downward sonar only: the forward sensor's 0.9 m never shows
    altitude = samples["altitude_m"].notna().to_numpy()
    assert altitude.sum() == 20
    assert samples["altitude_m"].to_numpy()[altitude] == pytest.approx(expected_m[altitude])
    depth = samples["water_depth_m"].notna().to_numpy()
    assert depth.sum() == 20 and (samples["depth_m"].to_numpy()[depth][1:] > 1.9).all()
    water = samples["water_depth_m"].to_numpy()[depth]
    assert water == pytest.approx(samples["depth_m"].to_numpy()[depth] + expected_m[depth])
