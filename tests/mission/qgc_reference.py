"""QGroundControl's own ArduSub test plan, typed in by hand as a reference for the `.plan` shape.

Origin: `test/plans/ArduPilotSITL-ArduSub.plan` in the mavlink/qgroundcontrol repository (the
plan QGroundControl's tests load for an ArduSub SITL vehicle). Item 2 uses frame 0 (absolute
altitude), which ArduSub refuses when the mission runs; the other items show the two item shapes:
with an altitude (NAV_WAYPOINT, LOITER_TIME) and without (DO_CHANGE_SPEED).
"""

from __future__ import annotations

from typing import Any


def _nav(command: int, jump: int, frame: int, mode: int, params: list[Any]) -> dict[str, Any]:
    return {
        "AMSLAltAboveTerrain": None,
        "Altitude": params[6],
        "AltitudeMode": mode,
        "autoContinue": True,
        "command": command,
        "doJumpId": jump,
        "frame": frame,
        "params": params,
        "type": "SimpleItem",
    }


QGC_ARDUSUB_PLAN: dict[str, Any] = {
    "fileType": "Plan",
    "geoFence": {"circles": [], "polygons": [], "version": 2},
    "groundStation": "QGroundControl",
    "mission": {
        "cruiseSpeed": 15,
        "firmwareType": 3,
        "globalPlanAltitudeMode": 0,
        "hoverSpeed": 5,
        "items": [
            _nav(16, 1, 3, 1, [0, 0, 0, None, -35.3497863, 149.1817532, -5]),
            _nav(16, 2, 0, 2, [0, 0, 0, None, -35.363261, 149.1982764, 569.0]),
            _nav(16, 3, 3, 1, [0, 0, 0, None, -35.3902103, 149.1982764, -10]),
            {
                "autoContinue": True,
                "command": 178,
                "doJumpId": 4,
                "frame": 2,
                "params": [1, 1, -1, 0, 0, 0, 0],
                "type": "SimpleItem",
            },
            _nav(19, 5, 3, 1, [20, 0, 0, 0, -35.3902103, 149.16523, -20]),
            _nav(16, 6, 0, 2, [0, 0, 0, None, -35.3902103, 149.1321836, 579.0]),
            _nav(16, 7, 3, 1, [0, 0, 0, None, -35.3605661, 149.16523, 0]),
        ],
        "plannedHomePosition": [-35.363261, 149.16523, 584.0],
        "vehicleType": 12,
        "version": 2,
    },
    "rallyPoints": {"points": [], "version": 2},
    "version": 1,
}
