"""BlueOS recorder MCAP ingest: raw frames decoded as a tlog's, JSON when the frames are not there."""

from __future__ import annotations

import io
import json
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest

from uwmarl_cli.errors import LogFormatError
from uwmarl_cli.ingest import IngestOptions, ingest, parse_variable, read_file
from uwmarl_cli.ingest.mcap_writer import RAW_ENCODING, RAW_TOPIC, encode_recorder_mcap, write_recorder_mcap
from uwmarl_cli.mavlink.writer import Message, write_tlog

T0_NS = 1_563_285_600_000_000_000  # 2019-07-16 14:00:00 UTC
ARMINGS = (T0_NS, T0_NS + 60_000_000_000)  # armed at 14:00:00 and again at 14:01:00
OPTIONS = IngestOptions(
    variables=(
        parse_variable("temperature_c"),
        parse_variable("do_mg_l=NAMED_VALUE_FLOAT:DO"),
        # An extension field (MAVLink 2 only): the temperature of the differential pressure sensor.
        parse_variable("diff_temperature_c=SCALED_PRESSURE2.temperature_press_diff"),
    )
)


def _armed(t0_ns: int, n: int, k0: int) -> list[tuple[int, Message]]:
    """`n` steps of 50 ms while armed: 10 Hz position, 20 Hz Bar30 and a DO sensor; every value differs.

    Each arming starts at the surface (depth is measured per file from its lowest pressure).
    """
    out: list[tuple[int, Message]] = []
    for j in range(n):
        k = k0 + j
        t = t0_ns + j * 50_000_000
        if j % 2 == 0:
            position = {"lat": 405_200_000 + 13 * k, "lon": -745_300_000 - 7 * k, "time_boot_ms": 50 * k}
            out.append((t, Message("GLOBAL_POSITION_INT", position)))
            out.append((t + 1_000, Message("HEARTBEAT", {"type": 12, "autopilot": 3, "base_mode": 209})))
        pressure = {
            "press_abs": 1013.0 + j / 4,
            "temperature": 1200 + k,
            "temperature_press_diff": 2400 - k,
            "time_boot_ms": 50 * k,
        }
        out.append((t + 2_000, Message("SCALED_PRESSURE2", pressure)))
        out.append((t + 3_000, Message("NAMED_VALUE_FLOAT", {"name": "DO", "value": 7.0 + k / 100})))
    return out


def _dive() -> list[list[tuple[int, Message]]]:
    """The messages of each arming of one dive."""
    return [_armed(ARMINGS[0], 60, 0), _armed(ARMINGS[1], 40, 60)]


def _file_name(t0_ns: int) -> str:
    """The name the recorder gives the file it opens when the vehicle arms."""
    return pd.Timestamp(t0_ns, unit="ns").strftime("recorder_%Y%m%d_%H%M%S.mcap")


def _record(folder: Path, raw: bool = True, json_extensions: bool = True) -> list[Path]:
    folder.mkdir()
    paths = []
    for records in _dive():
        path = folder / _file_name(records[0][0])
        write_recorder_mcap(path, records, raw=raw, json_extensions=json_extensions)
        paths.append(path)
    return paths


