"""The tlog writer: pymavlink reads back what was written, and the bulk encoder gives pymavlink's bytes."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil
from pymavlink.dialects.v10 import ardupilotmega as v10
from pymavlink.dialects.v20 import ardupilotmega as v20

from uwmarl_cli.errors import ConfigError
from uwmarl_cli.mavlink.writer import Message, Stream, encode_records, encode_streams, write_tlog

T0_US = 1_563_285_600_000_000  # 2019-07-16 14:00 UTC


def _read(path: Path) -> list[Any]:
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    out = []
    while (msg := conn.recv_match()) is not None:
        out.append(msg)
    return out


def _varied_records() -> list[tuple[int, Message]]:
    return [
        (T0_US, Message("HEARTBEAT", {"type": 12, "autopilot": 3, "base_mode": 209, "custom_mode": 19})),
        (
            T0_US + 100_000,
            Message("SCALED_PRESSURE2", {"time_boot_ms": 412_000, "press_abs": 1028.1, "temperature": 2893}),
        ),
        (
            T0_US + 150_000,
            Message("NAMED_VALUE_FLOAT", {"time_boot_ms": 412_050, "name": "CamTilt", "value": 0.25}),
        ),
        (
            T0_US + 200_000,
            Message(
                "BATTERY_STATUS",
                {"voltages": [16100] + [65535] * 9, "current_battery": 310, "battery_remaining": 87},
                system_id=2,
            ),
        ),
        (
            T0_US + 300_000,
            Message(
                "GPS_RAW_INT",
                {"time_usec": 412_100_000, "fix_type": 3, "lat": 405_201_234, "lon": -745_304_321},
            ),
        ),
    ]


@pytest.mark.parametrize("version", [2, 1])
def test_pymavlink_reads_back_every_value_and_timestamp(tmp_path: Path, version: int) -> None:
    records = _varied_records()
    path = tmp_path / "small.tlog"
    write_tlog(path, records, mavlink_version=version)
    got = _read(path)
    assert [m.get_type() for m in got] == [r[1].name for r in records]
    for (time_us, sent), msg in zip(records, got, strict=True):
        assert round(msg._timestamp * 1e6) == time_us
        assert msg.get_srcSystem() == sent.system_id
        for name, value in sent.fields.items():
            expected = np.float32(value) if isinstance(value, float) else value
            assert getattr(msg, name) == expected, name
    first = got[0].get_header()
    assert (first.mlen, got[0].get_msgbuf()[0]) == ((7, 0xFD) if version == 2 else (9, 0xFE))


def test_mavlink2_drops_trailing_zero_bytes_and_pymavlink_pads_them_back(tmp_path: Path) -> None:
    path = tmp_path / "zeros.tlog"
    write_tlog(path, [(T0_US, Message("GPS_RAW_INT", {"time_usec": 1, "fix_type": 0}))])
    data = path.read_bytes()
    assert data[8] == 0xFD
    assert data[9] == 1  # only the first byte of time_usec is non-zero
    (msg,) = _read(path)
    assert (msg.time_usec, msg.fix_type, msg.lat) == (1, 0, 0)


def test_mavlink1_frames_leave_out_extension_fields(tmp_path: Path) -> None:
    path = tmp_path / "v1.tlog"
    fields = {"time_usec": 5, "fix_type": 3, "alt_ellipsoid": 12_000}
    write_tlog(path, [(T0_US, Message("GPS_RAW_INT", fields))], mavlink_version=1)
    data = path.read_bytes()
    assert data[8] == 0xFE
    assert data[9] == v10.MAVLink_gps_raw_int_message.unpacker.size
    (msg,) = _read(path)
    assert (msg.time_usec, msg.fix_type) == (5, 3)


def test_raw_bytes_are_written_verbatim_between_records(tmp_path: Path) -> None:
    frame_only = encode_records([(T0_US, Message("HEARTBEAT", {"type": 12}))])
    garbage = b"\xfd\x09junk"
    path = tmp_path / "garbage.tlog"
    write_tlog(path, [(T0_US, Message("HEARTBEAT", {"type": 12})), (0, garbage)])
    assert path.read_bytes() == frame_only + garbage


def test_sequence_numbers_count_per_sender_and_wrap_at_256(tmp_path: Path) -> None:
    records = [(T0_US + k, Message("HEARTBEAT", system_id=1 + k % 2)) for k in range(600)]
    path = tmp_path / "seq.tlog"
    write_tlog(path, records)
    got = _read(path)
    for sysid in (1, 2):
        seqs = [m.get_seq() for m in got if m.get_srcSystem() == sysid]
        assert seqs == [k % 256 for k in range(300)]


def test_signed_frames_verify_only_with_the_key() -> None:
    key = bytes(range(32))
    data = encode_records(_varied_records(), signing_key=key)
    good = v20.MAVLink(None)
    good.signing.secret_key = key
    wrong = v20.MAVLink(None)
    wrong.signing.secret_key = bytes(32)
    raw = _strip_timestamps(data)
    ok = good.parse_buffer(raw) or []
    assert [m.get_type() for m in ok] == [r[1].name for r in _varied_records()]
    assert all(m._signed for m in ok)
    with pytest.raises(v20.MAVError, match="Invalid signature"):
        wrong.parse_buffer(raw)


def _strip_timestamps(data: bytes) -> bytes:
    """Frames only, for feeding a bare MAVLink parser: drop each record's 8-byte timestamp."""
    out = bytearray()
    p = 0
    while p < len(data):
        length = data[p + 9] + 12 + (13 if data[p + 10] & 1 else 0)
        out += data[p + 8 : p + 8 + length]
        p += 8 + length
    return bytes(out)


