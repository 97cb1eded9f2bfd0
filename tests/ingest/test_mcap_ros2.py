"""ROS 2 MCAP ingest: NavSatFix/Temperature/FluidPressure bags, named topics, and clear refusals."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from uwmarl_cli.cli import app
from uwmarl_cli.errors import NoDataError, OptionError
from uwmarl_cli.ingest import IngestOptions, ingest, parse_variable, read_file
from uwmarl_cli.ingest.mcap_writer import write_ros2_mcap
from uwmarl_cli.ingest.samples import depth_from_pressure_m

T0_NS = 1_563_285_600_000_000_000
NON_VEHICLE = [
    "keelson-ais-protobuf.mcap",
    "cdr_test_0.mcap",
    "multiple_files_0.mcap",
    "rewriter_b_0.mcap",
    "talker.mcap",
    "test_bag_for_seek_0.mcap",
    "topics_and_services.mcap",
    "wbag_0.mcap",
]


def _fix(k: int, status: int = 0) -> dict[str, Any]:
    return {
        "status": {"status": status, "service": 1},
        "latitude": 40.52 + k * 1e-6,
        "longitude": -74.53 - k * 2e-6,
        "altitude": -1.0,
        "position_covariance": [0.0] * 9,
        "position_covariance_type": 0,
    }


def _bag(
    path: Path,
    n: int = 50,
    temperature_topic: str | None = "/bar30/temperature",
    chunk_size: int = 1 << 20,
    **extra: Any,
) -> None:
    topics: dict[str, tuple[str, list[tuple[int, dict[str, Any]]]]] = {
        "/gps/fix": (
            "sensor_msgs/msg/NavSatFix",
            [(T0_NS + k * 100_000_000, _fix(k, -1 if k == 3 else 0)) for k in range(n)],
        ),
        "/bar30/pressure": (
            "sensor_msgs/msg/FluidPressure",
            [
                (T0_NS + k * 100_000_000 + 10, {"fluid_pressure": 101_300.0 + 100.0 * k, "variance": 0.0})
                for k in range(n)
            ],
        ),
    }
    if temperature_topic:
        topics[temperature_topic] = (
            "sensor_msgs/msg/Temperature",
            [
                (T0_NS + k * 100_000_000 + 20, {"temperature": 12.0 + k / 100, "variance": 0.0})
                for k in range(n)
            ],
        )
    topics.update(extra)
    write_ros2_mcap(path, topics, chunk_size=chunk_size)


def test_navsatfix_positions_equal_the_mcap_ros2_decoders(real_logs: Path, tmp_path: Path) -> None:
    bag = real_logs / "mcap" / "ublox-navsatfix-ros2.mcap"
    with bag.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        oracle = sorted(
            (
                (message.log_time, ros.latitude, ros.longitude, ros.altitude, ros.status.status)
                for _, _, message, ros in reader.iter_decoded_messages(
                    topics=["/gps/fix"], log_time_order=False
                )
            ),
            key=lambda row: row[0],
        )
    options = IngestOptions(variables=(parse_variable("altitude_m=/gps/fix:altitude"),))
    (streams,) = read_file(bag, options).streams
    assert len(oracle) == 3364
    assert all(status >= 0 for *_, status in oracle)
    assert streams.positions["time_ns"].tolist() == [row[0] for row in oracle]
    assert streams.positions["lat_deg"].tolist() == [row[1] for row in oracle]
    assert streams.positions["lon_deg"].tolist() == [row[2] for row in oracle]
    assert streams.variables["altitude_m"].tolist() == [row[3] for row in oracle]
    samples = ingest([bag], tmp_path / "c", options).samples
    assert len(samples) == 3364
    assert set(samples["position_source"]) == {"navsatfix"}
    assert set(samples["position_source"]) == {"navsatfix"}


def test_position_only_bag_is_refused_naming_its_topics(real_logs: Path, cli: Any, tmp_path: Path) -> None:
    bag = real_logs / "mcap" / "ublox-navsatfix-ros2.mcap"
    result = cli.invoke(app, ["ingest", str(bag), "-o", str(tmp_path / "c")])
    assert result.exit_code == 1
    assert "error: " in result.stderr
    assert "no variable (temperature_c: no sensor_msgs/msg/Temperature topic)" in result.stderr
    assert "sensor_msgs/msg/NavSatFix [cdr] on /gps/fix (3364)" in result.stderr
    assert "--variable COLUMN=TOPIC:FIELD" in result.stderr
    assert "Traceback" not in result.output + result.stderr
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("name", NON_VEHICLE)
def test_non_vehicle_mcaps_are_refused_in_one_line(
    real_logs: Path, cli: Any, tmp_path: Path, name: str
) -> None:
    result = cli.invoke(app, ["ingest", str(real_logs / "mcap" / name), "-o", str(tmp_path / "c")])
    assert result.exit_code == 1
    assert result.exception is None or isinstance(result.exception, SystemExit)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith(f"error: {real_logs / 'mcap' / name}: no samples: no position")
    assert "it holds" in lines[0]


def test_written_bag_round_trips_temperature_position_and_depth(tmp_path: Path) -> None:
    _bag(tmp_path / "dive.mcap")
    result = ingest([tmp_path / "dive.mcap"], tmp_path / "c", IngestOptions(water="fresh"))
    samples = result.samples
    assert result.report["files"][0]["format"] == "ros2-mcap"
    assert len(samples) == 50
    assert samples["temperature_c"].to_numpy() == pytest.approx(12.0 + np.arange(50) / 100)
    # The reading at k = 3 has a no-fix NavSatFix: its nearest valid fix is 100 ms away.
    assert samples["position_dt_ns"].to_numpy()[3] == 100_000_000 - 20
    k = np.arange(50)
    expected_depth = depth_from_pressure_m((101_300.0 + 100.0 * k) / 100.0, 1013.0, 997.0)
    assert samples["depth_m"].to_numpy() == pytest.approx(expected_depth)
    assert set(samples["depth_source"]) == {"fluidpressure:/bar30/pressure"}


def test_position_only_bag_works_when_the_variable_is_named_on_another_topic(tmp_path: Path) -> None:
    _bag(tmp_path / "dive.mcap", temperature_topic=None)
    with pytest.raises(
        NoDataError, match=r"no variable \(temperature_c: no sensor_msgs/msg/Temperature topic\)"
    ):
        ingest([tmp_path / "dive.mcap"], tmp_path / "a")
    options = IngestOptions(variables=(parse_variable("pressure_pa=/bar30/pressure:fluid_pressure"),))
    samples = ingest([tmp_path / "dive.mcap"], tmp_path / "b", options).samples
    assert samples["pressure_pa"].tolist() == [101_300.0 + 100.0 * k for k in range(50)]


def test_several_navsatfix_topics_need_one_named(tmp_path: Path) -> None:
    far = (
        "sensor_msgs/msg/NavSatFix",
        [(T0_NS + k * 100_000_000, {**_fix(k), "latitude": 10.0}) for k in range(50)],
    )
    _bag(tmp_path / "dive.mcap", **{"/usbl/fix": far})
    with pytest.raises(
        OptionError,
        match=r"^position_topic = None: .*dive\.mcap has several sensor_msgs/msg/NavSatFix topics "
        r"\(/gps/fix, /usbl/fix\); name one as TOPIC$",
    ):
        ingest([tmp_path / "dive.mcap"], tmp_path / "a")
    samples = ingest(
        [tmp_path / "dive.mcap"], tmp_path / "b", IngestOptions(position_topic="/usbl/fix")
    ).samples
    assert (samples["lat_deg"] == 10.0).all()


def test_unknown_variable_topic_names_the_bags_topics(tmp_path: Path) -> None:
    _bag(tmp_path / "dive.mcap")
    options = IngestOptions(variables=(parse_variable("x=/nope:value"),))
    with pytest.raises(OptionError, match=r"^variable = '/nope:value': .*dive\.mcap has no topic '/nope'"):
        ingest([tmp_path / "dive.mcap"], tmp_path / "a", options)


def test_truncated_bag_reads_the_intact_part_with_a_warning(tmp_path: Path) -> None:
    _bag(tmp_path / "whole.mcap", n=3000, chunk_size=32 * 1024)
    data = (tmp_path / "whole.mcap").read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    result = ingest([tmp_path / "cut.mcap"], tmp_path / "c")
    assert any("cut.mcap: damaged: cut off before the end" in w for w in result.warnings)
    assert 0 < len(result.samples) < 3000
