"""`QGC WPL 110` text files (MAVProxy's `wp load`/`wp save`, Mission Planner, QGroundControl export)."""

from __future__ import annotations

from pathlib import Path

from uwmarl_cli._atomic import write_text
from uwmarl_cli.errors import InputError
from uwmarl_cli.mission.model import MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, Mission, MissionItem
from uwmarl_cli.mission.rules import validate_ardusub

HEADER = "QGC WPL 110"


def waypoints_text(mission: Mission) -> str:
    """Return the `QGC WPL 110` text of `mission`: header, home as line 0, then one line per item.

    Columns (tab-separated): INDEX CURRENT FRAME COMMAND P1 P2 P3 P4 LAT LON ALT AUTOCONTINUE.
    Numbers are written in Python's shortest round-trip form, so reading gives the same floats.
    """
    home = MissionItem(
        command=MAV_CMD_NAV_WAYPOINT,
        frame=MAV_FRAME_GLOBAL,
        lat_deg=mission.home_lat_deg,
        lon_deg=mission.home_lon_deg,
        alt_m=mission.home_alt_m,
    )
    lines = [HEADER]
    for seq, item in enumerate((home, *mission.items)):
        current = 1 if seq == 0 else 0
        fields = [str(seq), str(current), str(item.frame), str(item.command)]
        fields += [repr(float(p)) for p in item.params]
        fields.append(str(int(item.autocontinue)))
        lines.append("\t".join(fields))
    return "\n".join(lines) + "\n"


def write_waypoints(path: Path, mission: Mission) -> None:
    """Check `mission` against ArduSub's rules, then write it atomically as `QGC WPL 110`."""
    validate_ardusub(mission, max_items=None)
    write_text(path, waypoints_text(mission))


def parse_waypoints(path: Path, text: str) -> Mission:
    """Read `QGC WPL 110` text (line 0 is home); raise `InputError` naming the bad line.

    The format carries no planning speeds: the mission gets the BlueROV2 defaults.
    """
    lines = text.splitlines()
    if not lines or lines[0].strip() != HEADER:
        raise InputError(path, f"first line is not {HEADER!r}")
    rows: list[MissionItem] = []
    for number, line in enumerate(lines[1:], start=2):
        if not line.strip() or line.startswith("#"):
            continue
        cols = line.split()
        if len(cols) != 12:
            raise InputError(path, f"line {number}: {len(cols)} columns, expected 12")
        try:
            seq, frame, command, autocontinue = int(cols[0]), int(cols[2]), int(cols[3]), int(cols[11])
            p = [float(c) for c in cols[4:11]]
        except ValueError as exc:
            raise InputError(path, f"line {number}: {exc}") from None
        if seq != len(rows):
            raise InputError(path, f"line {number}: index {seq}, expected {len(rows)}")
        rows.append(MissionItem(command, frame, p[0], p[1], p[2], p[3], p[4], p[5], p[6], bool(autocontinue)))
    if not rows:
        raise InputError(path, "no home line (index 0)")
    home = rows[0]
    return Mission(
        home_lat_deg=home.lat_deg,
        home_lon_deg=home.lon_deg,
        home_alt_m=home.alt_m,
        items=tuple(rows[1:]),
    )
