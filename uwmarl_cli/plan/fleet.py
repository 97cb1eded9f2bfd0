"""The fleet file (`fleet.toml`): the vehicles, where they start and how much energy they have.

Format (TOML; every key but `sysid` is optional and falls back to `[defaults]`, then to the
BlueROV2 defaults in `BLUEROV2_DEFAULTS`)::

    [defaults]
    cruise_speed_m_s = 0.5

    [vehicles.sys1]
    sysid = 1
    start = "logs"                      # or start_lat_deg = 40.1 and start_lon_deg = -74.2
    energy_pct = 80                     # or energy_wh = 200, or energy = "logs"

    [vehicles.sys2]
    sysid = 2
    start_lat_deg = 40.1
    start_lon_deg = -74.2
    energy_wh = 150.0

Keys for the mission (all optional): `role = "submerged"` (samples at `sampling_depth_m`) or
`"surface"` (a surface vehicle: every item at depth 0); `depth_rating_m` (100 m for a BlueROV2,
300 m with the deep-water kit, the most this tool accepts), which `sampling_depth_m` must not
exceed; `end = "return"` (a last waypoint back at the start, on the surface) or `"rtl"`
(ArduSub's RETURN_TO_LAUNCH); `mission_time_s`, the longest mission the vehicle may run
(default: energy alone limits it); `position_accuracy_m`, how well the vehicle knows where it
is (default 2.5 m for GPS on the surface, 1 m for DVL/UGPS submerged).

`start = "logs"` takes the vehicle's last position in `samples.parquet` (rows whose `vehicle`
label before the `@` is the vehicle id or `sys<sysid>`). `energy = "logs"` takes the battery
percentage (BATTERY_STATUS / SYS_STATUS) of that vehicle's latest log from the ingest report
`ingest.json`, as a share of `capacity_wh`; a log without one stops planning with an error.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uwmarl_cli.errors import ConfigError, NoDataError, read_toml

if TYPE_CHECKING:
    import pandas as pd

    from uwmarl_cli.ingest.artifact import VehicleSummary

#: Bounds of a vehicle's cruise speed and time per cell that a survey can have.
MIN_SPEED_M_S = 0.001
MAX_HOLD_S = 86_400.0
#: Upper bounds no BlueROV2-class vehicle comes near: beyond them a value is a typo.
MAX_SPEED_M_S = 10.0
MAX_POWER_W = 100_000.0
MAX_CAPACITY_WH = 100_000.0
#: The longest mission budget accepted: a week, far beyond any battery.
MAX_MISSION_S = 7 * 86_400.0

#: Documented defaults for a BlueROV2 (heavy or standard) on the Blue Robotics 14.8 V, 18 Ah
#: Li-ion battery: survey speed well under its ~1.5 m/s maximum, an average electrical draw
#: that gives the 2-4 h endurance Blue Robotics quotes, the paper's ~6 s per cell, and the
#: ~700 mission items ArduSub can store on a Pixhawk-class autopilot.
BLUEROV2_DEFAULTS: dict[str, float] = {
    "capacity_wh": 266.4,
    "energy_pct": 100.0,
    "reserve_pct": 20.0,
    "cruise_speed_m_s": 0.5,
    "power_w": 100.0,
    "time_per_cell_s": 6.0,
    "reward_threshold": 0.0,
    "sampling_depth_m": 1.0,
    "max_mission_items": 700,
}

#: What a BlueROV2 can dive to: the standard enclosures, and the deep-water kit (the most accepted).
DEPTH_RATING_M = 100.0
MAX_DEPTH_RATING_M = 300.0
#: Horizontal position accuracy by role: GPS at the surface, DVL or UGPS submerged.
POSITION_ACCURACY_M = {"surface": 2.5, "submerged": 1.0}
ROLES = ("submerged", "surface")
ENDS = ("return", "rtl")

_FROM_LOGS = "logs"
# Vehicle ids name the mission files, so they must be safe file names.
_ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
_NUMBER_KEYS = (
    "capacity_wh",
    "reserve_pct",
    "cruise_speed_m_s",
    "power_w",
    "time_per_cell_s",
    "reward_threshold",
    "sampling_depth_m",
)
_ENERGY_KEYS = frozenset({"energy_wh", "energy_pct", "energy"})
_VEHICLE_KEYS = frozenset(
    {
        "sysid",
        "start",
        "start_lat_deg",
        "start_lon_deg",
        "max_mission_items",
        "role",
        "end",
        "depth_rating_m",
        "mission_time_s",
        "position_accuracy_m",
        *_NUMBER_KEYS,
        *_ENERGY_KEYS,
    }
)
_DEFAULT_KEYS = _VEHICLE_KEYS - {"sysid", "start_lat_deg", "start_lon_deg"}


@dataclass(frozen=True)
class _Craft:
    """What a vehicle is and can do, as its fleet table gives it: every key but its start and energy.

    The mission keys default as in the fleet file, so a vehicle built in code need not name them.
    """

    id: str
    sysid: int
    capacity_wh: float
    reserve_pct: float
    cruise_speed_m_s: float
    power_w: float
    time_per_cell_s: float
    reward_threshold: float
    sampling_depth_m: float  # 0 for a surface vehicle
    max_mission_items: int
    role: str = "submerged"  # ROLES
    end: str = "return"  # ENDS
    depth_rating_m: float = DEPTH_RATING_M
    mission_time_s: float = math.inf  # inf: no limit but energy
    position_accuracy_m: float = POSITION_ACCURACY_M["submerged"]


@dataclass(frozen=True, kw_only=True)
class VehicleSpec(_Craft):
    """One vehicle as the fleet file gives it; start and energy may still say "from the logs"."""

    start_lat_deg: float | None  # None: the last position in the logs
    start_lon_deg: float | None
    energy_wh: float | None  # None: from BATTERY_STATUS in the logs

    @property
    def start_from_logs(self) -> bool:
        """Whether the start position is the vehicle's last position in the samples table."""
        return self.start_lat_deg is None

    @property
    def energy_from_logs(self) -> bool:
        """Whether the remaining energy comes from the battery column of the samples table."""
        return self.energy_wh is None


