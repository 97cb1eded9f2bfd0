"""The mission record: typed items as ArduSub stores them, home first on the wire (docs/design.md §9)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from uwmarl_cli.errors import MissionError

# MAV_FRAME values a mission uses.
MAV_FRAME_GLOBAL = 0
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_RETURN_TO_LAUNCH = 20
MAV_CMD_DO_CHANGE_SPEED = 178

#: Commands ArduSub runs in AUTO (ArduSub `Sub::start_command`), by MAV_CMD number. Any other
#: command is skipped by the vehicle when the mission runs, so the tool refuses it up front.
ARDUSUB_AUTO_COMMANDS: dict[int, str] = {
    16: "NAV_WAYPOINT",
    17: "NAV_LOITER_UNLIM",
    18: "NAV_LOITER_TURNS",
    19: "NAV_LOITER_TIME",
    20: "NAV_RETURN_TO_LAUNCH",
    21: "NAV_LAND",  # surfaces on ArduSub
    82: "NAV_SPLINE_WAYPOINT",
    92: "NAV_GUIDED_ENABLE",
    93: "NAV_DELAY",
    112: "CONDITION_DELAY",
    114: "CONDITION_DISTANCE",
    115: "CONDITION_YAW",
    178: "DO_CHANGE_SPEED",
    179: "DO_SET_HOME",
    201: "DO_SET_ROI",
    205: "DO_MOUNT_CONTROL",
    222: "DO_GUIDED_LIMITS",
}

#: Commands whose params 5–7 are a position (lat, lon, altitude); the rest carry no position.
POSITIONAL_COMMANDS: frozenset[int] = frozenset({16, 17, 18, 19, 21, 82, 179, 201})

#: QGroundControl's planning speeds for a BlueROV2 (m/s); used for its time estimates only.
DEFAULT_CRUISE_SPEED_M_S = 1.0
DEFAULT_HOVER_SPEED_M_S = 0.5


@dataclass(frozen=True)
class MissionItem:
    """One mission command with its seven parameters; NaN in a parameter means "vehicle default"."""

    command: int
    frame: int = MAV_FRAME_GLOBAL_RELATIVE_ALT
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    lat_deg: float = 0.0
    lon_deg: float = 0.0
    alt_m: float = 0.0  # in frame 3 relative to home (the surface): depth is negative
    autocontinue: bool = True

    @property
    def params(self) -> tuple[float, float, float, float, float, float, float]:
        """The seven parameters in MAVLink order: param1–4, latitude, longitude, altitude."""
        return (self.param1, self.param2, self.param3, self.param4, self.lat_deg, self.lon_deg, self.alt_m)

    @property
    def name(self) -> str:
        """The command's MAV_CMD name without its prefix, or its number when ArduSub does not run it."""
        return ARDUSUB_AUTO_COMMANDS.get(self.command, f"command {self.command}")

    @property
    def positional(self) -> bool:
        """True when params 5–7 are a position the vehicle goes to or looks at."""
        return self.command in POSITIONAL_COMMANDS


@dataclass(frozen=True)
class Mission:
    """A mission for one vehicle: home (sequence 0 on ArduPilot) and the items that follow it."""

    home_lat_deg: float
    home_lon_deg: float
    items: tuple[MissionItem, ...]
    cruise_speed_m_s: float = DEFAULT_CRUISE_SPEED_M_S
    hover_speed_m_s: float = DEFAULT_HOVER_SPEED_M_S
    home_alt_m: float = 0.0  # absolute; ArduSub replaces home with its own surface position anyway


def quantize_deg(value_deg: float) -> float:
    """Round degrees to the 1e-7 steps (degE7) that MISSION_ITEM_INT carries."""
    return round(value_deg * 1e7) / 1e7


def waypoint(lat_deg: float, lon_deg: float, depth_m: float, hold_s: float = 0.0) -> MissionItem:
    """Return a NAV_WAYPOINT at `depth_m` below the surface, holding `hold_s` seconds there.

    Values are rounded to what ArduSub stores (degE7, centimetres of altitude, whole seconds of
    hold), so the mission read back from the vehicle equals the one written.
    """
    if not (math.isfinite(depth_m) and math.isfinite(hold_s)):
        raise MissionError(f"waypoint needs finite depth and hold, got {depth_m!r} m and {hold_s!r} s")
    return MissionItem(
        command=MAV_CMD_NAV_WAYPOINT,
        frame=MAV_FRAME_GLOBAL_RELATIVE_ALT,
        param1=float(round(hold_s)),
        lat_deg=quantize_deg(lat_deg),
        lon_deg=quantize_deg(lon_deg),
        alt_m=-round(depth_m, 2) + 0.0,  # + 0.0 turns -0.0 into 0.0
    )


def change_speed(speed_m_s: float) -> MissionItem:
    """Return a DO_CHANGE_SPEED to `speed_m_s` over ground (param2; param3 −1 leaves the throttle alone)."""
    if not (math.isfinite(speed_m_s) and speed_m_s > 0):
        raise MissionError(f"change of speed needs a finite speed > 0 m/s, got {speed_m_s!r}")
    return MissionItem(
        command=MAV_CMD_DO_CHANGE_SPEED,
        frame=MAV_FRAME_MISSION,
        param1=1.0,  # ground speed (ArduSub sets its horizontal speed from param2 whatever the type)
        param2=round(speed_m_s, 2),
        param3=-1.0,
    )


def return_to_launch() -> MissionItem:
    """Return a NAV_RETURN_TO_LAUNCH: ArduSub goes back to home, where it armed on the surface."""
    return MissionItem(command=MAV_CMD_NAV_RETURN_TO_LAUNCH, frame=MAV_FRAME_MISSION)