def _tlog_of_the_dive(path: Path) -> Path:
    write_tlog(path, [(t // 1000, m) for records in _dive() for t, m in records])
    return path


def _comparable(samples: pd.DataFrame) -> pd.DataFrame:
    return samples.drop(columns=["vehicle", "source_file"]).reset_index(drop=True)


def test_a_dive_recorded_in_two_armings_gives_its_tlogs_samples_bit_for_bit(tmp_path: Path) -> None:
    _record(tmp_path / "recorder")
    from_mcap = ingest([tmp_path / "recorder"], tmp_path / "a", OPTIONS)
    from_tlog = ingest([_tlog_of_the_dive(tmp_path / "dive.tlog")], tmp_path / "b", OPTIONS)
    assert len(from_mcap.samples) == 3 * 100  # per 50 ms step: a temperature, a DO and a differential reading
    pd.testing.assert_frame_equal(
        _comparable(from_mcap.samples), _comparable(from_tlog.samples), check_exact=True
    )
    # The two files of the dive are one vehicle, named after the first.
    assert set(from_mcap.samples["vehicle"]) == {"sys1@recorder_20190716_140000.mcap"}
    files = from_mcap.report["files"]
    assert [f["format"] for f in files] == ["blueos-mcap", "blueos-mcap"]
    assert {frm for f in files for frm in f["report"]["decoded_from"].values()} == {RAW_TOPIC}
    assert from_mcap.warnings == []


def test_without_the_raw_channel_the_json_gives_the_same_samples(tmp_path: Path) -> None:
    _record(tmp_path / "recorder", raw=False)
    options = IngestOptions(variables=OPTIONS.variables[:2])
    from_mcap = ingest([tmp_path / "recorder"], tmp_path / "a", options)
    from_tlog = ingest([_tlog_of_the_dive(tmp_path / "dive.tlog")], tmp_path / "b", options)
    pd.testing.assert_frame_equal(
        _comparable(from_mcap.samples), _comparable(from_tlog.samples), check_exact=True
    )
    files = from_mcap.report["files"]
    assert {frm for f in files for frm in f["report"]["decoded_from"].values()} == {"json"}


def test_an_extension_field_the_json_lacks_is_read_from_the_raw_frames(tmp_path: Path) -> None:
    first, _ = _record(tmp_path / "recorder", json_extensions=False)
    from mcap.reader import make_reader

    with first.open("rb") as fh:
        reader = make_reader(fh)
        _, channel, message = next(reader.iter_messages(topics=["mavlink/1/1/SCALED_PRESSURE2"]))
        (_, raw_channel, _) = next(reader.iter_messages(topics=[RAW_TOPIC]))
    assert "temperature_press_diff" not in json.loads(message.data)["message"]
    assert (channel.message_encoding, raw_channel.message_encoding, raw_channel.schema_id) == (
        "json",
        RAW_ENCODING,
        0,
    )
    from_mcap = ingest([tmp_path / "recorder"], tmp_path / "a", OPTIONS)
    from_tlog = ingest([_tlog_of_the_dive(tmp_path / "dive.tlog")], tmp_path / "b", OPTIONS)
    pd.testing.assert_frame_equal(
        _comparable(from_mcap.samples), _comparable(from_tlog.samples), check_exact=True
    )
    assert from_mcap.samples["diff_temperature_c"].dropna().iloc[:2].tolist() == pytest.approx([24.0, 23.99])


def test_firehose_and_field_keys_are_counted_but_never_decoded(tmp_path: Path) -> None:
    first, _ = _record(tmp_path / "recorder")
    result = read_file(first, IngestOptions())
    channels = result.report["topics"]
    # Per type its own key; HEARTBEAT's four enum and bitmask fields theirs; the firehose; the raw frames.
    assert channels == 4 + 4 + 2
    assert result.contents["HEARTBEAT"] == 30
    decoded = ("GLOBAL_POSITION_INT", "NAMED_VALUE_FLOAT", "SCALED_PRESSURE2")
    assert result.report["decoded_from"] == dict.fromkeys(decoded, RAW_TOPIC)
    assert result.report["decoded"] == sum(result.contents[t] for t in decoded)


def test_a_recorder_mcap_whose_line_endings_were_converted_is_named_as_such(tmp_path: Path) -> None:
    converted = tmp_path / "recorder_20190716_140000.mcap"
    converted.write_bytes(encode_recorder_mcap(_dive()[0]).replace(b"\r\n", b"\n"))
    with pytest.raises(LogFormatError, match=r"recorder_20190716_140000\.mcap.*line-ending conversion"):
        ingest([converted], tmp_path / "c")


def _rewrite(
    path: Path,
    change: Callable[[str, bytes], bytes | None],
    first_topic: str | None = None,
    chunk_size: int = 1 << 20,
) -> None:
    """Rewrite the MCAP at `path` with each message's data replaced by `change(topic, data)`, or dropped on None.

    With `first_topic`, a JSON message on that key comes first, alone in its chunk.
    """
    from mcap.reader import make_reader
    from mcap.writer import Writer

    buf = io.BytesIO()
    writer = Writer(buf, chunk_size=chunk_size)
    writer.start(profile="", library="test")
    if first_topic is not None:
        status = writer.register_channel(first_topic, "json", 0)
        writer.add_message(status, T0_NS - 10**9, b'{"state": "disarmed"}', T0_NS - 10**9)
    channels: dict[int, int] = {}
    with path.open("rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages(log_time_order=False):
            if channel.id not in channels:
                schema_id = writer.register_schema(schema.name, schema.encoding, schema.data) if schema else 0
                channels[channel.id] = writer.register_channel(
                    channel.topic, channel.message_encoding, schema_id
                )
            data = change(channel.topic, message.data)
            if data is not None:
                writer.add_message(
                    channels[channel.id], message.log_time, data, message.publish_time, message.sequence
                )
    writer.finish()
    path.write_bytes(buf.getvalue())


def _msgid(frame: bytes) -> int:
    return int.from_bytes(frame[7:10], "little")  # MAVLink 2: the 24-bit id after the sender's ids


NAMED_VALUE_FLOAT_ID = 251


def test_a_type_the_raw_frames_lack_is_read_from_the_json(tmp_path: Path) -> None:
    for path in _record(tmp_path / "recorder"):
        _rewrite(
            path,
            lambda topic, data: None if topic == RAW_TOPIC and _msgid(data) == NAMED_VALUE_FLOAT_ID else data,
        )
    from_mcap = ingest([tmp_path / "recorder"], tmp_path / "a", OPTIONS)
    from_tlog = ingest([_tlog_of_the_dive(tmp_path / "dive.tlog")], tmp_path / "b", OPTIONS)
    pd.testing.assert_frame_equal(
        _comparable(from_mcap.samples), _comparable(from_tlog.samples), check_exact=True
    )
    decoded_from = from_mcap.report["files"][0]["report"]["decoded_from"]
    assert decoded_from == {
        "GLOBAL_POSITION_INT": RAW_TOPIC,
        "NAMED_VALUE_FLOAT": "json",
        "SCALED_PRESSURE2": RAW_TOPIC,
    }


def test_a_raw_message_that_is_no_frame_is_skipped_and_counted(tmp_path: Path) -> None:
    first, _ = _record(tmp_path / "recorder")
    damaged: list[bytes] = []

    def damage_the_first_do_reading(topic: str, data: bytes) -> bytes:
        if topic != RAW_TOPIC or _msgid(data) != NAMED_VALUE_FLOAT_ID or damaged:
            return data
        damaged.append(data)
        return data[:-2] + bytes([data[-2] ^ 0xFF, data[-1]])  # a bad CRC

    _rewrite(first, damage_the_first_do_reading)
    result = ingest([first], tmp_path / "c", OPTIONS)
    assert result.warnings == [f"{first}: damaged: 1 {RAW_TOPIC} messages not a valid MAVLink frame, skipped"]
    assert result.samples["do_mg_l"].count() == 60 - 1
    assert len(result.samples) == 3 * 60 - 1


def test_a_recorder_mcap_that_begins_with_other_keys_is_still_a_blueos_mcap(tmp_path: Path) -> None:
    first, _ = _record(tmp_path / "recorder")
    _rewrite(first, lambda _topic, data: data, first_topic="blueos/v1/vehicle/state", chunk_size=16)
    result = read_file(first, OPTIONS)
    assert result.format == "blueos-mcap"
    assert len(result.streams[0].variables) == 3 * 60
