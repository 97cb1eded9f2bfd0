"""tlog ingest: the right position per reading, depth from the Bar30, clear refusals."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from pyproj import Geod
from typer.testing import CliRunner

from uwmarl_cli.cli import app
from uwmarl_cli.ingest import IngestOptions, ingest, parse_variable
from uwmarl_cli.ingest.samples import GRAVITY_M_S2
from uwmarl_cli.mavlink.writer import Message, write_tlog

T0_US = 1_563_285_600_000_000  # 2019-07-16 14:00 UTC
LAT0, LON0 = 40.5200, -74.5300


def _survey(
    sysid: int = 1,
    seconds: int = 20,
    gps: bool = True,
    dvl: bool = False,
    pressure: bool = True,
    named: bool = False,
) -> list[tuple[int, Message]]:
    """A vehicle moving east at 0.5 m/s; the water warms by 0.01 °C per second."""
    records: list[tuple[int, Message]] = []
    if dvl:
        records.append(
            (
                T0_US,
                Message(
                    "GPS_GLOBAL_ORIGIN",
                    {"latitude": round(LAT0 * 1e7), "longitude": round(LON0 * 1e7)},
                    system_id=sysid,
                ),
            )
        )
    for k in range(seconds * 5):
        t = T0_US + k * 200_000
        east = 0.1 * k
        lat, lon = _east_of(LAT0, LON0, east)
        fix = {"lat": round(lat * 1e7), "lon": round(lon * 1e7)} if gps else {"lat": 0, "lon": 0}
        records.append((t, Message("GLOBAL_POSITION_INT", {"time_boot_ms": k * 200, **fix}, system_id=sysid)))
        if dvl:
            records.append(
                (t + 10, Message("LOCAL_POSITION_NED", {"x": 0.0, "y": east, "z": 1.5}, system_id=sysid))
            )
        if pressure:
            # The first reading is at the surface, which is where ingest takes surface pressure.
            depth_m = 1.5 if dvl and k else 0.0
            press = 1013.25 + depth_m * 997.0 * GRAVITY_M_S2 / 100.0
            records.append(
                (
                    t + 50_000,
                    Message(
                        "SCALED_PRESSURE2",
                        {"time_boot_ms": k * 200 + 50, "press_abs": press, "temperature": 2830 + k // 5},
                        system_id=sysid,
                    ),
                )
            )
        if named:
            records.append(
                (
                    t + 70_000,
                    Message("NAMED_VALUE_FLOAT", {"name": b"DO", "value": 7.0 + k / 100}, system_id=sysid),
                )
            )
    return records


def _east_of(lat: float, lon: float, metres: float) -> tuple[float, float]:
    lon2, lat2, _ = Geod(ellps="WGS84").fwd(lon, lat, 90.0, metres)
    return lat2, lon2


def _write(path: Path, records: list[tuple[int, Message]]) -> Path:
    write_tlog(path, sorted(records, key=lambda r: r[0]))
    return path


def test_real_ardusub_tlog_becomes_samples(real_logs: Path, tmp_path: Path) -> None:
    result = ingest([real_logs / "ardusub-small.tlog"], tmp_path / "c")
    s = result.samples
    assert len(s) == 635  # one sample per SCALED_PRESSURE2 reading
    assert s["temperature_c"].between(12.45, 12.60).all()
    assert s["lat_deg"].between(48.38, 48.39).all() and s["lon_deg"].between(-124.64, -124.62).all()
    assert set(s["position_source"]) == {"global_position_int"}
    assert s["time_ns"].is_monotonic_increasing
    assert any("4 frames with bad CRC" in w for w in result.warnings)
    stored = pd.read_parquet(tmp_path / "c" / "samples.parquet")
    pd.testing.assert_frame_equal(stored, s, check_dtype=False)


def test_each_reading_gets_the_nearest_fix_of_the_best_source(tmp_path: Path) -> None:
    log = _write(tmp_path / "two.tlog", _survey(1) + _survey(2, gps=False, dvl=True))
    s = ingest([log], tmp_path / "c").samples
    surface = s[s["vehicle"] == "sys1@two.tlog"]
    submerged = s[s["vehicle"] == "sys2@two.tlog"]
    assert set(surface["position_source"]) == {"global_position_int"}
    assert set(submerged["position_source"]) == {"local_ned+origin"}
    # Readings come 50 ms after a fix, positions 200 ms apart: the nearest fix is 50 ms away.
    assert (surface["position_dt_ns"] == 50_000_000).all()
    # The DVL vehicle is placed from the EKF origin: metres east of it, on the same parallel.
    _, _, dist = Geod(ellps="WGS84").inv(
        np.full(len(submerged), LON0),
        np.full(len(submerged), LAT0),
        submerged["lon_deg"],
        submerged["lat_deg"],
    )
    expected = 0.1 * np.round((submerged["time_ns"].to_numpy() / 1e3 - T0_US - 50_000) / 200_000)
    np.testing.assert_allclose(dist, expected, atol=0.01)


def test_depth_comes_from_the_external_pressure_sensor(tmp_path: Path) -> None:
    log = _write(tmp_path / "dvl.tlog", _survey(2, gps=False, dvl=True))
    fresh = ingest([log], tmp_path / "fresh").samples
    sea = ingest([log], tmp_path / "sea", IngestOptions(water="sea")).samples
    assert set(fresh["depth_source"]) == {"scaled_pressure2"}
    np.testing.assert_allclose(fresh["depth_m"].iloc[1:], 1.5, rtol=1e-5)
    np.testing.assert_allclose(sea["depth_m"].iloc[1:], 1.5 * 997.0 / 1025.0, rtol=1e-5)


def test_readings_without_a_fix_in_tolerance_are_dropped_and_counted(tmp_path: Path) -> None:
    records = [
        r
        for r in _survey(1)
        if not (r[1].name == "GLOBAL_POSITION_INT" and 40 <= r[1].fields["time_boot_ms"] // 200 < 60)
    ]
    log = _write(tmp_path / "gap.tlog", records)
    result = ingest([log], tmp_path / "c", IngestOptions(tolerance_s=0.25))
    joined = result.report["files"][0]["vehicles"]["sys1@gap.tlog"]
    assert joined["readings"] == 100
    # Fixes 40..59 are missing. Reading k comes 0.05 s after fix k: readings 40 (0.25 s after
    # fix 39) and 59 (0.15 s before fix 60) are within tolerance, readings 41..58 are not.
    assert joined["no_position"] == 18 and joined["samples"] == 82
    assert len(result.samples) == 82
    assert any("18 of 100 readings dropped" in w for w in result.warnings)


def test_named_value_float_variable(tmp_path: Path) -> None:
    log = _write(tmp_path / "do.tlog", _survey(1, named=True))
    options = IngestOptions(variables=(parse_variable("do_mg_l=NAMED_VALUE_FLOAT:DO"),))
    s = ingest([log], tmp_path / "c", options).samples
    assert "do_mg_l" in s.columns and "temperature_c" not in s.columns
    np.testing.assert_allclose(s["do_mg_l"].to_numpy(), 7.0 + np.arange(100) / 100, rtol=1e-6)


def test_rerun_gives_the_same_bytes(tmp_path: Path) -> None:
    log = _write(tmp_path / "a.tlog", _survey(1))
    ingest([log], tmp_path / "c")
    first = {p.name: p.read_bytes() for p in (tmp_path / "c").iterdir()}
    ingest([log], tmp_path / "c")
    assert {p.name: p.read_bytes() for p in (tmp_path / "c").iterdir()} == first
    manifest = json.loads(first["manifest.json"])
    assert manifest["inputs"][0]["path"] == "a.tlog" and len(manifest["inputs"][0]["sha256"]) == 64


def _run_cli(args: list[str]) -> tuple[int, str, str]:
    result = CliRunner().invoke(app, args)
    return result.exit_code, result.stdout, result.stderr


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda d: d / "absent.tlog", "absent.tlog: no such file"),
        (lambda d: _touch(d / "empty.tlog", b""), "empty.tlog: empty file"),
        (
            lambda d: _touch(d / "notes.tlog", b"depth 3 m\n" * 100),
            "notes.tlog: not a log format uwmarl reads",
        ),
        (
            lambda d: _write(d / "nofix.tlog", _survey(1, gps=False)),
            "no position fix (GLOBAL_POSITION_INT is all zeros (no fix)",
        ),
        (
            lambda d: _write(d / "novar.tlog", _survey(1, pressure=False)),
            "no variable (no SCALED_PRESSURE2 for temperature_c)",
        ),
    ],
)
def test_bad_input_is_one_line_exit_1_nothing_written(tmp_path: Path, make, message: str) -> None:  # type: ignore[no-untyped-def]
    log = make(tmp_path)
    out = tmp_path / "campaign"
    code, _, err = _run_cli(["ingest", str(log), "-o", str(out)])
    assert code == 1
    assert err.startswith("error: ") and message in err and err.count("\n") == 1
    assert "Traceback" not in err
    assert not out.exists()


def test_output_folder_with_foreign_files_is_refused(tmp_path: Path) -> None:
    log = _write(tmp_path / "a.tlog", _survey(1))
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.docx").write_bytes(b"precious")
    code, _, err = _run_cli(["ingest", str(log), "-o", str(out)])
    assert code == 1 and "folder holds files that uwmarl did not write" in err
    assert sorted(p.name for p in out.iterdir()) == ["thesis.docx"]


def test_inspect_says_what_is_missing(tmp_path: Path) -> None:
    log = _write(tmp_path / "nofix.tlog", _survey(1, gps=False, named=True))
    code, out, _ = _run_cli(["inspect", str(log)])
    assert code == 0
    assert "GLOBAL_POSITION_INT is all zeros" in out
    assert "NAMED_VALUE_FLOAT:DO" in out
    assert "time: 2019-07-16T14:00:00+00:00" in out


def _touch(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def test_help_does_not_import_heavy_libraries() -> None:
    probe = (
        "import sys\n"
        "from uwmarl_cli.cli import app\n"
        "try:\n"
        "    app(['--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        "heavy = ('pandas', 'matplotlib', 'scipy', 'pyproj', 'numpy', 'numba', 'pyarrow')\n"
        "print('loaded:' + ','.join(m for m in heavy if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert "Usage: " in out
    assert out.strip().splitlines()[-1] == "loaded:"


def test_a_mavlink_field_is_stored_in_the_unit_its_column_names(tmp_path: Path) -> None:
    log = _write(tmp_path / "a.tlog", _survey(1))
    default = ingest([log], tmp_path / "a").samples
    options = IngestOptions(variables=(parse_variable("temperature_c=SCALED_PRESSURE2.temperature"),))
    explicit = ingest([log], tmp_path / "b", options).samples
    # cdegC on the wire, °C in the table: the same numbers as the default water temperature.
    np.testing.assert_allclose(explicit["temperature_c"], default["temperature_c"])
    np.testing.assert_allclose(explicit["temperature_c"], 28.30 + np.arange(100) // 5 / 100)


def test_a_source_alone_is_named_after_its_stored_unit(tmp_path: Path) -> None:
    log = _write(tmp_path / "a.tlog", _survey(1))
    variable = parse_variable("GLOBAL_POSITION_INT.lat")
    assert variable.column == "global_position_int_lat_deg"
    samples = ingest([log], tmp_path / "c", IngestOptions(variables=(variable,))).samples
    np.testing.assert_allclose(samples["global_position_int_lat_deg"], samples["lat_deg"], atol=1e-6)


def test_a_column_whose_unit_contradicts_its_source_is_refused(tmp_path: Path) -> None:
    log = _write(tmp_path / "a.tlog", _survey(1))
    code, _, err = _run_cli(
        ["ingest", str(log), "-o", str(tmp_path / "c"), "--variable", "temp_m=SCALED_PRESSURE2.temperature"]
    )
    assert code == 1
    assert err == (
        "error: --variable temp_m=SCALED_PRESSURE2.temperature: SCALED_PRESSURE2.temperature is in cdegC, "
        "stored in °C; the column's suffix _m says otherwise (name it e.g. temp_c)\n"
    )
