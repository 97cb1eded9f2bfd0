"""Reading a mission file of either format, told apart by its content rather than its suffix."""

from __future__ import annotations

from pathlib import Path

from uwmarl_cli.errors import InputError, reading
from uwmarl_cli.mission.model import Mission
from uwmarl_cli.mission.qgc_plan import parse_plan
from uwmarl_cli.mission.waypoints import HEADER, parse_waypoints


def read_mission(path: Path) -> Mission:
    """Read a QGroundControl `.plan` or a `QGC WPL 110` file; raise `InputError` for anything else."""
    with reading(path):
        text = path.read_text(encoding="utf-8")
    head = text.lstrip()
    if head.startswith(HEADER):
        return parse_waypoints(path, text)
    if head.startswith("{"):
        return parse_plan(path, text)
    raise InputError(path, f"neither a QGroundControl .plan (JSON) nor a {HEADER!r} file")
