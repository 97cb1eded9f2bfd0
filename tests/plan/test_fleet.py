"""The fleet file: BlueROV2 defaults, overrides, and errors that name the file, vehicle and key."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from uwmarl_cli.errors import ConfigError, InputError, NoDataError
from uwmarl_cli.ingest.artifact import VehicleSummary
from uwmarl_cli.plan.fleet import BLUEROV2_DEFAULTS, load_fleet, resolve_fleet


def _fleet(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "fleet.toml"
    path.write_text(text, encoding="utf-8")
    return path


def test_missing_keys_take_bluerov2_defaults_and_defaults_table_overrides_them(tmp_path: Path) -> None:
    path = _fleet(
        tmp_path,
        """
[defaults]
cruise_speed_m_s = 0.8

[vehicles.sys1]
sysid = 1

[vehicles.sys2]
sysid = 2
cruise_speed_m_s = 0.3
start_lat_deg = 40.5
start_lon_deg = -74.25
energy_pct = 50
""",
    )
    one, two = load_fleet(path)
    assert (one.id, one.sysid, two.id, two.sysid) == ("sys1", 1, "sys2", 2)
    assert one.cruise_speed_m_s == 0.8
    assert two.cruise_speed_m_s == 0.3
    assert one.power_w == BLUEROV2_DEFAULTS["power_w"]
    assert one.time_per_cell_s == 6.0
    assert one.start_from_logs and not two.start_from_logs
    assert (two.start_lat_deg, two.start_lon_deg) == (40.5, -74.25)
    assert one.energy_wh == pytest.approx(BLUEROV2_DEFAULTS["capacity_wh"])
    assert two.energy_wh == pytest.approx(0.5 * BLUEROV2_DEFAULTS["capacity_wh"])


def test_energy_in_wh_and_from_logs(tmp_path: Path) -> None:
    path = _fleet(
        tmp_path,
        """