@pytest.mark.parametrize(
    ("message", "problem"),
    [
        (Message("NOT_A_MESSAGE"), "NOT_A_MESSAGE: no such message"),
        (Message("HEARTBEAT", {"colour": 1}), "HEARTBEAT: no field(s) ['colour']"),
        (Message("HEARTBEAT", {"type": 300}), "HEARTBEAT: cannot encode"),
    ],
)
def test_bad_messages_raise_config_error_naming_the_message(message: Message, problem: str) -> None:
    with pytest.raises(ConfigError, match=re.escape(problem)):
        encode_records([(T0_US, message)])


# ---- the bulk encoder -------------------------------------------------------------------------

_V2_NAMES = sorted(cls.msgname for cls in v20.mavlink_map.values())
_V1_NAMES = sorted(cls.msgname for cls in v10.mavlink_map.values())


def _random_fields(cls: Any, rng: np.random.Generator, n: int) -> dict[str, Any]:
    """Random values for every field of a message class, `n` frames, with some zeros to truncate."""
    fields: dict[str, Any] = {}
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        k = lengths[name]
        shape = (n, k) if k and ftype != "char" else (n,)
        if ftype == "char":
            letters = rng.integers(ord("a"), ord("z") + 1, (n, k or 1), dtype=np.uint8)
            cut = rng.integers(0, (k or 1) + 1, n)
            fields[name] = np.array([bytes(row[:c]) for row, c in zip(letters, cut, strict=True)])
        elif ftype in ("float", "double"):
            fields[name] = rng.normal(0, 1e3, shape) * rng.integers(0, 2, shape)
        else:
            info = np.iinfo(ftype.split("_t")[0] if "_t" in ftype else ftype)
            values = rng.integers(info.min, info.max, shape, endpoint=True, dtype=info.dtype)
            fields[name] = values * rng.integers(0, 2, shape, dtype=info.dtype)
    return fields


def _one_by_one(streams: list[Stream], version: int) -> bytes:
    """The same frames through pymavlink, one message at a time, in the bulk encoder's record order."""
    records = []
    for index, s in enumerate(streams):
        for i, t in enumerate(s.time_us):
            fields = {k: (v[i].tolist() if np.ndim(v) else v) for k, v in s.fields.items()}
            records.append((int(t), index, Message(s.name, fields, s.system_id, s.component_id)))
    records.sort(key=lambda r: (r[0], r[1]))
    return encode_records([(t, m) for t, _, m in records], mavlink_version=version)


@settings(max_examples=25, deadline=None)
@given(data=st.data(), seed=st.integers(0, 2**32 - 1), version=st.sampled_from([1, 2]))
def test_bulk_encoding_gives_pymavlink_bytes(data: st.DataObject, seed: int, version: int) -> None:
    names = data.draw(
        st.lists(st.sampled_from(_V2_NAMES if version == 2 else _V1_NAMES), min_size=1, max_size=4)
    )
    rng = np.random.default_rng(seed)
    module = v20 if version == 2 else v10
    streams = []
    for k, name in enumerate(names):
        cls = module.mavlink_map[getattr(module, f"MAVLINK_MSG_ID_{name}")]
        n = int(rng.integers(1, 6))
        times = T0_US + np.sort(rng.integers(0, 50, n))  # ties across streams on purpose
        streams.append(Stream(name, times, _random_fields(cls, rng, n), 1 + k % 2, 1))
    encoded = encode_streams(streams, mavlink_version=version)
    assert encoded.data == _one_by_one(streams, version)
    assert int(encoded.length.sum()) == len(encoded.data)
    assert np.array_equal(np.sort(encoded.time_us), encoded.time_us)


def test_bulk_encoding_of_a_message_only_mavlink2_has() -> None:
    stream = Stream("PARAM_EXT_VALUE", np.array([T0_US]), {})
    assert encode_streams([stream]).frame_counts() == {"PARAM_EXT_VALUE": 1}
    with pytest.raises(ConfigError, match="PARAM_EXT_VALUE: message id 322 does not exist in MAVLink 1"):
        encode_streams([stream], mavlink_version=1)


@pytest.mark.parametrize(
    ("fields", "problem"),
    [
        ({"custom_mode": np.array([1.5])}, r"HEARTBEAT.custom_mode: needs integers"),
        ({"type": np.array([256])}, r"HEARTBEAT.type: values outside uint8 range"),
        ({"colour": 1}, r"HEARTBEAT: no field\(s\) \['colour'\]"),
    ],
)
def test_bulk_encoding_refuses_values_a_field_cannot_hold(fields: dict[str, Any], problem: str) -> None:
    with pytest.raises(ConfigError, match=problem):
        encode_streams([Stream("HEARTBEAT", np.array([T0_US]), fields)])


def test_bulk_encoding_refuses_names_that_do_not_fit_a_char_field() -> None:
    stream = Stream("NAMED_VALUE_FLOAT", np.array([T0_US]), {"name": np.array(["ElevenChars"])})
    with pytest.raises(
        ConfigError, match=re.escape("NAMED_VALUE_FLOAT.name: strings longer than 10 characters")
    ):
        encode_streams([stream])
