"""ArduSub's rules for a mission, checked before any file is written or anything is uploaded."""

from __future__ import annotations

import math
from collections.abc import Sequence

from uwmarl_cli.errors import MissionError
from uwmarl_cli.mission.model import (
    ARDUSUB_AUTO_COMMANDS,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_MISSION,
    Mission,
    MissionItem,
)

#: A region as a polygon of (lat_deg, lon_deg) vertices (closing vertex optional).
Region = Sequence[tuple[float, float]]


#: Why an empty mission is refused, and the way to erase a vehicle's mission on purpose.
EMPTY_MISSION = (
    "the mission has no items: uploading it would erase the vehicle's mission; "
    "`uwmarl upload --clear` does that on purpose"
)


def validate_ardusub(
    mission: Mission,
    *,
    max_items: int | None,
    region: Region | None = None,
    max_depth_m: float | None = None,
    allow_empty: bool = False,
) -> None:
    """Raise `MissionError` naming the first item (sequence number, home = 0) that ArduSub would refuse.

    Rules: the mission has items (an empty one would wipe the vehicle's mission; `allow_empty`
    when that is the point); every command is one ArduSub runs in AUTO (`ARDUSUB_AUTO_COMMANDS`);
    a positional command is in frame 3 (MAV_FRAME_GLOBAL_RELATIVE_ALT) with altitude ≤ 0 (depth
    is a negative altitude), no deeper than `max_depth_m` (the vehicle's rating; None: not
    checked) and, when `region` is given, lies inside it (lat = lon = 0 means "where the
    vehicle is" and is not checked); a command without a position is in frame 2 or 3; a
    DO_CHANGE_SPEED asks for a speed > 0; the mission plus home fits in `max_items` (None: not
    checked).
    """
    if not mission.items and not allow_empty:
        raise MissionError(EMPTY_MISSION)
    _check_position(0, "home", mission.home_lat_deg, mission.home_lon_deg, mission.home_alt_m)
    for seq, item in enumerate(mission.items, start=1):
        _check_item(seq, item, region)
        if max_depth_m is not None and item.positional and -item.alt_m > max_depth_m:
            raise MissionError(
                f"item {seq} ({item.name}): depth {-item.alt_m:g} m is beyond the vehicle's rating of {max_depth_m:g} m"
            )
    if max_items is not None and len(mission.items) + 1 > max_items:
        raise MissionError(
            f"mission has {len(mission.items)} items plus home, more than the vehicle's limit "
            f"of {max_items} items; split it or lower the number of cells"
        )


def _check_item(seq: int, item: MissionItem, region: Region | None) -> None:
    where = f"item {seq} ({item.name})"
    if item.command not in ARDUSUB_AUTO_COMMANDS:
        allowed = ", ".join(f"{n} {name}" for n, name in ARDUSUB_AUTO_COMMANDS.items())
        raise MissionError(f"{where}: ArduSub does not run this command in AUTO; allowed: {allowed}")
    for number, value in enumerate(item.params[:4], start=1):
        if math.isinf(value):
            raise MissionError(f"{where}: param{number} is {value}")
    if item.command == MAV_CMD_DO_CHANGE_SPEED and not (math.isfinite(item.param2) and item.param2 > 0):
        raise MissionError(f"{where}: speed (param2) {item.param2} m/s; ArduSub needs a speed > 0")
    if not item.positional:
        if item.frame not in (MAV_FRAME_MISSION, MAV_FRAME_GLOBAL_RELATIVE_ALT):
            raise MissionError(f"{where}: frame {item.frame}; a command without a position uses frame 2 or 3")
        return
    if item.frame != MAV_FRAME_GLOBAL_RELATIVE_ALT:
        raise MissionError(
            f"{where}: frame {item.frame}; ArduSub runs only frame 3 (MAV_FRAME_GLOBAL_RELATIVE_ALT, "
            "altitude relative to the surface)"
        )
    _check_position(seq, item.name, item.lat_deg, item.lon_deg, item.alt_m)
    if item.alt_m > 0:
        raise MissionError(
            f"{where}: altitude {item.alt_m} m is above the surface; depth is a negative altitude"
        )
    here = item.lat_deg == 0 and item.lon_deg == 0
    if region is not None and not here and not inside(region, item.lat_deg, item.lon_deg):
        raise MissionError(f"{where}: position {item.lat_deg}, {item.lon_deg} is outside the region")


def _check_position(seq: int, name: str, lat_deg: float, lon_deg: float, alt_m: float) -> None:
    if not (math.isfinite(lat_deg) and -90 <= lat_deg <= 90):
        raise MissionError(f"item {seq} ({name}): latitude {lat_deg} is not in [-90, 90]")
    if not (math.isfinite(lon_deg) and -180 <= lon_deg <= 180):
        raise MissionError(f"item {seq} ({name}): longitude {lon_deg} is not in [-180, 180]")
    if not math.isfinite(alt_m):
        raise MissionError(f"item {seq} ({name}): altitude {alt_m} is not a number")


def inside(region: Region, lat_deg: float, lon_deg: float) -> bool:
    """Return True when the point is inside the polygon or on its boundary (even-odd rule)."""
    vertices = list(region)
    if len(vertices) < 3:
        raise MissionError(f"region needs at least 3 vertices, got {len(vertices)}")
    result = False
    for (lat_a, lon_a), (lat_b, lon_b) in zip(vertices, vertices[1:] + vertices[:1], strict=True):
        if _on_segment(lat_deg, lon_deg, lat_a, lon_a, lat_b, lon_b):
            return True
        if (lat_a > lat_deg) != (lat_b > lat_deg):
            crossing_lon = lon_a + (lat_deg - lat_a) * (lon_b - lon_a) / (lat_b - lat_a)
            if lon_deg < crossing_lon:
                result = not result
    return result


def _on_segment(lat: float, lon: float, lat_a: float, lon_a: float, lat_b: float, lon_b: float) -> bool:
    # A cell centre on the edge of a bounding box is inside; 1e-9 degrees is well below degE7.
    cross = (lat_b - lat_a) * (lon - lon_a) - (lon_b - lon_a) * (lat - lat_a)
    if abs(cross) > 1e-9 * max(1.0, abs(lat_b - lat_a) + abs(lon_b - lon_a)):
        return False
    return min(lat_a, lat_b) - 1e-9 <= lat <= max(lat_a, lat_b) + 1e-9 and (
        min(lon_a, lon_b) - 1e-9 <= lon <= max(lon_a, lon_b) + 1e-9
    )