[vehicles.a]
sysid = 3
energy_wh = 120.5
[vehicles.b]
sysid = 4
energy = "logs"
""",
    )
    a, b = load_fleet(path)
    assert a.energy_wh == 120.5
    assert b.energy_from_logs


@pytest.mark.parametrize(
    ("body", "message"),
    [
        ("[vehicles.sys1]\n", "vehicle 'sys1': missing key 'sysid'"),
        ("[vehicles.sys1]\nsysid = 300\n", "vehicle 'sys1': key 'sysid' must be an integer 1-255"),
        ("[vehicles.sys1]\nsysid = 1\nspeed = 2\n", "vehicle 'sys1': unknown key(s) ['speed']"),
        ("[vehicles.sys1]\nsysid = 1\ncruise_speed_m_s = 0\n", "key 'cruise_speed_m_s' must be >= 0.001"),
        (
            "[vehicles.sys1]\nsysid = 1\ncruise_speed_m_s = 1e-300\n",
            "key 'cruise_speed_m_s' must be >= 0.001",
        ),
        ("[vehicles.sys1]\nsysid = 1\ntime_per_cell_s = 1e300\n", "key 'time_per_cell_s' must be <= 86400"),
        ("[vehicles.sys1]\nsysid = 1\npower_w = 'lots'\n", "key 'power_w' must be a number"),
        ("[vehicles.sys1]\nsysid = 1\nenergy_pct = 120\n", "key 'energy_pct' must be <= 100"),
        ("[vehicles.sys1]\nsysid = 1\nenergy_wh = 900\n", "key 'energy_wh' = 900 exceeds capacity_wh"),
        ("[vehicles.sys1]\nsysid = 1\nenergy_wh = 9\nenergy_pct = 9\n", "give one of"),
        ("[vehicles.sys1]\nsysid = 1\nenergy = 'battery'\n", "key 'energy' must be \"logs\""),
        ("[vehicles.sys1]\nsysid = 1\nstart = 'home'\n", "key 'start' must be \"logs\""),
        ("[vehicles.sys1]\nsysid = 1\nstart_lat_deg = 91\nstart_lon_deg = 0\n", "not a position"),
        ("[vehicles.sys1]\nsysid = 1\nstart_lat_deg = 10\n", "key 'start_lon_deg' must be a number"),
        ("[vehicles.sys1]\nsysid = 1\nmax_mission_items = 1\n", "key 'max_mission_items'"),
        ("[vehicles.sys1]\nsysid = 1\n[vehicles.sys2]\nsysid = 1\n", "'sysid' = 1 is also used by 'sys1'"),
        ('[vehicles."a/b"]\nsysid = 1\n', "vehicle 'a/b': the id must be"),
        ("[vehicle.sys1]\nsysid = 1\n", "unknown top-level key(s) ['vehicle']"),
        ("", "no vehicles"),
        (
            "[vehicles.sys1]\nsysid = 1\nsampling_depth_m = 1e6\n",
            "key 'sampling_depth_m' must be <= 100, got 1000000.0",
        ),
        (
            "[vehicles.sys1]\nsysid = 1\ndepth_rating_m = 300\nsampling_depth_m = 301\n",
            "key 'sampling_depth_m' must be <= 300",
        ),
        ("[vehicles.sys1]\nsysid = 1\ndepth_rating_m = 1000\n", "key 'depth_rating_m' must be <= 300"),
        (
            "[vehicles.sys1]\nsysid = 1\nrole = 'boat'\n",
            "key 'role' must be one of 'submerged', 'surface', got 'boat'",
        ),
        (
            "[vehicles.sys1]\nsysid = 1\nrole = 'surface'\nsampling_depth_m = 2\n",
            "key 'sampling_depth_m' = 2 for role = \"surface\"; a surface vehicle stays at depth 0",
        ),
        ("[vehicles.sys1]\nsysid = 1\nend = 'loiter'\n", "key 'end' must be one of 'return', 'rtl'"),
        ("[vehicles.sys1]\nsysid = 1\nmission_time_s = 0\n", "key 'mission_time_s' must be > 0"),
        ("[vehicles.sys1]\nsysid = 1\nmission_time_s = nan\n", "key 'mission_time_s' must be a number"),
        ("[vehicles.sys1]\nsysid = 1\nposition_accuracy_m = -1\n", "key 'position_accuracy_m' must be > 0"),
        ("[vehicles.sys1]\nsysid = 1\ncruise_speed_m_s = 1e300\n", "key 'cruise_speed_m_s' must be <= 10"),
        ("[vehicles.sys1]\nsysid = 1\ncapacity_wh = inf\n", "key 'capacity_wh' must be a number"),
        ("[vehicles.sys1]\nsysid = 1\npower_w = 1e9\n", "key 'power_w' must be <= 100000"),
    ],
)
def test_invalid_fleet_is_an_error_naming_file_vehicle_and_key(
    tmp_path: Path, body: str, message: str
) -> None:
    path = _fleet(tmp_path, body)
    with pytest.raises(ConfigError) as err:
        load_fleet(path)
    assert str(path) in str(err.value)
    assert message in str(err.value)


def test_unreadable_fleet_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such fleet file"):
        load_fleet(tmp_path / "absent.toml")
    with pytest.raises(InputError, match="not valid TOML"):
        load_fleet(_fleet(tmp_path, "[vehicles.sys1\n"))


def _samples() -> pd.DataFrame:
    return pd.DataFrame(
        {
            "time_ns": [3, 1, 2, 5],
            "vehicle": ["sys1@a.tlog", "sys1@a.tlog", "sys1@b.tlog", "sys2@c.tlog"],
            "lat_deg": [40.3, 40.1, 40.2, 41.0],
            "lon_deg": [-74.3, -74.1, -74.2, -75.0],
        }
    )


#: The "vehicles" summary of an ingest report: each log's last battery level.
def _logged(last_time_ns: int, battery_pct: float | None) -> VehicleSummary:
    return VehicleSummary(1, 0, last_time_ns, 40.0, -74.0, {"gps": 1}, None, battery_remaining_pct=battery_pct)


INGEST = {
    "sys1@a.tlog": _logged(3, 60.0),
    "sys1@b.tlog": _logged(2, 90.0),
    "sys2@c.tlog": _logged(5, None),
}


def test_start_and_energy_from_logs_take_the_vehicles_latest_values(tmp_path: Path) -> None:
    path = _fleet(tmp_path, "[vehicles.sys1]\nsysid = 1\nenergy = 'logs'\ncapacity_wh = 200\n")
    (vehicle,) = resolve_fleet(load_fleet(path), _samples(), path, INGEST, tmp_path / "ingest.json")
    assert (vehicle.start_lat_deg, vehicle.start_lon_deg) == (40.3, -74.3)
    assert vehicle.energy_wh == pytest.approx(120.0)  # 60 % of the latest log (a.tlog)
    assert vehicle.usable_energy_wh == pytest.approx(120.0 - 0.2 * 200.0)


def test_energy_from_logs_without_a_battery_level_says_ingest_recorded_none(tmp_path: Path) -> None:
    path = _fleet(tmp_path, "[vehicles.sys2]\nsysid = 2\nenergy = 'logs'\n")
    with pytest.raises(NoDataError, match=r"needs a battery level .* ingest recorded none") as err:
        resolve_fleet(load_fleet(path), _samples(), path, INGEST, tmp_path / "ingest.json")
    assert "ingest.json" in str(err.value)
    assert "named 'sys2'," in str(err.value)  # a vehicle whose id is its sys<sysid> is named once


def test_start_from_logs_for_a_vehicle_absent_from_the_logs_is_an_error(tmp_path: Path) -> None:
    path = _fleet(tmp_path, "[vehicles.scout]\nsysid = 9\n")
    with pytest.raises(NoDataError, match="no position from a vehicle named 'scout' or 'sys9'"):
        resolve_fleet(load_fleet(path), _samples(), tmp_path / "samples.parquet", {}, tmp_path / "i.json")


def test_time_and_energy_estimates_follow_speed_power_and_hold_time(tmp_path: Path) -> None:
    path = _fleet(
        tmp_path,
        "[vehicles.v]\nsysid = 1\nstart_lat_deg = 0\nstart_lon_deg = 0\n"
        "cruise_speed_m_s = 0.5\npower_w = 360\ntime_per_cell_s = 10\n",
    )
    (vehicle,) = resolve_fleet(load_fleet(path), _samples(), path, {}, path)
    # 100 m at 0.5 m/s is 200 s, plus 4 cells of 10 s: 240 s at 360 W is 24 Wh.
    assert vehicle.time_for_s(100.0, 4) == pytest.approx(240.0)
    assert vehicle.energy_for_wh(100.0, 4) == pytest.approx(24.0)


def test_mission_keys_default_by_role_and_a_time_budget_counts_with_energy(tmp_path: Path) -> None:
    path = _fleet(
        tmp_path,
        """
[defaults]
sampling_depth_m = 3.0
reserve_pct = 0

[vehicles.diver]
sysid = 1
start_lat_deg = 40.5
start_lon_deg = -74.25
mission_time_s = 600
end = "rtl"
energy_wh = 10

[vehicles.boat]
sysid = 2
start_lat_deg = 40.5
start_lon_deg = -74.25
role = "surface"
""",
    )
    specs = load_fleet(path)
    diver, boat = resolve_fleet(specs, pd.DataFrame(), path, {}, path)
    assert (diver.role, diver.sampling_depth_m, diver.depth_rating_m, diver.end) == (
        "submerged",
        3.0,
        100.0,
        "rtl",
    )
    assert (diver.mission_time_s, diver.position_accuracy_m) == (600.0, 1.0)
    # A surface vehicle leaves the fleet's sampling depth alone and is located by GPS.
    assert (boat.role, boat.sampling_depth_m, boat.position_accuracy_m, boat.end) == (
        "surface",
        0.0,
        2.5,
        "return",
    )
    assert boat.mission_time_s == float("inf")
    assert not diver.over_budget(10.0, 600.0)
    assert diver.over_budget(10.01, 1.0) and diver.over_budget(1.0, 600.001)
