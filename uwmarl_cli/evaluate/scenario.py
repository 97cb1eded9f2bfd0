"""Scenario files (`scenario.toml`): the region, the water, the patches, positioning, the fleet, the survey.

Format (every key but the region's and the vehicles' is optional; see the bundled files in
`uwmarl_cli/evaluate/scenarios/`)::

    title = "A river reach"

    [region]                  # a rectangle, centred on a point
    centre_lat_deg = 40.52
    centre_lon_deg = -74.53
    width_m = 200.0           # east-west
    height_m = 60.0           # north-south
    rows = 3                  # the planning grid of `uwmarl grid` / `uwmarl plan`
    cols = 10

    [water]
    base_c = 24.0             # at the region's centre
    east_gradient_c_per_m = 0.002
    north_gradient_c_per_m = -0.001
    drift_c_per_h = 0.0       # slow change over the day
    sensor_noise_c = 0.01

    [patches]                 # drawn per seed, anywhere in the region
    count = [1, 4]            # inclusive range
    radius_m = [8.0, 20.0]
    std_c = [0.05, 0.12]      # std of the small-scale variability at a patch's centre
    anomaly_c = [-0.2, 0.2]   # mean offset at a patch's centre

    [positioning]
    gps_std_m = 1.5           # white error of a surface GPS fix
    dvl_drift_m_per_sqrt_s = 0.02  # random-walk drift of a submerged DVL track

    [survey]                  # the Phase-0 coarse survey every method starts from
    lane_spacing_m = 20.0
    sensor_rate_hz = 5.0

    [evaluation]
    truth_cells = 80          # truth grid points along the longer side
    estimator_bin_m = 5.0     # the estimator's bins

    [[vehicles]]
    id = "sys1"
    sysid = 1
    position = "gps"          # "gps" (surface) or "dvl" (submerged, DVL only)
    depth_m = 0.2
    start_east_m = -100.0     # launch point, metres from the region's centre
    start_north_m = -30.0
    cruise_speed_m_s = 0.5    # default: the fleet file's BlueROV2 default
    hold_s = 6.0              # time per waypoint (the fleet's time per cell)
    power_w = 100.0

Every mistake is a `ConfigError` naming the file and the key.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from uwmarl_cli.errors import ConfigError, InputError, read_toml
from uwmarl_cli.plan.fleet import BLUEROV2_DEFAULTS

#: The scenarios shipped with the package, by name.
BUNDLED = ("paper-8m", "river-200m", "lake-500m")
POSITIONING = ("gps", "dvl")
_ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


@dataclass(frozen=True)
class Range:
    """An inclusive range a seed draws a value from."""

    low: float
    high: float


@dataclass(frozen=True)
class ScenarioVehicle:
    """One vehicle of the scenario's fleet."""

    id: str
    sysid: int
    gps: bool  # False: submerged with DVL position only
    depth_m: float
    start_east_m: float
    start_north_m: float
    cruise_speed_m_s: float
    hold_s: float
    power_w: float


@dataclass(frozen=True)
class Scenario:
    """A simulated water body, its fleet and how the evaluation measures it."""

    name: str
    source: str  # the file it was read from, or "bundled:<name>"
    title: str
    centre_lat_deg: float
    centre_lon_deg: float
    width_m: float
    height_m: float
    rows: int
    cols: int
    base_c: float
    east_gradient_c_per_m: float
    north_gradient_c_per_m: float
    drift_c_per_h: float
    sensor_noise_c: float
    patch_count: tuple[int, int]
    patch_radius_m: Range
    patch_std_c: Range
    patch_anomaly_c: Range
    gps_std_m: float
    dvl_drift_m_per_sqrt_s: float
    lane_spacing_m: float
    sensor_rate_hz: float
    truth_cells: int
    estimator_bin_m: float
    vehicles: tuple[ScenarioVehicle, ...]


def load_scenario(name_or_path: str) -> Scenario:
    """Read a bundled scenario by name, or a `scenario.toml` by path.

    Raises:
        InputError: no bundled scenario of that name and no such file, or not TOML.
        ConfigError: a key is unknown, missing, of the wrong type or out of range.
    """
    if name_or_path in BUNDLED:
        ref = resources.files("uwmarl_cli.evaluate").joinpath("scenarios").joinpath(f"{name_or_path}.toml")
        with resources.as_file(ref) as path:
            return _scenario(read_toml(path, "scenario file"), name_or_path, f"bundled:{name_or_path}")
    path = Path(name_or_path)
    if not path.is_file() and path.suffix != ".toml":
        raise InputError(path, f"no such scenario; give a scenario.toml or one of {', '.join(BUNDLED)}")
    return _scenario(read_toml(path, "scenario file"), path.stem, str(path))


