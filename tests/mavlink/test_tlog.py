"""The tlog reader: exact against pymavlink, tolerant of damage, and safe on any bytes."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from unittest.mock import patch

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from uwmarl_cli.errors import InputError, LogFormatError, UwmarlError
from uwmarl_cli.mavlink import tlog as tlog_module
from uwmarl_cli.mavlink._dialect import ardupilotmega
from uwmarl_cli.mavlink._scan import crc_rows
from uwmarl_cli.mavlink.tlog import Tlog, decode_tlog, read_tlog
from uwmarl_cli.mavlink.writer import Message, encode_records

T0_US = 1_563_285_600_000_000  # 2019-07-16 14:00 UTC


def _messages(n: int, sysid: int = 1) -> list[tuple[int, Message]]:
    """A small, varied stream: every value differs so a misplaced frame cannot go unnoticed."""
    out: list[tuple[int, Message]] = []
    for k in range(n):
        t = T0_US + k * 100_000
        kind = k % 3
        if kind == 0:
            msg = Message(
                "SCALED_PRESSURE2",
                {"time_boot_ms": k, "press_abs": 1013.0 + k / 7, "temperature": 2830 + k},
                system_id=sysid,
            )
        elif kind == 1:
            msg = Message(
                "GLOBAL_POSITION_INT",
                {"time_boot_ms": k, "lat": 405_200_000 + k, "lon": -745_300_000 - k, "hdg": k % 36000},
                system_id=sysid,
            )
        else:
            msg = Message("HEARTBEAT", {"type": 12, "autopilot": 3, "custom_mode": k}, system_id=sysid)
        out.append((t, msg))
    return out


def _pymavlink_messages(path: Path) -> dict[str, list]:
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    found: dict[str, list] = {}
    while (msg := conn.recv_match()) is not None:
        if msg.get_type() != "BAD_DATA":
            found.setdefault(msg.get_type(), []).append(msg)
    return found


def _assert_equal_to_pymavlink(path: Path) -> None:
    oracle = _pymavlink_messages(path)
    ours = read_tlog(path).messages
    assert set(ours) == set(oracle)
    for name, msgs in oracle.items():
        table = ours[name]
        assert len(table) == len(msgs), name
        assert np.array_equal(table.time_us, [round(m._timestamp * 1e6) for m in msgs]), name
        for fname in msgs[0].get_fieldnames():
            column = table[fname]
            expected = [getattr(m, fname) for m in msgs]
            if column.dtype.kind == "S":
                got = [v.split(b"\0", 1)[0].decode("ascii", "replace") for v in column]
                assert got == expected, (name, fname)
            else:
                assert np.array_equal(column, np.array(expected, dtype=column.dtype), equal_nan=True), (
                    name,
                    fname,
                )


@pytest.mark.parametrize("name", ["ardusub-small.tlog", "sitl-quadplane-mavlink1.tlog"])
def test_every_frame_and_value_equals_pymavlink_on_real_logs(real_logs: Path, name: str) -> None:
    _assert_equal_to_pymavlink(real_logs / name)


def test_real_ardusub_log_reports_its_bad_frames(real_logs: Path) -> None:
    report = read_tlog(real_logs / "ardusub-small.tlog").report
    assert report.bad_crc == 4
    assert report.frames == 35_912
    assert report.bytes_skipped > 0 and report.truncated_tail_bytes == 0


def test_stray_bytes_after_the_only_frame_are_skipped_and_counted(real_logs: Path) -> None:
    tlog = read_tlog(real_logs / "one-frame-plus-stray-bytes.tlog")
    assert tlog.report.frames == 1
    assert tlog.report.frames_by_type == {"BATTERY_STATUS": 1}
    assert tlog.report.bytes_skipped == 70 - 56
    assert tlog.get("BATTERY_STATUS")["voltages"][0][0] == 12587


@pytest.mark.parametrize("version", [1, 2])
def test_generated_logs_equal_pymavlink(tmp_path: Path, version: int) -> None:
    path = tmp_path / "gen.tlog"
    path.write_bytes(encode_records(_messages(60), mavlink_version=version))
    _assert_equal_to_pymavlink(path)


def test_truncated_payload_is_zero_padded(tmp_path: Path) -> None:
    # MAVLink 2 drops trailing zero bytes: temperature_press_diff = 0 ends the payload early.
    msg = Message("SCALED_PRESSURE2", {"time_boot_ms": 1, "press_abs": 1010.5, "temperature": 0})
    data = encode_records([(T0_US, msg)])
    assert data[9] < 16  # payload length byte: shorter than the 16-byte wire layout
    table = decode_tlog(np.frombuffer(data, np.uint8), "mem").get("SCALED_PRESSURE2")
    assert table is not None
    assert table["press_abs"][0] == np.float32(1010.5)
    assert table["temperature"][0] == 0 and table["temperature_press_diff"][0] == 0


def test_signed_frames_are_read(tmp_path: Path) -> None:
    path = tmp_path / "signed.tlog"
    path.write_bytes(encode_records(_messages(9), signing_key=bytes(range(32))))
    assert path.read_bytes()[10] & 0x01  # incompat flag: signed
    _assert_equal_to_pymavlink(path)


def _record_bytes(records: list[tuple[int, Message]]) -> list[bytes]:
    return [encode_records([r]) for r in records]


def _times_by_type(data: bytes) -> dict[str, list[int]]:
    tlog = decode_tlog(np.frombuffer(data, np.uint8), "mem")
    return {name: table.time_us.tolist() for name, table in tlog.messages.items()}


def test_garbage_between_records_never_costs_a_valid_frame() -> None:
    rng = np.random.default_rng(7)
    parts = _record_bytes(_messages(90))
    clean = b"".join(parts)
    damaged = bytearray()
    garbage = 0
    for k, part in enumerate(parts):
        if k % 4 == 0:
            junk = rng.integers(0, 256, rng.integers(1, 40)).astype(np.uint8).tobytes()
            junk += b"\xfd\xfe"  # magic bytes inside garbage must not derail the resync
            damaged += junk
            garbage += len(junk)
        damaged += part
    tlog = decode_tlog(np.frombuffer(bytes(damaged), np.uint8), "mem")
    assert _times_by_type(bytes(damaged)) == _times_by_type(clean)
    assert tlog.report.bytes_skipped == garbage
    assert tlog.report.frames == len(parts)


def test_bit_flipped_frames_are_counted_and_their_neighbours_kept() -> None:
    parts = _record_bytes(_messages(60))
    flipped = {5, 6, 31, 59}
    damaged = bytearray()
    for k, part in enumerate(parts):
        part = bytearray(part)
        if k in flipped:
            part[8 + 10 + 2] ^= 0x10  # a payload byte: the CRC no longer matches
        damaged += part
    tlog = decode_tlog(np.frombuffer(bytes(damaged), np.uint8), "mem")
    assert tlog.report.bad_crc == len(flipped)
    assert tlog.report.frames == len(parts) - len(flipped)
    assert tlog.report.bytes_skipped == sum(len(parts[k]) for k in flipped)
    expected = _times_by_type(b"".join(p for k, p in enumerate(parts) if k not in flipped))
    assert _times_by_type(bytes(damaged)) == expected


@pytest.mark.parametrize("cut", [1, 7, 8, 9, 15, 20])
def test_cut_off_last_record_is_reported_as_truncated_tail(cut: int) -> None:
    parts = _record_bytes(_messages(10))
    data = b"".join(parts)[:-cut]
    report = decode_tlog(np.frombuffer(data, np.uint8), "mem").report
    assert report.frames == len(parts) - 1
    assert report.truncated_tail_bytes == len(parts[-1]) - cut
    assert report.bytes_skipped == 0


def test_missing_empty_and_foreign_files_raise_the_projects_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        read_tlog(tmp_path / "absent.tlog")
    (tmp_path / "empty.tlog").write_bytes(b"")
    with pytest.raises(LogFormatError, match="empty file"):
        read_tlog(tmp_path / "empty.tlog")
    (tmp_path / "notes.tlog").write_text("depth 3 m, water 28.9 C\n" * 50)
    with pytest.raises(LogFormatError, match="no valid MAVLink frame"):
        read_tlog(tmp_path / "notes.tlog")


_CLEAN = b"".join(_record_bytes(_messages(24)))


@settings(max_examples=150, deadline=2000, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=4096))
def test_arbitrary_bytes_raise_only_the_projects_error(data: bytes) -> None:
    try:
        tlog = decode_tlog(np.frombuffer(data, np.uint8), "fuzz")
    except UwmarlError:
        return
    assert tlog.report.frames >= 1
    assert tlog.report.bytes_skipped + tlog.report.truncated_tail_bytes <= len(data)


@settings(max_examples=150, deadline=2000)
@given(
    st.lists(
        st.tuples(
            st.integers(0, len(_CLEAN) - 1),
            st.sampled_from(["flip", "insert", "delete"]),
            st.binary(min_size=1, max_size=16),
        ),
        min_size=1,
        max_size=6,
    )
)
def test_mutated_logs_keep_every_untouched_record(mutations: list[tuple[int, str, bytes]]) -> None:
    # Keep mutations apart so each touches only its own bytes of the original.
    apart: list[tuple[int, str, bytes]] = []
    for offset, kind, payload in sorted(mutations):
        if not apart or offset > apart[-1][0] + len(apart[-1][2]):
            apart.append((offset, kind, payload))
    mutations = apart
    data = bytearray(_CLEAN)
    for offset, kind, payload in sorted(mutations, reverse=True):
        if kind == "flip":
            data[offset] ^= payload[0] | 1
        elif kind == "insert":
            data[offset:offset] = payload
        else:
            del data[offset : offset + len(payload)]
    tlog = decode_tlog(np.frombuffer(bytes(data), np.uint8), "fuzz")
    parts = _record_bytes(_messages(24))
    starts = np.cumsum([0, *map(len, parts)])
    touched = set()
    for offset, kind, payload in mutations:
        end = offset + (len(payload) if kind == "delete" else 1)
        touched.update(k for k in range(len(parts)) if offset < starts[k + 1] and end > starts[k])
    assert tlog.report.frames >= len(parts) - len(touched)


def test_a_long_log_is_read_a_window_at_a_time(tmp_path: Path) -> None:
    size = 48 << 20
    path = tmp_path / "noise.tlog"
    noise = np.random.default_rng(1).integers(0, 256, size, dtype=np.uint8).tobytes()
    path.write_bytes(_CLEAN + noise + _CLEAN)
    probe = (
        "import resource, sys\n"
        "from uwmarl_cli.mavlink.tlog import read_tlog\n"
        f"read_tlog({str(tmp_path / 'warm.tlog')!r})\n"
        "before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        f"tlog = read_tlog({str(path)!r})\n"
        "after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "print(tlog.report.frames, (after - before) * 1024)\n"
    )
    (tmp_path / "warm.tlog").write_bytes(_CLEAN)
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    frames, grown = (int(x) for x in out.split())
    assert frames == 2 * 24
    # A window of the file and the scanner's index arrays for it, not the file.
    assert grown <= 3 * tlog_module.WINDOW_BYTES < size


def _same_tlog(a: Tlog, b: Tlog) -> None:
    assert a.report == b.report
    assert list(a.messages) == list(b.messages)
    for name, table in a.messages.items():
        other = b.messages[name]
        for column in ("time_us", "sysid", "compid"):
            np.testing.assert_array_equal(getattr(table, column), getattr(other, column), err_msg=name)
        assert table.values.tobytes() == other.values.tobytes(), name


@settings(max_examples=100, deadline=4000)
@given(
    st.lists(
        st.tuples(st.integers(0, 2 * len(_CLEAN) - 1), st.binary(min_size=1, max_size=400)),
        max_size=5,
    ),
    st.integers(1, 3000),
    st.integers(0, 40),
)
def test_windows_of_any_size_read_exactly_what_one_window_reads(
    inserts: list[tuple[int, bytes]], window: int, cut: int
) -> None:
    # Garbage anywhere, frames straddling window edges, a cut-off tail: the windows change nothing.
    data = bytearray(_CLEAN + _CLEAN)
    for offset, payload in sorted(inserts, reverse=True):
        data[offset:offset] = payload
    buf = np.frombuffer(bytes(data[: len(data) - cut]), np.uint8)
    whole = decode_tlog(buf, "whole")
    with patch.object(tlog_module, "WINDOW_BYTES", window):
        _same_tlog(decode_tlog(buf, "whole"), whole)


def test_damaged_timestamp_drops_its_record_but_a_clock_jump_is_kept() -> None:
    parts = [bytearray(p) for p in _record_bytes(_messages(12))]
    parts[4][0] ^= 0x01  # one record's timestamp thrown 2**56 µs away
    damaged = decode_tlog(np.frombuffer(b"".join(parts), np.uint8), "mem").report
    assert damaged.bad_timestamps == 1 and damaged.frames == 11
    jump = 400 * 24 * 3600 * 1_000_000  # the ground station's clock set forward 400 days
    shifted = [(t + (jump if k >= 6 else 0), m) for k, (t, m) in enumerate(_messages(12))]
    tlog = decode_tlog(np.frombuffer(encode_records(shifted), np.uint8), "mem")
    assert tlog.report.bad_timestamps == 0 and tlog.report.frames == 12


def test_frames_with_undefined_incompat_flags_are_refused_like_pymavlink() -> None:
    parts = [bytearray(p) for p in _record_bytes(_messages(6))]
    frame = parts[2][8:]
    frame[2] |= 0x02  # an incompatibility flag MAVLink 2 does not define, under a valid CRC
    end = 10 + frame[1]
    msgid = frame[7] | frame[8] << 8 | frame[9] << 16
    crc = int(
        crc_rows(
            np.frombuffer(bytes(frame), np.uint8)[None, :],
            np.array([end]),
            ardupilotmega().by_id[msgid].crc_extra,
        )[0]
    )
    frame[end : end + 2] = crc.to_bytes(2, "little")
    parts[2][8:] = frame
    report = decode_tlog(np.frombuffer(b"".join(parts), np.uint8), "mem").report
    assert report.frames == 5
    assert report.bytes_skipped == len(parts[2])


def test_a_log_cut_short_while_it_is_read_reads_as_the_bytes_that_are_left() -> None:
    # A file truncated between its size's read and its bytes' (a recorder rotating it, say).
    data = np.frombuffer(_CLEAN * 3, np.uint8)
    cut = 2 * len(_CLEAN) + 37

    def window(start: int, end: int) -> np.ndarray:
        return data[start : min(end, cut)]

    with patch.object(tlog_module, "WINDOW_BYTES", 500):
        shrunk = tlog_module._decode(window, data.size, "log", None)
    _same_tlog(shrunk, decode_tlog(data[:cut], "log"))
    assert shrunk.report.bytes_total == cut and shrunk.report.frames == 2 * 24 + 1