@dataclass(frozen=True, kw_only=True)
class Vehicle(_Craft):
    """A vehicle ready to plan with: start and energy resolved to numbers."""

    start_lat_deg: float
    start_lon_deg: float
    energy_wh: float

    @property
    def usable_energy_wh(self) -> float:
        """Energy the plan may spend: what is left above the reserve kept for recovery."""
        return max(0.0, self.energy_wh - self.reserve_pct / 100.0 * self.capacity_wh)

    def over_budget(self, energy_wh: float, time_s: float) -> bool:
        """Whether a mission drawing `energy_wh` over `time_s` exceeds the usable energy or the time budget."""
        return energy_wh > self.usable_energy_wh or time_s > self.mission_time_s

    def energy_for_wh(self, travel_m: float, cells: int) -> float:
        """Energy to travel `travel_m` at cruise speed and to hold on `cells` cells."""
        return self.power_w * self.time_for_s(travel_m, cells) / 3600.0

    def energy_over_wh(self, ms: int) -> float:
        """Energy drawn over `ms` milliseconds of mission time (the mission clock's unit)."""
        return self.power_w * (ms / 1000.0) / 3600.0

    def time_for_s(self, travel_m: float, cells: int) -> float:
        """Time to travel `travel_m` at cruise speed and to hold on `cells` cells."""
        return travel_m / self.cruise_speed_m_s + cells * self.time_per_cell_s


