"""ROS 2 bags in SQLite storage: written with `rosbags` in tmp_path, read like their MCAP twins."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from uwmarl_cli.errors import NoDataError
from uwmarl_cli.ingest import IngestOptions, ingest, read_file

T0_NS = 1_563_285_600_000_000_000


def _bag(folder: Path, n: int = 40) -> Path:
    """A bag of a vehicle moving north: NavSatFix at 5 Hz, water temperature and pressure between fixes."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    types = store.types
    header = types["std_msgs/msg/Header"]
    stamp = types["builtin_interfaces/msg/Time"]
    with Writer(folder, version=8) as writer:
        fix_c = writer.add_connection("/gps/fix", "sensor_msgs/msg/NavSatFix", typestore=store)
        temp_c = writer.add_connection("/ctd/temperature", "sensor_msgs/msg/Temperature", typestore=store)
        press_c = writer.add_connection("/ctd/pressure", "sensor_msgs/msg/FluidPressure", typestore=store)
        for k in range(n):
            t = T0_NS + k * 200_000_000
            h = header(stamp=stamp(sec=t // 10**9, nanosec=t % 10**9), frame_id="gps")
            status = types["sensor_msgs/msg/NavSatStatus"](status=0, service=1)
            fix = types["sensor_msgs/msg/NavSatFix"](
                header=h,
                status=status,
                latitude=40.52 + k * 1e-6,
                longitude=-74.53,
                altitude=0.0,
                position_covariance=np.zeros(9),
                position_covariance_type=0,
            )
            writer.write(fix_c, t, store.serialize_cdr(fix, fix.__msgtype__))
            temp = types["sensor_msgs/msg/Temperature"](header=h, temperature=12.0 + k / 100, variance=0.0)
            writer.write(temp_c, t + 50_000_000, store.serialize_cdr(temp, temp.__msgtype__))
            press = types["sensor_msgs/msg/FluidPressure"](
                header=h, fluid_pressure=101_325.0 + 100 * k, variance=0.0
            )
            writer.write(press_c, t + 60_000_000, store.serialize_cdr(press, press.__msgtype__))
    return folder


def test_a_sqlite_bag_folder_gives_the_samples_it_holds(tmp_path: Path) -> None:
    bag = _bag(tmp_path / "dive")
    result = ingest([bag], tmp_path / "out")
    samples = result.samples
    assert len(samples) == 40 and result.report["skipped_files"] == []
    assert samples["temperature_c"].tolist() == pytest.approx([12.0 + k / 100 for k in range(40)])
    assert samples["lat_deg"].tolist() == pytest.approx([40.52 + k * 1e-6 for k in range(40)])
    assert set(samples["position_source"]) == {"navsatfix"}
    assert samples["depth_m"].iloc[-1] == pytest.approx(39 * 100 / (997.0 * 9.80665))
    assert samples["time_ns"].iloc[0] == T0_NS + 50_000_000
    assert result.report["files"][0]["format"] == "rosbag2-sqlite"


def test_the_real_sqlite_bags_are_read_as_bags_and_say_they_hold_no_position(
    real_logs: Path, tmp_path: Path
) -> None:
    for name in ("talker", "cdr_test"):
        (db3,) = (real_logs / "rosbag2-sqlite" / name).glob("*.db3")
        result = read_file(db3, IngestOptions())
        assert result.format == "rosbag2-sqlite" and result.streams == ()
        (problem,) = result.problems
        assert problem.startswith("no position (no sensor_msgs/msg/NavSatFix topic) and no variable")
    with pytest.raises(
        NoDataError, match=r"talker\.db3: no samples: no position .* it holds rcl_interfaces/msg/Log"
    ):
        ingest([real_logs / "rosbag2-sqlite" / "talker"], tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_inspect_takes_a_bag_folder(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from uwmarl_cli.cli import app

    bag = _bag(tmp_path / "dive", n=10)
    done = CliRunner().invoke(app, ["inspect", str(bag)])
    assert done.exit_code == 0, done.stderr
    (db3,) = bag.glob("*.db3")
    assert done.stdout.startswith(f"{db3} (rosbag2-sqlite)\n")
    assert "  contents: /ctd/pressure 10, /ctd/temperature 10, /gps/fix 10\n" in done.stdout
    assert "    position: navsatfix 10\n" in done.stdout
