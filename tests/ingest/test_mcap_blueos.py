"""BlueOS MCAP ingest: the same samples as a tlog of the same messages, only the needed JSON decoded."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from uwmarl_cli.errors import NoDataError, OptionError
from uwmarl_cli.ingest import IngestOptions, ingest, parse_variable, read_file
from uwmarl_cli.ingest.mcap_writer import encode_blueos_mcap, write_blueos_mcap
from uwmarl_cli.mavlink.json_tables import message_to_json, table_from_json
from uwmarl_cli.mavlink.writer import Message, write_tlog

T0_NS = 1_563_285_600_000_000_000  # 2019-07-16 14:00 UTC


def _dive(n: int = 120, sysid: int = 1, compid: int = 1) -> list[tuple[int, Message]]:
    """A short dive: 10 Hz position, 20 Hz Bar30, a DO sensor by name; every value differs."""
    out: list[tuple[int, Message]] = []
    for k in range(n):
        t = T0_NS + k * 50_000_000
        if k % 2 == 0:
            out.append(
                (
                    t,
                    Message(
                        "GLOBAL_POSITION_INT",
                        {"lat": 405_200_000 + 13 * k, "lon": -745_300_000 - 7 * k, "time_boot_ms": 50 * k},
                        sysid,
                        compid,
                    ),
                )
            )
            out.append(
                (
                    t + 1_000,
                    Message(
                        "GPS_RAW_INT",
                        {"lat": 405_200_000 + 13 * k, "lon": -745_300_000 - 7 * k, "fix_type": 3},
                        sysid,
                        compid,
                    ),
                )
            )
            out.append(
                (
                    t + 2_000,
                    Message("HEARTBEAT", {"type": 12, "autopilot": 3, "base_mode": 209}, sysid, compid),
                )
            )
        out.append(
            (
                t + 3_000,
                Message(
                    "SCALED_PRESSURE2",
                    {"press_abs": 1013.0 + k / 4, "temperature": 1200 + k, "time_boot_ms": 50 * k},
                    sysid,
                    compid,
                ),
            )
        )
        out.append(
            (t + 4_000, Message("NAMED_VALUE_FLOAT", {"name": "DO", "value": 7.0 + k / 100}, sysid, compid))
        )
    return out


def _comparable(samples: pd.DataFrame) -> pd.DataFrame:
    return samples.drop(columns=["vehicle", "source_file"]).reset_index(drop=True)


def test_blueos_mcap_gives_the_samples_a_tlog_of_the_same_messages_gives(tmp_path: Path) -> None:
    dive = _dive()
    write_blueos_mcap(tmp_path / "dive.mcap", dive)
    write_tlog(tmp_path / "dive.tlog", [(t // 1000, m) for t, m in dive])
    options = IngestOptions(
        variables=(parse_variable("temperature_c"), parse_variable("do_mg_l=NAMED_VALUE_FLOAT:DO"))
    )
    from_mcap = ingest([tmp_path / "dive.mcap"], tmp_path / "a", options)
    from_tlog = ingest([tmp_path / "dive.tlog"], tmp_path / "b", options)
    assert len(from_mcap.samples) == 240  # one row per reading: 120 temperatures, 120 DO
    pd.testing.assert_frame_equal(_comparable(from_mcap.samples), _comparable(from_tlog.samples))
    assert from_mcap.report["files"][0]["format"] == "blueos-mcap"
    assert set(from_mcap.samples["vehicle"]) == {"sys1@dive.mcap"}
    assert from_mcap.samples["temperature_c"].dropna().iloc[5] == pytest.approx(12.05)


def test_firehose_and_unneeded_types_are_counted_but_never_decoded(tmp_path: Path) -> None:
    write_blueos_mcap(tmp_path / "dive.mcap", _dive(40), firehose=True)
    result = read_file(tmp_path / "dive.mcap", IngestOptions())
    report = result.report
    # Everything appears twice (own topic + firehose); HEARTBEAT and NAMED_VALUE_FLOAT stay undecoded
    # unless asked for, and the firehose copy never is.
    assert report["messages"] == 2 * len(_dive(40))
    decoded_types = ("GLOBAL_POSITION_INT", "GPS_RAW_INT", "SCALED_PRESSURE2", "NAMED_VALUE_FLOAT")
    assert report["decoded"] == sum(result.contents[t] for t in decoded_types)
    assert result.contents["HEARTBEAT"] == 20


def test_autopilot_component_is_preferred_when_a_type_comes_from_several(tmp_path: Path) -> None:
    autopilot = _dive(40, compid=1)
    # A companion component re-sends positions far away: they must not be used.
    companion = [
        (t + 10, Message(m.name, {**m.fields, "lat": 100_000_000}, 1, 194))
        for t, m in autopilot
        if m.name == "GLOBAL_POSITION_INT"
    ]
    write_blueos_mcap(tmp_path / "dive.mcap", sorted(autopilot + companion, key=lambda r: r[0]))
    samples = ingest([tmp_path / "dive.mcap"], tmp_path / "c").samples
    assert samples["lat_deg"].min() > 40.0
    assert (samples["position_source"] == "global_position_int").all()


def test_an_mcap_cut_before_its_first_channel_says_so_in_its_error(tmp_path: Path) -> None:
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(encode_blueos_mcap(_dive(2000), firehose=False)[:3000])  # inside the first chunk
    with pytest.raises(
        NoDataError, match=r"cut\.mcap: no samples: .*; damaged: cut off before the end of the file"
    ):
        ingest([cut], tmp_path / "c")


def test_truncated_mcap_is_read_up_to_the_cut_with_a_warning(tmp_path: Path) -> None:
    data = encode_blueos_mcap(_dive(2000), firehose=False)
    whole = tmp_path / "whole.mcap"
    whole.write_bytes(data)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.6)])  # no footer, no summary, a partial chunk
    full = ingest([whole], tmp_path / "w")
    part = ingest([cut], tmp_path / "p")
    assert full.warnings == []
    assert any("cut off before the end" in w and "cut.mcap" in w for w in part.warnings)
    assert 0 < len(part.samples) < len(full.samples)
    # What was read is exactly the start of the whole file's samples.
    pd.testing.assert_frame_equal(
        _comparable(part.samples), _comparable(full.samples.iloc[: len(part.samples)])
    )


def test_mcap_without_position_names_what_it_holds(tmp_path: Path) -> None:
    only_pressure = [(t, m) for t, m in _dive(20) if m.name == "SCALED_PRESSURE2"]
    write_blueos_mcap(tmp_path / "p.mcap", only_pressure)
    with pytest.raises(NoDataError, match=r"p\.mcap.*sys1@p\.mcap: no position fix \(no GLOBAL_POSITION_INT"):
        ingest([tmp_path / "p.mcap"], tmp_path / "o")


@pytest.mark.parametrize(
    "name_json", ["DO", ["D", "O", "\u0000", "\u0000"], [68, 79, 0, 0, 0, 0, 0, 0, 0, 0]]
)
def test_char_arrays_decode_from_every_mavlink2rest_spelling(name_json: object) -> None:
    payload = message_to_json("NAMED_VALUE_FLOAT", {"name": "DO", "value": 1.5}, 1, 1, 0)["message"]
    payload["name"] = name_json
    table = table_from_json("NAMED_VALUE_FLOAT", np.array([1]), np.array([1]), np.array([1]), [payload])
    assert table["name"][0].rstrip(b"\x00") == b"DO"
    assert table["value"][0] == np.float32(1.5)


def test_enums_round_trip_by_name_and_bitmasks_by_bits() -> None:
    payload = message_to_json("HEARTBEAT", {"type": 12, "base_mode": 209}, 1, 1, 3)
    assert payload["header"] == {"system_id": 1, "component_id": 1, "sequence": 3}
    assert payload["message"]["mavtype"] == {"type": "MAV_TYPE_SUBMARINE"}
    assert payload["message"]["base_mode"] == {"bits": 209}
    table = table_from_json("HEARTBEAT", np.array([1]), np.array([1]), np.array([1]), [payload["message"]])
    assert int(table["type"][0]) == 12
    assert int(table["base_mode"][0]) == 209


def _mcap_with_a_bad_message(path: Path, dive: list[tuple[int, Message]], bad_at: int) -> None:
    """A BlueOS MCAP of `dive` whose `bad_at`-th message is cut-off JSON."""
    import io
    import json

    from mcap.writer import Writer

    buf = io.BytesIO()
    writer = Writer(buf)
    writer.start(profile="", library="test")
    channels: dict[str, int] = {}
    for i, (t, m) in enumerate(dive):
        topic = f"mavlink/{m.system_id}/{m.component_id}/{m.name}"
        if topic not in channels:
            channels[topic] = writer.register_channel(topic=topic, message_encoding="json", schema_id=0)
        data = json.dumps(message_to_json(m.name, m.fields, m.system_id, m.component_id, i % 256)).encode()
        if i == bad_at:
            data = data[: len(data) // 2]
        writer.add_message(channel_id=channels[topic], log_time=t, data=data, publish_time=t)
    writer.finish()
    path.write_bytes(buf.getvalue())


def test_a_bad_json_message_is_skipped_and_counted_and_fails_only_under_strict(tmp_path: Path) -> None:
    dive = _dive()
    bad_at = next(i for i, (_, m) in enumerate(dive) if m.name == "SCALED_PRESSURE2")
    _mcap_with_a_bad_message(tmp_path / "dive.mcap", dive, bad_at)
    result = ingest([tmp_path / "dive.mcap"], tmp_path / "c")
    assert len(result.samples) == sum(m.name == "SCALED_PRESSURE2" for _, m in dive) - 1
    assert result.report["files"][0]["report"]["not_decodable"] == 1
    assert result.warnings == [
        f"{tmp_path / 'dive.mcap'}: damaged: 1 messages not decodable (not mavlink2rest JSON), skipped"
    ]
    with pytest.raises(OptionError, match=r"^strict = True: .*dive\.mcap: damaged: 1 messages not decodable"):
        ingest([tmp_path / "dive.mcap"], tmp_path / "d", IngestOptions(strict=True))