def load_fleet(path: Path) -> tuple[VehicleSpec, ...]:
    """Read and validate a fleet file; vehicles come back in the file's order.

    Raises:
        InputError: the file is missing or is not TOML.
        ConfigError: a key is unknown, missing, of the wrong type or out of range (the message
            names the file, the vehicle and the key).
    """
    raw = read_toml(path, "fleet file")
    unknown = sorted(set(raw) - {"defaults", "vehicles"})
    if unknown:
        raise ConfigError(
            f"{path}: unknown top-level key(s) {unknown}; expected [defaults] and [vehicles.<id>]"
        )
    defaults = _table(raw.get("defaults", {}), path, "[defaults]")
    _check_keys(defaults, _DEFAULT_KEYS, path, "[defaults]")
    vehicles = _table(raw.get("vehicles", {}), path, "[vehicles]")
    if not vehicles:
        raise ConfigError(f"{path}: no vehicles; add at least one [vehicles.<id>] table")
    specs = [
        _vehicle(vid, _table(table, path, f"vehicle {vid!r}"), defaults, path)
        for vid, table in vehicles.items()
    ]
    seen: dict[int, str] = {}
    for spec in specs:
        if spec.sysid in seen:
            raise ConfigError(
                f"{path}: vehicle {spec.id!r}: key 'sysid' = {spec.sysid} "
                f"is also used by {seen[spec.sysid]!r}"
            )
        seen[spec.sysid] = spec.id
    return tuple(specs)


def resolve_fleet(
    specs: Sequence[VehicleSpec],
    samples: pd.DataFrame,
    samples_path: Path,
    ingest_vehicles: Mapping[str, VehicleSummary],
    ingest_path: Path,
) -> tuple[Vehicle, ...]:
    """Turn "from the logs" starts and energies into numbers.

    Starts come from the samples table; energies from the per-vehicle summary of the ingest
    report (`ingest.json` "vehicles"), where ingest records the last BATTERY_STATUS or
    SYS_STATUS battery percentage of each log.

    Raises:
        NoDataError: a vehicle asks for its start or energy from the logs and the logs hold none.
    """
    return tuple(_resolve(s, samples, samples_path, ingest_vehicles, ingest_path) for s in specs)


def _resolve(
    spec: VehicleSpec,
    samples: pd.DataFrame,
    samples_path: Path,
    ingest_vehicles: Mapping[str, VehicleSummary],
    ingest_path: Path,
) -> Vehicle:
    lat, lon, energy = spec.start_lat_deg, spec.start_lon_deg, spec.energy_wh
    if lat is None or lon is None:
        labels = samples["vehicle"].astype(str)
        owned = [label for label in labels.unique() if owns(spec, label)]
        rows = samples[labels.isin(owned)].sort_values("time_ns", kind="stable")
        located = rows[rows["lat_deg"].notna() & rows["lon_deg"].notna()]
        if located.empty:
            raise NoDataError(
                samples_path,
                f"vehicle {spec.id!r}: no position from {_named(spec)} for start = \"logs\"; "
                "give start_lat_deg/start_lon_deg",
            )
        lat, lon = float(located["lat_deg"].iloc[-1]), float(located["lon_deg"].iloc[-1])
    if energy is None:
        energy = _battery_pct(spec, ingest_vehicles, ingest_path) / 100.0 * spec.capacity_wh
    fields = {f.name: getattr(spec, f.name) for f in dataclasses.fields(spec)}
    return Vehicle(**{**fields, "start_lat_deg": lat, "start_lon_deg": lon, "energy_wh": energy})


def owner_names(spec: VehicleSpec | Vehicle) -> tuple[str, ...]:
    """The names a log gives this fleet vehicle: its id and its MAVLink `sys<sysid>` (once when they are one)."""
    return tuple(dict.fromkeys((spec.id, f"sys{spec.sysid}")))


def owns(spec: VehicleSpec | Vehicle, label: str) -> bool:
    """Whether the samples' vehicle `label` is this fleet vehicle (by its id or `sys<sysid>`)."""
    # Log vehicles are labelled "<name>@<file>"; a fleet vehicle owns the labels with one of its names.
    return label.split("@", 1)[0] in owner_names(spec)


def _named(spec: VehicleSpec) -> str:
    """`a vehicle named 'sys1'`, or `… named 'rov' or 'sys1'`."""
    return "a vehicle named " + " or ".join(repr(name) for name in owner_names(spec))