class _Table:
    """One table of a scenario file; its getters check each key and name the file and key on error."""

    def __init__(self, raw: Any, source: str, where: str, allowed: frozenset[str]) -> None:
        self.source, self.where = source, where
        if not isinstance(raw, dict):
            raise ConfigError(f"{source}: {where or 'the file'} must be a table")
        unknown = sorted(set(raw) - allowed)
        if unknown:
            raise ConfigError(f"{source}: {self._name(unknown[0])}: unknown key; allowed: {sorted(allowed)}")
        self.raw: dict[str, Any] = raw

    def _name(self, key: str) -> str:
        return f"{self.where} key {key!r}" if self.where else f"key {key!r}"

    def fail(self, key: str, problem: str) -> ConfigError:
        """The error for `key`: file, table, key and what is wrong."""
        return ConfigError(f"{self.source}: {self._name(key)} {problem}")

    def number(self, key: str, default: float | None = None, low: float = -math.inf, low_open: bool = False) -> float:
        """A finite number at `key`, at least `low` (more than `low` with `low_open`)."""
        value = self.raw.get(key, default)
        if value is None:
            raise self.fail(key, "is missing")
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise self.fail(key, f"must be a number, got {value!r}")
        if value < low or (low_open and value == low):
            raise self.fail(key, f"must be {'>' if low_open else '>='} {low:g}, got {value!r}")
        return float(value)

    def whole(self, key: str, default: int | None = None, low: int = 1, high: int | None = None) -> int:
        """An integer at `key` within [low, high]."""
        value = self.raw.get(key, default)
        if value is None:
            raise self.fail(key, "is missing")
        if isinstance(value, bool) or not isinstance(value, int) or value < low or (high is not None and value > high):
            bound = f"{low}-{high}" if high is not None else f">= {low}"
            raise self.fail(key, f"must be an integer {bound}, got {value!r}")
        return value

    def text(self, key: str, default: str | None = None) -> str:
        """A string at `key`."""
        value = self.raw.get(key, default)
        if not isinstance(value, str):
            raise self.fail(key, "is missing" if value is None else f"must be a string, got {value!r}")
        return value

    def range(self, key: str, default: tuple[float, float], low: float = -math.inf) -> Range:
        """A `[low, high]` pair at `key` with low <= high, both at least `low`."""
        value = self.raw.get(key, list(default))
        ok = (
            isinstance(value, list)
            and len(value) == 2
            and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value)
        )
        if not ok:
            raise self.fail(key, f"must be a pair of numbers [low, high], got {value!r}")
        a, b = float(value[0]), float(value[1])
        if a > b or a < low:
            raise self.fail(key, f"must be [low, high] with {low:g} <= low <= high, got {value!r}")
        return Range(a, b)


_TOP = frozenset({"title", "region", "water", "patches", "positioning", "survey", "evaluation", "vehicles"})
_REGION = frozenset({"centre_lat_deg", "centre_lon_deg", "width_m", "height_m", "rows", "cols"})
_WATER = frozenset(
    {"base_c", "east_gradient_c_per_m", "north_gradient_c_per_m", "drift_c_per_h", "sensor_noise_c"}
)
_PATCHES = frozenset({"count", "radius_m", "std_c", "anomaly_c"})
_POSITIONING = frozenset({"gps_std_m", "dvl_drift_m_per_sqrt_s"})
_SURVEY = frozenset({"lane_spacing_m", "sensor_rate_hz"})
_EVALUATION = frozenset({"truth_cells", "estimator_bin_m"})
_VEHICLE = frozenset(
    {"id", "sysid", "position", "depth_m", "start_east_m", "start_north_m", "cruise_speed_m_s", "hold_s", "power_w"}
)


