"""The `.plan` and `QGC WPL 110` writers and readers, checked against QGroundControl and pymavlink."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavwp

from mission.qgc_reference import QGC_ARDUSUB_PLAN
from uwmarl_cli.errors import InputError, MissionError
from uwmarl_cli.mission import Mission, MissionItem, read_mission, waypoint, write_plan, write_waypoints

HOME = (40.4850, -74.4360)


def _survey(n: int = 4) -> Mission:
    items = [waypoint(HOME[0] + 1e-5 * i, HOME[1] - 2e-5 * i, 1.5 + 0.25 * i, hold_s=6) for i in range(n)]
    items.insert(1, MissionItem(command=178, frame=2, param1=1, param2=0.8, param3=-1))
    return Mission(home_lat_deg=HOME[0], home_lon_deg=HOME[1], items=tuple(items))


def _shape(value: Any) -> Any:
    """The keys and JSON types of a document, with list elements reduced to their type."""
    if isinstance(value, dict):
        return {k: _shape(v) for k, v in value.items()}
    if isinstance(value, list):
        return "array"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, int | float):
        return "number"
    return type(value).__name__


def _item_shape(item: dict[str, Any]) -> Any:
    # A parameter is a number or null (NaN, "vehicle default") in QGroundControl's files.
    shape = _shape(item)
    shape["params"] = ["number-or-null" for p in item["params"] if p is None or _shape(p) == "number"]
    return shape


def test_plan_has_exactly_the_keys_and_types_of_qgroundcontrols_ardusub_plan(tmp_path: Path) -> None:
    path = tmp_path / "sys1.plan"
    write_plan(path, _survey())
    ours = json.loads(path.read_text())
    ref = QGC_ARDUSUB_PLAN

    def without_items(doc: dict[str, Any]) -> Any:
        shape = _shape(doc)
        shape["mission"].pop("items")
        return shape

    assert without_items(ours) == without_items(ref)
    ref_with_alt, ref_without_alt = ref["mission"]["items"][0], ref["mission"]["items"][3]
    for item in ours["mission"]["items"]:
        expected = ref_with_alt if item["command"] == 16 else ref_without_alt
        assert _item_shape(item) == _item_shape(expected)
        assert len(item["params"]) == 7
    assert ours["mission"]["firmwareType"] == 3
    assert ours["mission"]["vehicleType"] == 12
    assert [ours["version"], ours["mission"]["version"]] == [1, 2]
    assert ours["geoFence"] == ref["geoFence"] and ours["rallyPoints"] == ref["rallyPoints"]


def test_plan_items_carry_depth_as_negative_relative_altitude(tmp_path: Path) -> None:
    path = tmp_path / "sys1.plan"
    write_plan(path, Mission(*HOME, items=(waypoint(HOME[0], HOME[1], depth_m=3.25, hold_s=6),)))
    (item,) = json.loads(path.read_text())["mission"]["items"]
    assert item["frame"] == 3 and item["AltitudeMode"] == 1
    assert item["Altitude"] == item["params"][6] == -3.25
    assert item["params"][0] == 6
    assert item["doJumpId"] == 1


def test_qgroundcontrols_own_plan_reads_and_is_refused_for_its_absolute_frame_item(tmp_path: Path) -> None:
    path = tmp_path / "qgc.plan"
    path.write_text(json.dumps(QGC_ARDUSUB_PLAN))
    mission = read_mission(path)
    assert len(mission.items) == 7
    assert (mission.home_lat_deg, mission.home_lon_deg, mission.home_alt_m) == (-35.363261, 149.16523, 584.0)
    assert math.isnan(mission.items[0].param4)  # null is "vehicle default"
    assert mission.items[4].command == 19 and mission.items[4].param1 == 20
    with pytest.raises(MissionError, match=r"item 2 \(NAV_WAYPOINT\): frame 0"):
        write_plan(tmp_path / "out.plan", mission)
    assert not (tmp_path / "out.plan").exists()


def _assert_loader_equals(path: Path, mission: Mission) -> None:
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(path)) == len(mission.items) + 1
    home = loader.wp(0)
    assert (home.x, home.y, home.z) == (mission.home_lat_deg, mission.home_lon_deg, mission.home_alt_m)
    for seq, item in enumerate(mission.items, start=1):
        wp = loader.wp(seq)
        assert wp.seq == seq
        assert (wp.command, wp.frame, bool(wp.autocontinue)) == (item.command, item.frame, item.autocontinue)
        got = (wp.param1, wp.param2, wp.param3, wp.param4, wp.x, wp.y, wp.z)
        for a, b in zip(got, item.params, strict=True):
            assert a == b or (math.isnan(a) and math.isnan(b))


def test_waypoints_file_loads_with_mavwploader_and_equals_the_mission(tmp_path: Path) -> None:
    mission = _survey()
    path = tmp_path / "sys1.waypoints"
    write_waypoints(path, mission)
    lines = path.read_text().splitlines()
    assert lines[0] == "QGC WPL 110"
    assert lines[1].split("\t")[:4] == ["0", "1", "0", "16"]  # home, current, absolute frame
    assert all(len(line.split("\t")) == 12 for line in lines[1:])
    _assert_loader_equals(path, mission)


def test_waypoints_keep_a_vehicle_default_nan_parameter(tmp_path: Path) -> None:
    mission = Mission(
        *HOME, items=(MissionItem(command=16, param4=math.nan, lat_deg=HOME[0], lon_deg=HOME[1]),)
    )
    path = tmp_path / "m.waypoints"
    write_waypoints(path, mission)
    _assert_loader_equals(path, mission)
    assert math.isnan(read_mission(path).items[0].param4)


_lat = st.floats(-60, 60, allow_nan=False)
_lon = st.floats(-179, 179, allow_nan=False)


@settings(max_examples=25, deadline=None)
@given(
    home=st.tuples(_lat, _lon),
    points=st.lists(st.tuples(_lat, _lon, st.floats(0, 300), st.floats(0, 600)), min_size=1, max_size=12),
    speeds=st.tuples(st.floats(0.1, 3), st.floats(0.1, 3)),
)
def test_written_missions_read_back_equal_in_both_formats(
    tmp_path_factory: pytest.TempPathFactory,
    home: tuple[float, float],
    points: list[tuple[float, float, float, float]],
    speeds: tuple[float, float],
) -> None:
    folder = tmp_path_factory.mktemp("m")
    mission = Mission(
        home_lat_deg=home[0],
        home_lon_deg=home[1],
        items=tuple(waypoint(*p) for p in points),
        cruise_speed_m_s=speeds[0],
        hover_speed_m_s=speeds[1],
    )
    write_plan(folder / "a.plan", mission)
    write_waypoints(folder / "a.waypoints", mission)
    assert read_mission(folder / "a.plan") == mission
    from_wpl = read_mission(folder / "a.waypoints")
    assert from_wpl.items == mission.items
    assert (from_wpl.home_lat_deg, from_wpl.home_lon_deg) == home
    _assert_loader_equals(folder / "a.waypoints", mission)


def test_format_is_sniffed_from_content_not_suffix(tmp_path: Path) -> None:
    mission = _survey(2)
    write_plan(tmp_path / "a.plan", mission)
    write_waypoints(tmp_path / "b.plan", mission)
    swapped = tmp_path / "plan.txt"
    swapped.write_bytes((tmp_path / "a.plan").read_bytes())
    assert read_mission(swapped) == mission
    assert read_mission(tmp_path / "b.plan").items == mission.items


def test_writes_are_deterministic(tmp_path: Path) -> None:
    for name in ("1", "2"):
        write_plan(tmp_path / f"{name}.plan", _survey())
        write_waypoints(tmp_path / f"{name}.waypoints", _survey())
    assert (tmp_path / "1.plan").read_bytes() == (tmp_path / "2.plan").read_bytes()
    assert (tmp_path / "1.waypoints").read_bytes() == (tmp_path / "2.waypoints").read_bytes()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("hello\n", "neither a QGroundControl .plan"),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t0\n", "line 2: 11 columns, expected 12"),
        (
            "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t1\t2\t0\t1\n2\t0\t3\t16\t0\t0\t0\t0\t1\t2\t-1\t1\n",
            "line 3: index 2",
        ),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tx\t2\t0\t1\n", "line 2: could not convert"),
        ("QGC WPL 110\n", "no home line"),
        ("{not json", "not valid JSON"),
        ('{"fileType": "Plan"}', "missing key mission"),
        (
            '{"fileType": "Plan", "mission": {"plannedHomePosition": [1, 2, 0], "cruiseSpeed": 1,'
            ' "hoverSpeed": 1, "items": [{"type": "ComplexItem"}]}}',
            r"mission.items\[0\] is a 'ComplexItem'",
        ),
        (
            '{"fileType": "Plan", "mission": {"plannedHomePosition": [1, 2, 0], "cruiseSpeed": 1,'
            ' "hoverSpeed": 1, "items": [{"type": "SimpleItem", "params": [0,0,0,0,1,2,-1],'
            ' "command": 16, "frame": 3, "autoContinue": 1}]}}',
            r"mission.items\[0\].autoContinue has the wrong type",
        ),
    ],
)
def test_malformed_files_name_the_file_and_what_is_wrong(tmp_path: Path, text: str, message: str) -> None:
    path = tmp_path / "bad.mission"
    path.write_text(text)
    with pytest.raises(InputError, match=message) as info:
        read_mission(path)
    assert str(path) in str(info.value)


def test_missing_file_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        read_mission(tmp_path / "absent.plan")
