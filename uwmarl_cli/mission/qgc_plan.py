"""QGroundControl `.plan` files (JSON), in the shape QGroundControl itself saves for ArduSub."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from uwmarl_cli._atomic import write_text
from uwmarl_cli.errors import InputError
from uwmarl_cli.mission.model import Mission, MissionItem
from uwmarl_cli.mission.rules import validate_ardusub

_FIRMWARE_ARDUPILOT = 3
_VEHICLE_SUBMARINE = 12
_ALTITUDE_MODE_RELATIVE = 1  # QGroundControl's AltMode for frame 3


def plan_json(mission: Mission) -> dict[str, Any]:
    """Return the `.plan` document of `mission` (QGroundControl file version 1, mission version 2)."""
    items = []
    for seq, item in enumerate(mission.items, start=1):
        entry: dict[str, Any] = {
            "autoContinue": item.autocontinue,
            "command": item.command,
            "doJumpId": seq,
            "frame": item.frame,
            "params": [None if math.isnan(p) else p for p in item.params],
            "type": "SimpleItem",
        }
        if item.positional:
            # QGroundControl adds these to every item that specifies an altitude.
            entry |= {
                "AMSLAltAboveTerrain": None,
                "Altitude": item.alt_m,
                "AltitudeMode": _ALTITUDE_MODE_RELATIVE,
            }
        items.append(entry)
    return {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "groundStation": "uwmarl",
        "mission": {
            "cruiseSpeed": mission.cruise_speed_m_s,
            "firmwareType": _FIRMWARE_ARDUPILOT,
            "globalPlanAltitudeMode": _ALTITUDE_MODE_RELATIVE,
            "hoverSpeed": mission.hover_speed_m_s,
            "items": items,
            "plannedHomePosition": [mission.home_lat_deg, mission.home_lon_deg, mission.home_alt_m],
            "vehicleType": _VEHICLE_SUBMARINE,
            "version": 2,
        },
        "rallyPoints": {"points": [], "version": 2},
        "version": 1,
    }


def write_plan(path: Path, mission: Mission) -> None:
    """Check `mission` against ArduSub's rules, then write it atomically as a QGroundControl `.plan`."""
    validate_ardusub(mission, max_items=None)
    write_text(path, json.dumps(plan_json(mission), indent=4, sort_keys=True, allow_nan=False) + "\n")


def parse_plan(path: Path, text: str) -> Mission:
    """Read a `.plan` document's mission (SimpleItems only); raise `InputError` naming the bad key."""
    try:
        doc = json.loads(text)
    except ValueError as exc:
        raise InputError(path, f"not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        raise InputError(path, 'not a QGroundControl plan (no "fileType": "Plan")')
    mission = _key(path, doc, "mission", dict)
    home = _key(path, mission, "plannedHomePosition", list)
    if len(home) != 3 or not all(_is_number(v) for v in home):
        raise InputError(path, "mission.plannedHomePosition must be [lat, lon, alt] numbers")
    raw_items = _key(path, mission, "items", list)
    items = tuple(_parse_item(path, i, raw) for i, raw in enumerate(raw_items))
    return Mission(
        home_lat_deg=float(home[0]),
        home_lon_deg=float(home[1]),
        home_alt_m=float(home[2]),
        items=items,
        cruise_speed_m_s=float(_key(path, mission, "cruiseSpeed", (int, float))),
        hover_speed_m_s=float(_key(path, mission, "hoverSpeed", (int, float))),
    )


def _parse_item(path: Path, index: int, raw: Any) -> MissionItem:
    where = f"mission.items[{index}]"
    if not isinstance(raw, dict):
        raise InputError(path, f"{where} is not an object")
    kind = raw.get("type")
    if kind != "SimpleItem":
        raise InputError(path, f"{where} is a {kind!r}; only SimpleItems are read (export it as .waypoints)")
    params = _key(path, raw, "params", list, where)
    if len(params) != 7 or not all(p is None or _is_number(p) for p in params):
        raise InputError(path, f"{where}.params must be 7 numbers or nulls")
    p = [math.nan if v is None else float(v) for v in params]
    return MissionItem(
        command=_key(path, raw, "command", int, where),
        frame=_key(path, raw, "frame", int, where),
        param1=p[0],
        param2=p[1],
        param3=p[2],
        param4=p[3],
        lat_deg=p[4],
        lon_deg=p[5],
        alt_m=p[6],
        autocontinue=_key(path, raw, "autoContinue", bool, where),
    )


def _key(path: Path, obj: dict[str, Any], key: str, kind: type | tuple[type, ...], where: str = "") -> Any:
    name = f"{where}.{key}" if where else key
    if key not in obj:
        raise InputError(path, f"missing key {name}")
    value = obj[key]
    # JSON true/false are Python bools, which are ints: never accept one for the other.
    if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
        raise InputError(path, f"{name} has the wrong type ({type(value).__name__})")
    return value


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)