def _battery_pct(
    spec: VehicleSpec, ingest_vehicles: Mapping[str, VehicleSummary], ingest_path: Path
) -> float:
    """The battery percentage of the vehicle's most recent log that reported one."""
    reported = [
        (ingest_vehicles[label].last_time_ns, pct)
        for label in sorted(ingest_vehicles)
        if owns(spec, label) and (pct := ingest_vehicles[label].battery_remaining_pct) is not None
    ]
    if not reported:
        raise NoDataError(
            ingest_path,
            f'vehicle {spec.id!r}: energy = "logs" needs a battery level (BATTERY_STATUS or '
            f"SYS_STATUS) from {_named(spec)}, and ingest "
            "recorded none; give energy_wh or energy_pct",
        )
    return min(100.0, max(0.0, max(reported)[1]))


def _table(value: Any, path: Path, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise ConfigError(f"{path}: {where} must be a table")
    return value


def _check_keys(table: dict[str, Any], allowed: frozenset[str], path: Path, where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ConfigError(f"{path}: {where}: unknown key(s) {unknown}; allowed: {sorted(allowed)}")


def _vehicle(vid: str, table: dict[str, Any], defaults: dict[str, Any], path: Path) -> VehicleSpec:
    where = f"{path}: vehicle {vid!r}"
    if not _ID_PATTERN.fullmatch(vid):
        raise ConfigError(f"{where}: the id must be letters, digits, '_', '-' or '.' (it names files)")
    _check_keys(table, _VEHICLE_KEYS, path, f"vehicle {vid!r}")
    if "sysid" not in table:
        raise ConfigError(f"{where}: missing key 'sysid' (its MAVLink system id, 1-255)")
    sysid = table["sysid"]
    if not _is_int(sysid) or not 1 <= sysid <= 255:
        raise ConfigError(f"{where}: key 'sysid' must be an integer 1-255, got {sysid!r}")
    merged = {**defaults, **table}
    capacity = _number(merged, "capacity_wh", where, 0.0, low_open=True, high=MAX_CAPACITY_WH)
    reserve = _number(merged, "reserve_pct", where, 0.0)
    if reserve >= 100.0:
        raise ConfigError(f"{where}: key 'reserve_pct' must be < 100, got {reserve:g}")
    items = merged.get("max_mission_items", BLUEROV2_DEFAULTS["max_mission_items"])
    if not _is_int(items) or items < 2:
        raise ConfigError(f"{where}: key 'max_mission_items' must be an integer >= 2, got {items!r}")
    start_lat, start_lon = _start(table, merged, where)
    role = _choice(merged, "role", ROLES, where)
    rating = _number(
        {"depth_rating_m": DEPTH_RATING_M, **merged}, "depth_rating_m", where, 0.0, True, MAX_DEPTH_RATING_M
    )
    depth = _number(merged, "sampling_depth_m", where, 0.0, high=rating)
    if role == "surface":
        if "sampling_depth_m" in table and depth != 0.0:
            raise ConfigError(
                f"{where}: key 'sampling_depth_m' = {depth:g} for role = \"surface\"; a surface vehicle stays at depth 0"
            )
        depth = 0.0
    time_s = _number(
        {"mission_time_s": math.inf, **merged},
        "mission_time_s",
        where,
        0.0,
        True,
        MAX_MISSION_S,
        finite=False,
    )
    accuracy = _number(
        {"position_accuracy_m": POSITION_ACCURACY_M[role], **merged},
        "position_accuracy_m",
        where,
        0.0,
        True,
        1000.0,
    )
    return VehicleSpec(
        id=vid,
        sysid=sysid,
        start_lat_deg=start_lat,
        start_lon_deg=start_lon,
        # A vehicle's own energy key replaces any energy key in [defaults].
        energy_wh=_energy(table if _ENERGY_KEYS & table.keys() else defaults, capacity, where),
        capacity_wh=capacity,
        reserve_pct=reserve,
        # The mission clock counts whole milliseconds in 64 bits: a crawl or a hold beyond these
        # bounds is a typo, not a survey.
        cruise_speed_m_s=_number(merged, "cruise_speed_m_s", where, MIN_SPEED_M_S, high=MAX_SPEED_M_S),
        power_w=_number(merged, "power_w", where, 0.0, high=MAX_POWER_W),
        time_per_cell_s=_number(merged, "time_per_cell_s", where, 0.0, high=MAX_HOLD_S),
        reward_threshold=_number(merged, "reward_threshold", where, -math.inf),
        sampling_depth_m=depth,
        max_mission_items=int(items),
        role=role,
        end=_choice(merged, "end", ENDS, where),
        depth_rating_m=rating,
        mission_time_s=time_s,
        position_accuracy_m=accuracy,
    )


def _choice(source: dict[str, Any], key: str, choices: tuple[str, ...], where: str) -> str:
    value = source.get(key, choices[0])
    if value not in choices:
        raise ConfigError(
            f"{where}: key {key!r} must be one of {', '.join(map(repr, choices))}, got {value!r}"
        )
    return str(value)


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _number(
    source: dict[str, Any],
    key: str,
    where: str,
    low: float,
    low_open: bool = False,
    high: float = math.inf,
    finite: bool = True,
) -> float:
    value = source.get(key, BLUEROV2_DEFAULTS.get(key))
    # `finite=False` lets a default of inf through (TOML users write no key for "no limit").
    if (
        not isinstance(value, int | float)
        or isinstance(value, bool)
        or math.isnan(value)
        or (finite and math.isinf(value))
    ):
        raise ConfigError(f"{where}: key {key!r} must be a number, got {value!r}")
    if value == math.inf:
        return math.inf
    if value < low or (low_open and value == low):
        raise ConfigError(f"{where}: key {key!r} must be {'>' if low_open else '>='} {low:g}, got {value!r}")
    if value > high:
        raise ConfigError(f"{where}: key {key!r} must be <= {high:g}, got {value!r}")
    return float(value)


def _start(table: dict[str, Any], merged: dict[str, Any], where: str) -> tuple[float | None, float | None]:
    has_latlon = "start_lat_deg" in table or "start_lon_deg" in table
    if "start" in table and has_latlon:
        raise ConfigError(f"{where}: give either key 'start' or 'start_lat_deg'/'start_lon_deg', not both")
    if has_latlon:
        lat = _number(table, "start_lat_deg", where, -90.0)
        lon = _number(table, "start_lon_deg", where, -180.0)
        if lat > 90.0 or lon > 180.0:
            raise ConfigError(
                f"{where}: start_lat_deg/start_lon_deg = {lat:g}/{lon:g} is not a position on Earth"
            )
        return lat, lon
    start = merged.get("start", _FROM_LOGS)
    if start != _FROM_LOGS:
        raise ConfigError(
            f"{where}: key 'start' must be \"logs\", got {start!r}; or give start_lat_deg/start_lon_deg"
        )
    return None, None


def _energy(source: dict[str, Any], capacity_wh: float, where: str) -> float | None:
    given = sorted(_ENERGY_KEYS & source.keys())
    if len(given) > 1:
        raise ConfigError(f"{where}: give one of {sorted(_ENERGY_KEYS)}, not {given}")
    if given == ["energy"]:
        if source["energy"] != _FROM_LOGS:
            raise ConfigError(
                f"{where}: key 'energy' must be \"logs\", got {source['energy']!r}; "
                "or give energy_wh/energy_pct"
            )
        return None
    if given == ["energy_wh"]:
        energy_wh = _number(source, "energy_wh", where, 0.0)
        if energy_wh > capacity_wh:
            raise ConfigError(
                f"{where}: key 'energy_wh' = {energy_wh:g} exceeds capacity_wh = {capacity_wh:g}"
            )
        return energy_wh
    pct = _number(source, "energy_pct", where, 0.0)
    if pct > 100.0:
        raise ConfigError(f"{where}: key 'energy_pct' must be <= 100, got {pct:g}")
    return pct / 100.0 * capacity_wh
