"""Mission plans: the typed record, ArduSub's rules, and the `.plan` and `QGC WPL 110` formats."""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from uwmarl_cli.mission.files import read_mission
    from uwmarl_cli.mission.model import (
        ARDUSUB_AUTO_COMMANDS,
        MAV_FRAME_GLOBAL_RELATIVE_ALT,
        Mission,
        MissionItem,
        change_speed,
        return_to_launch,
        waypoint,
    )
    from uwmarl_cli.mission.qgc_plan import plan_json, write_plan
    from uwmarl_cli.mission.rules import Region, inside, validate_ardusub
    from uwmarl_cli.mission.waypoints import waypoints_text, write_waypoints
else:
    from uwmarl_cli._lazy import exports

    __getattr__, __dir__ = exports(__name__, __file__)

__all__ = [
    "ARDUSUB_AUTO_COMMANDS",
    "MAV_FRAME_GLOBAL_RELATIVE_ALT",
    "Mission",
    "MissionItem",
    "Region",
    "change_speed",
    "inside",
    "plan_json",
    "read_mission",
    "return_to_launch",
    "validate_ardusub",
    "waypoint",
    "waypoints_text",
    "write_plan",
    "write_waypoints",
]