def _scenario(raw: dict[str, Any], name: str, source: str) -> Scenario:
    top = _Table(raw, source, "", _TOP)
    region = _Table(raw.get("region"), source, "[region]", _REGION) if "region" in raw else None
    if region is None:
        raise top.fail("region", "is missing: a [region] table with centre_lat_deg, centre_lon_deg, width_m, height_m")
    water = _Table(raw.get("water", {}), source, "[water]", _WATER)
    patches = _Table(raw.get("patches", {}), source, "[patches]", _PATCHES)
    positioning = _Table(raw.get("positioning", {}), source, "[positioning]", _POSITIONING)
    survey = _Table(raw.get("survey", {}), source, "[survey]", _SURVEY)
    evaluation = _Table(raw.get("evaluation", {}), source, "[evaluation]", _EVALUATION)
    lat = region.number("centre_lat_deg", low=-90.0)
    lon = region.number("centre_lon_deg", low=-180.0)
    if lat > 90.0 or lon > 180.0:
        raise region.fail("centre_lat_deg", f"/ centre_lon_deg = {lat:g}/{lon:g} is not a position on Earth")
    width = region.number("width_m", low=0.0, low_open=True)
    height = region.number("height_m", low=0.0, low_open=True)
    count = patches.range("count", (1, 4), low=1)
    if count.low != int(count.low) or count.high != int(count.high) or count.high > 4:
        raise patches.fail("count", f"must be whole numbers 1-4, got {[count.low, count.high]}")
    radius = patches.range("radius_m", (0.05 * min(width, height), 0.15 * min(width, height)), low=0.0)
    if radius.low <= 0 or 2 * radius.high >= min(width, height):
        raise patches.fail("radius_m", f"must be > 0 and less than half the region's shorter side, got {[radius.low, radius.high]}")
    vehicles_raw = raw.get("vehicles")
    if not isinstance(vehicles_raw, list) or not vehicles_raw:
        raise top.fail("vehicles", "is missing: give at least one [[vehicles]] table")
    vehicles = tuple(_vehicle(v, source, i) for i, v in enumerate(vehicles_raw))
    _unique(vehicles, source)
    return Scenario(
        name=name,
        source=source,
        title=top.text("title", name),
        centre_lat_deg=lat,
        centre_lon_deg=lon,
        width_m=width,
        height_m=height,
        rows=region.whole("rows", 4, high=64),
        cols=region.whole("cols", 4, high=64),
        base_c=water.number("base_c", 20.0),
        east_gradient_c_per_m=water.number("east_gradient_c_per_m", 0.0),
        north_gradient_c_per_m=water.number("north_gradient_c_per_m", 0.0),
        drift_c_per_h=water.number("drift_c_per_h", 0.0),
        sensor_noise_c=water.number("sensor_noise_c", 0.01, low=0.0),
        patch_count=(int(count.low), int(count.high)),
        patch_radius_m=radius,
        patch_std_c=patches.range("std_c", (0.03, 0.08), low=0.0),
        patch_anomaly_c=patches.range("anomaly_c", (-0.15, 0.15)),
        gps_std_m=positioning.number("gps_std_m", 0.0, low=0.0),
        dvl_drift_m_per_sqrt_s=positioning.number("dvl_drift_m_per_sqrt_s", 0.0, low=0.0),
        lane_spacing_m=survey.number("lane_spacing_m", min(width, height) / 4, low=0.0, low_open=True),
        sensor_rate_hz=survey.number("sensor_rate_hz", 5.0, low=0.0, low_open=True),
        truth_cells=evaluation.whole("truth_cells", 64, low=8, high=512),
        estimator_bin_m=evaluation.number("estimator_bin_m", max(width, height) / 32, low=0.0, low_open=True),
        vehicles=vehicles,
    )


def _vehicle(raw: Any, source: str, index: int) -> ScenarioVehicle:
    t = _Table(raw, source, f"[[vehicles]] #{index + 1}", _VEHICLE)
    vid = t.text("id")
    if not _ID_PATTERN.fullmatch(vid):
        raise t.fail("id", f"must be letters, digits, '_', '-' or '.' (it names files), got {vid!r}")
    position = t.text("position", "gps")
    if position not in POSITIONING:
        raise t.fail("position", f"must be one of {', '.join(POSITIONING)}, got {position!r}")
    return ScenarioVehicle(
        id=vid,
        sysid=t.whole("sysid", high=254),
        gps=position == "gps",
        depth_m=t.number("depth_m", BLUEROV2_DEFAULTS["sampling_depth_m"], low=0.0),
        start_east_m=t.number("start_east_m", 0.0),
        start_north_m=t.number("start_north_m", 0.0),
        cruise_speed_m_s=t.number("cruise_speed_m_s", BLUEROV2_DEFAULTS["cruise_speed_m_s"], low=0.0, low_open=True),
        hold_s=float(round(t.number("hold_s", BLUEROV2_DEFAULTS["time_per_cell_s"], low=0.0))),
        power_w=t.number("power_w", BLUEROV2_DEFAULTS["power_w"], low=0.0),
    )


def _unique(vehicles: tuple[ScenarioVehicle, ...], source: str) -> None:
    for key in ("id", "sysid"):
        seen: set[object] = set()
        for i, v in enumerate(vehicles):
            value = getattr(v, key)
            if value in seen:
                raise ConfigError(f"{source}: [[vehicles]] #{i + 1} key {key!r} = {value!r} is used twice")
            seen.add(value)
