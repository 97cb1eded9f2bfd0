"""ArduSub's mission rules: each violation is refused with the item's sequence number and the rule."""

from __future__ import annotations

import dataclasses

import pytest

from uwmarl_cli.errors import MissionError
from uwmarl_cli.mission import (
    Mission,
    MissionItem,
    change_speed,
    inside,
    return_to_launch,
    validate_ardusub,
    waypoint,
)

HOME = (40.4850, -74.4360)
BOX = [(40.4840, -74.4370), (40.4840, -74.4350), (40.4860, -74.4350), (40.4860, -74.4370)]


def _mission(*items: MissionItem) -> Mission:
    return Mission(home_lat_deg=HOME[0], home_lon_deg=HOME[1], items=items)


def _ok() -> list[MissionItem]:
    return [waypoint(HOME[0], HOME[1], 2.0, 6), waypoint(40.4855, -74.4355, 3.0, 6)]


def test_a_valid_survey_passes_every_rule() -> None:
    extras = [
        MissionItem(command=178, frame=2, param1=1, param2=0.5, param3=-1),
        MissionItem(command=115, frame=2, param1=90),
        MissionItem(command=19, param1=10, lat_deg=40.485, lon_deg=-74.436, alt_m=-1),
        MissionItem(command=20, frame=3),
    ]
    validate_ardusub(_mission(*_ok(), *extras), max_items=7, region=BOX)


@pytest.mark.parametrize(
    ("bad", "message"),
    [
        (
            dataclasses.replace(waypoint(*HOME, 2.0), alt_m=1.5),
            r"item 2 \(NAV_WAYPOINT\): altitude 1.5 m is above",
        ),
        (
            dataclasses.replace(waypoint(*HOME, 2.0), frame=0),
            r"item 2 \(NAV_WAYPOINT\): frame 0; ArduSub runs only frame 3",
        ),
        (dataclasses.replace(waypoint(*HOME, 2.0), frame=10), r"item 2 \(NAV_WAYPOINT\): frame 10"),
        (
            MissionItem(command=22, alt_m=-1),
            r"item 2 \(command 22\): ArduSub does not run this command in AUTO",
        ),
        (
            MissionItem(command=178, frame=0, param2=1),
            r"item 2 \(DO_CHANGE_SPEED\): frame 0; a command without",
        ),
        (
            waypoint(40.4870, -74.4360, 2.0),
            r"item 2 \(NAV_WAYPOINT\): position 40.487, -74.436 is outside the region",
        ),
        (dataclasses.replace(waypoint(*HOME, 2.0), lat_deg=95.0), r"item 2 \(NAV_WAYPOINT\): latitude 95.0"),
        (
            dataclasses.replace(waypoint(*HOME, 2.0), alt_m=float("nan")),
            r"item 2 \(NAV_WAYPOINT\): altitude nan",
        ),
        (
            dataclasses.replace(waypoint(*HOME, 2.0), param1=float("inf")),
            r"item 2 \(NAV_WAYPOINT\): param1 is inf",
        ),
    ],
)
def test_each_rule_names_the_item_and_what_is_wrong(bad: MissionItem, message: str) -> None:
    with pytest.raises(MissionError, match=message):
        validate_ardusub(_mission(_ok()[0], bad), max_items=None, region=BOX)


def test_item_limit_counts_home() -> None:
    mission = _mission(*_ok())
    validate_ardusub(mission, max_items=3)
    with pytest.raises(MissionError, match="2 items plus home, more than the vehicle's limit of 2"):
        validate_ardusub(mission, max_items=2)


def test_bad_home_is_item_zero() -> None:
    with pytest.raises(MissionError, match=r"item 0 \(home\): longitude 200"):
        validate_ardusub(Mission(HOME[0], 200.0, items=()), max_items=None, allow_empty=True)


def test_here_position_is_not_checked_against_the_region() -> None:
    # lat = lon = 0 means "where the vehicle is now" on ArduSub, not the Gulf of Guinea.
    validate_ardusub(_mission(MissionItem(command=16, alt_m=-2)), max_items=None, region=BOX)


def test_region_boundary_and_corners_are_inside() -> None:
    assert inside(BOX, 40.4840, -74.4360)  # on an edge
    assert inside(BOX, 40.4860, -74.4350)  # a corner
    assert inside(BOX, 40.4850, -74.4360)
    assert not inside(BOX, 40.48601, -74.4360)
    triangle = [(0.0, 0.0), (0.0, 2.0), (2.0, 0.0)]
    assert inside(triangle, 0.5, 0.5)
    assert not inside(triangle, 1.5, 1.5)


def test_region_needs_three_vertices() -> None:
    with pytest.raises(MissionError, match="at least 3 vertices"):
        inside([(0.0, 0.0), (1.0, 1.0)], 0.5, 0.5)


def test_waypoint_rounds_to_what_ardusub_stores() -> None:
    item = waypoint(40.123456789, -74.987654321, depth_m=2.3456, hold_s=5.6)
    assert (item.lat_deg, item.lon_deg) == (40.1234568, -74.9876543)
    assert item.alt_m == -2.35
    assert item.param1 == 6.0
    assert item.frame == 3 and item.command == 16
    assert waypoint(1, 2, 0.0).alt_m == 0.0


def test_waypoint_refuses_non_finite_depth() -> None:
    with pytest.raises(MissionError, match="finite depth"):
        waypoint(1, 2, float("nan"))


def test_an_empty_mission_is_refused_unless_asked_for() -> None:
    with pytest.raises(MissionError, match="the mission has no items: uploading it would erase"):
        validate_ardusub(Mission(*HOME, items=()), max_items=None)
    validate_ardusub(Mission(*HOME, items=()), max_items=None, allow_empty=True)


def test_change_of_speed_needs_a_speed_and_depths_stay_within_the_rating() -> None:
    validate_ardusub(_mission(change_speed(0.5), *_ok()), max_items=None, max_depth_m=3.0)
    with pytest.raises(MissionError, match=r"item 1 \(DO_CHANGE_SPEED\): speed \(param2\) 0.0 m/s"):
        validate_ardusub(_mission(dataclasses.replace(change_speed(0.5), param2=0.0), *_ok()), max_items=None)
    with pytest.raises(
        MissionError, match=r"item 2 \(NAV_WAYPOINT\): depth 3 m is beyond the vehicle's rating of 2.5 m"
    ):
        validate_ardusub(_mission(*_ok()), max_items=None, max_depth_m=2.5)
    with pytest.raises(MissionError, match="change of speed needs a finite speed > 0"):
        change_speed(float("inf"))


def test_return_to_launch_carries_no_position() -> None:
    item = return_to_launch()
    assert (item.command, item.frame, item.positional) == (20, 2, False)
    validate_ardusub(_mission(*_ok(), item), max_items=None, region=BOX)
