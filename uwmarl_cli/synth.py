"""Synthetic BlueROV2 surveys: lawnmower tracks over a water-temperature field, as ArduSub telemetry.

Everything here is made up, on purpose and reproducibly: a seeded `numpy.random.Generator`
drives every random number and no clock is read, so the same seed gives the same bytes. The
bundled sample campaign (`write_sample_campaign`) models two July-2019 sites of the UW-MARL
paper; `write_benchmark_tlog` writes one long log for speed measurements.

Local coordinates are metres east and north of a site's region centre. Grid cells follow the
project's orientation: row 0 is the north edge, column 0 the west edge.
"""

from __future__ import annotations

import hashlib
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uwmarl_cli import manifest
from uwmarl_cli._atomic import replace_dir, write_bytes, write_text
from uwmarl_cli.ingest.mcap_writer import FIREHOSE_TOPIC, encode_blueos_mcap
from uwmarl_cli.mavlink.tlog import decode_tlog
from uwmarl_cli.mavlink.writer import EncodedTlog, Message, Stream, encode_streams

G_M_S2 = 9.80665
FRESH_WATER_DENSITY_KG_M3 = 997.0
GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = 190  # QGroundControl
_WGS84_A_M = 6_378_137.0
_WGS84_E2 = 6.694379990141316e-3
_US = 1_000_000
_LINK_LATENCY_US = 18_000  # vehicle to ground station; the tlog stamps arrival times
_SCHEDULER_JITTER_US = 2_000


# ---------------------------------------------------------------------------------------------
# Geometry


def local_to_latlon(
    lat0_deg: float, lon0_deg: float, east_m: np.ndarray, north_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Return lat/lon of points given in metres east/north of (lat0, lon0), on the WGS84 ellipsoid.

    A local tangent plane with the ellipsoid's radii of curvature at lat0: within a few tens of
    metres it agrees with an azimuthal equidistant projection to micrometres, and being plain
    arithmetic it gives the same bits on every machine, which byte-identical datasets need.
    """
    meridian_m, normal_m = _radii_m(lat0_deg)
    lat = lat0_deg + np.degrees(np.asarray(north_m) / meridian_m)
    lon = lon0_deg + np.degrees(np.asarray(east_m) / (normal_m * math.cos(math.radians(lat0_deg))))
    return lat, lon


def latlon_to_local(
    lat0_deg: float, lon0_deg: float, lat_deg: np.ndarray, lon_deg: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of `local_to_latlon`: metres east and north of (lat0, lon0)."""
    meridian_m, normal_m = _radii_m(lat0_deg)
    north = np.radians(np.asarray(lat_deg) - lat0_deg) * meridian_m
    east = np.radians(np.asarray(lon_deg) - lon0_deg) * normal_m * math.cos(math.radians(lat0_deg))
    return east, north


def _radii_m(lat_deg: float) -> tuple[float, float]:
    s2 = math.sin(math.radians(lat_deg)) ** 2
    w = math.sqrt(1.0 - _WGS84_E2 * s2)
    return _WGS84_A_M * (1.0 - _WGS84_E2) / w**3, _WGS84_A_M / w


# ---------------------------------------------------------------------------------------------
# The water


@dataclass(frozen=True)
class Patch:
    """A shaded patch filling one grid cell: cooler on average, rippled, and turbulent."""

    row: int
    col: int
    cooling_c: float  # mean cooling at the cell centre
    ripple_c: float  # amplitude of the spatial ripple at the centre
    ripple_wavelength_m: float
    turbulence_c: float  # std of the fast random fluctuation at the centre


@dataclass(frozen=True)
class TemperatureField:
    """Water temperature over a square region: a gentle linear gradient plus shaded patches.

    The water is taken as vertically mixed over the vehicles' depths (0–2 m), so the field
    depends on position only. Each patch is weighted by sin(πu)·sin(πv) over its cell (u, v in
    0..1), so it vanishes at the cell's edges and its extra variance stays inside the cell.
    """

    centre_c: float
    east_gradient_c_per_m: float
    north_gradient_c_per_m: float
    patches: tuple[Patch, ...]
    region_size_m: float = 8.0
    cells_per_side: int = 4
    sensor_noise_c: float = 0.01
    range_c: tuple[float, float] = (28.3, 29.4)

    @property
    def cell_size_m(self) -> float:
        """Side of one grid cell."""
        return self.region_size_m / self.cells_per_side

    def cell_of(self, east_m: np.ndarray, north_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (row, col) of each point; -1 outside the region."""
        half = self.region_size_m / 2
        col = np.floor((np.asarray(east_m) + half) / self.cell_size_m).astype(np.int64)
        row = np.floor((half - np.asarray(north_m)) / self.cell_size_m).astype(np.int64)
        outside = (col < 0) | (col >= self.cells_per_side) | (row < 0) | (row >= self.cells_per_side)
        return np.where(outside, -1, row), np.where(outside, -1, col)

    def _weight(self, patch: Patch, east_m: np.ndarray, north_m: np.ndarray) -> np.ndarray:
        half = self.region_size_m / 2
        u = (east_m + half) / self.cell_size_m - patch.col
        v = (half - north_m) / self.cell_size_m - patch.row
        inside = (u >= 0) & (u <= 1) & (v >= 0) & (v <= 1)
        return np.where(inside, np.sin(np.pi * u) * np.sin(np.pi * v), 0.0)

    def mean_c(self, east_m: np.ndarray, north_m: np.ndarray) -> np.ndarray:
        """Return the field without its turbulence (°C)."""
        east_m, north_m = np.asarray(east_m, float), np.asarray(north_m, float)
        t = self.centre_c + self.east_gradient_c_per_m * east_m + self.north_gradient_c_per_m * north_m
        for p in self.patches:
            ripple = np.sin(2 * np.pi * (east_m + north_m) / p.ripple_wavelength_m)
            t = t + self._weight(p, east_m, north_m) * (p.ripple_c * ripple - p.cooling_c)
        return t

    def turbulence_std_c(self, east_m: np.ndarray, north_m: np.ndarray) -> np.ndarray:
        """Return the standard deviation of the water's fast fluctuation at each point (°C)."""
        east_m, north_m = np.asarray(east_m, float), np.asarray(north_m, float)
        std = np.zeros(np.broadcast(east_m, north_m).shape)
        for p in self.patches:
            std = std + self._weight(p, east_m, north_m) * p.turbulence_c
        return std

    def measure_c(self, east_m: np.ndarray, north_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Return what a Bar30 reads at each point: the field, its turbulence and sensor noise (°C)."""
        mean = self.mean_c(east_m, north_m)
        std = np.hypot(self.turbulence_std_c(east_m, north_m), self.sensor_noise_c)
        return mean + std * rng.standard_normal(mean.shape)


# ---------------------------------------------------------------------------------------------
# Sites, vehicles, tracks


@dataclass(frozen=True)
class Vehicle:
    """One BlueROV2 of a survey: on the surface with GPS, or submerged with DVL position only."""

    name: str  # e.g. "sys1"; also its MAVLink system id's label
    system_id: int
    gps: bool  # False: DVL only, GLOBAL_POSITION_INT lat/lon stay zero
    depth_m: float
    lanes: str  # "east-west" or "north-south"
    lane_spacing_m: float
    speed_m_s: float
    start_delay_s: float  # after the site's start time
    boot_age_s: float  # how long the autopilot has been up at the start
    battery_start_pct: float

    @property
    def file_stem(self) -> str:
        """The vehicle's part of its log names (the site key goes first, so names stay unique)."""
        return f"{self.name}-{'surface' if self.gps else 'dvl'}"


@dataclass(frozen=True)
class Site:
    """A survey site: where its 8 m x 8 m region lies, its water, and when the survey starts."""

    key: str
    title: str
    centre_lat_deg: float
    centre_lon_deg: float
    elevation_m: float  # water surface above mean sea level
    surface_pressure_hpa: float
    start_us: int  # UTC µs since the Unix epoch
    field: TemperatureField
    ekf_origin_east_m: float  # where the DVL vehicle's EKF origin was set (the launch point)
    ekf_origin_north_m: float
    vehicles: tuple[Vehicle, ...]


def _vehicles(speed_m_s: float) -> tuple[Vehicle, ...]:
    return (
        Vehicle("sys1", 1, True, 0.12, "east-west", 2 / 3, speed_m_s, 0.0, 412.0, 87.0),
        Vehicle("sys2", 2, False, 1.5, "north-south", 2 / 3, speed_m_s, 20.0, 538.0, 92.0),
    )


#: The two sites of the sample campaign, modelled on the paper's July-2019 field work.
SITES: tuple[Site, ...] = (
    Site(
        key="raritan",
        title="Raritan River near Somerset, NJ (synthetic)",
        centre_lat_deg=40.52012,
        centre_lon_deg=-74.53047,
        elevation_m=8.0,
        surface_pressure_hpa=1013.4,
        start_us=1_563_285_600 * _US,  # 2019-07-16 14:00:00 UTC
        field=TemperatureField(
            centre_c=28.95,
            east_gradient_c_per_m=0.045,
            north_gradient_c_per_m=-0.035,
            patches=(Patch(0, 3, 0.15, 0.3, 1.0, 0.05), Patch(2, 0, 0.12, 0.25, 0.8, 0.04)),
        ),
        ekf_origin_east_m=-9.0,
        ekf_origin_north_m=-6.0,
        vehicles=_vehicles(0.35),
    ),
    Site(
        key="carnegie",
        title="Carnegie Lake, Princeton, NJ (synthetic)",
        centre_lat_deg=40.33968,
        centre_lon_deg=-74.63914,
        elevation_m=18.0,
        surface_pressure_hpa=1012.6,
        start_us=1_563_462_000 * _US,  # 2019-07-18 15:00:00 UTC
        field=TemperatureField(
            centre_c=28.85,
            east_gradient_c_per_m=-0.04,
            north_gradient_c_per_m=0.05,
            patches=(Patch(1, 2, 0.15, 0.3, 1.0, 0.05),),
        ),
        ekf_origin_east_m=-7.0,
        ekf_origin_north_m=8.0,
        vehicles=_vehicles(0.3),
    ),
)


def lawnmower_waypoints(vehicle: Vehicle, region_size_m: float, margin_m: float = 0.05) -> np.ndarray:
    """Return (k, 2) east/north waypoints of a lawnmower covering the region, lanes mid-way between edges."""
    half = region_size_m / 2
    n_lanes = round(region_size_m / vehicle.lane_spacing_m)
    across = -half + vehicle.lane_spacing_m * (np.arange(n_lanes) + 0.5)
    along = np.array([-half + margin_m, half - margin_m])
    points = []
    for i, c in enumerate(across):
        for a in along if i % 2 == 0 else along[::-1]:
            points.append((a, c) if vehicle.lanes == "east-west" else (c, a))
    return np.array(points)


@dataclass(frozen=True)
class Track:
    """A vehicle's true path: position along waypoints at constant speed, depth over time."""

    waypoints: np.ndarray  # (k, 2) east, north
    speed_m_s: float
    depth_m: float
    dive_s: float  # time to reach depth at the start (and to surface at the end)
    loop: bool  # repeat the lawnmower (back and forth) instead of stopping at its end

    @property
    def path_s(self) -> float:
        """Time to run the waypoints once."""
        return float(np.sum(np.hypot(*np.diff(self.waypoints, axis=0).T)) / self.speed_m_s)

    @property
    def duration_s(self) -> float:
        """Length of one survey: dive, run the waypoints, surface."""
        return self.path_s + 2 * self.dive_s

    def at(self, t_s: np.ndarray) -> dict[str, np.ndarray]:
        """Return true east/north/depth (m), velocity north/east/down (m/s) and heading (rad) at `t_s`."""
        seg = np.hypot(*np.diff(self.waypoints, axis=0).T)
        cum = np.concatenate([[0.0], np.cumsum(seg)]) / self.speed_m_s
        tp = np.clip(np.asarray(t_s, float) - self.dive_s, 0.0, None)
        if self.loop:
            # Back and forth along the same lanes: mirror time in every other pass.
            phase = np.mod(tp, 2 * cum[-1])
            tp = np.where(phase > cum[-1], 2 * cum[-1] - phase, phase)
        tp = np.minimum(tp, cum[-1])
        east = np.interp(tp, cum, self.waypoints[:, 0])
        north = np.interp(tp, cum, self.waypoints[:, 1])
        i = np.clip(np.searchsorted(cum, tp, side="right") - 1, 0, len(seg) - 1)
        d = np.diff(self.waypoints, axis=0)[i] / seg[i, None]
        moving = (np.asarray(t_s) >= self.dive_s) & (self.loop | (tp < cum[-1]))
        ve, vn = d[:, 0] * self.speed_m_s * moving, d[:, 1] * self.speed_m_s * moving
        if self.loop:
            back = np.mod(np.clip(np.asarray(t_s, float) - self.dive_s, 0.0, None), 2 * cum[-1]) > cum[-1]
            ve, vn = np.where(back, -ve, ve), np.where(back, -vn, vn)
        heading = np.arctan2(ve, vn)
        heading = np.where(moving, heading, np.arctan2(d[:, 0], d[:, 1]))
        depth, vd = self._depth(np.asarray(t_s, float))
        return {
            "east": east,
            "north": north,
            "depth": depth,
            "vn": vn,
            "ve": ve,
            "vd": vd,
            "heading": heading,
        }

    def _depth(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.loop or self.dive_s == 0:
            return np.full_like(t_s, self.depth_m), np.zeros_like(t_s)
        rate = self.depth_m / self.dive_s
        down = np.clip(t_s / self.dive_s, 0, 1)
        up = np.clip((self.duration_s - t_s) / self.dive_s, 0, 1)
        depth = self.depth_m * np.minimum(down, up)
        vd = np.where(t_s < self.dive_s, rate, np.where(t_s > self.duration_s - self.dive_s, -rate, 0.0))
        return depth, vd


# ---------------------------------------------------------------------------------------------
# Telemetry


@dataclass(frozen=True)
class _Context:
    """What every message builder may read about the vehicle at its stream's send times."""

    site: Site
    vehicle: Vehicle
    send_us: np.ndarray  # UTC µs at which the vehicle sent each frame
    t_s: np.ndarray  # seconds since the vehicle's start
    state: dict[str, np.ndarray]
    rng: np.random.Generator
    battery_drain_pct_per_s: float
    origin_east_m: float  # the EKF origin, which LOCAL_POSITION_NED is relative to
    origin_north_m: float

    @property
    def n(self) -> int:
        return len(self.send_us)

    @property
    def boot_ms(self) -> np.ndarray:
        return (self.boot_us // 1000).astype(np.uint32)

    @property
    def boot_us(self) -> np.ndarray:
        start = self.site.start_us + round(self.vehicle.start_delay_s * _US)
        return self.send_us - start + round(self.vehicle.boot_age_s * _US)

    def noise(self, std: float, shape: tuple[int, ...] = ()) -> np.ndarray:
        return std * self.rng.standard_normal((self.n, *shape))

    def latlon(self, std_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Position with white noise of `std_m` metres, as degE7 integers."""
        east = self.state["east"] + self.noise(std_m)
        north = self.state["north"] + self.noise(std_m)
        lat, lon = local_to_latlon(self.site.centre_lat_deg, self.site.centre_lon_deg, east, north)
        return _deg_e7(lat), _deg_e7(lon)

    def battery(self) -> dict[str, np.ndarray]:
        """Battery state: remaining %, voltage mV, current cA, consumed mAh and hJ."""
        remaining = self.vehicle.battery_start_pct - self.battery_drain_pct_per_s * self.t_s
        current_a = 2.5 + 4.0 * np.hypot(self.state["vn"], self.state["ve"]) + np.abs(self.noise(0.2))
        voltage = 14.8 + 1.6 * remaining / 100 + self.noise(0.01)
        consumed_mah = 18_000 * (100 - remaining) / 100
        return {
            "remaining": np.rint(remaining).astype(np.int8),
            "voltage_mv": np.rint(voltage * 1000).astype(np.uint16),
            "current_ca": np.rint(current_a * 100).astype(np.int16),
            "consumed_mah": np.rint(consumed_mah).astype(np.int32),
            "energy_hj": np.rint(consumed_mah * 3.6 * 15.5 / 100).astype(np.int32),
        }


def _deg_e7(deg: np.ndarray) -> np.ndarray:
    return np.rint(np.asarray(deg) * 1e7).astype(np.int32)


def _cdeg(rad: np.ndarray) -> np.ndarray:
    return np.rint(np.mod(np.degrees(rad), 360.0) * 100).astype(np.int64) % 36000


_Fields = dict[str, Any]


def _heartbeat(c: _Context) -> _Fields:
    # ArduSub: submarine (12), ArduPilot (3), armed + stabilize + custom mode, AUTO (3), active.
    return {
        "type": 12,
        "autopilot": 3,
        "base_mode": 209,
        "custom_mode": 3,
        "system_status": 4,
        "mavlink_version": 3,
    }


def _attitude(c: _Context) -> _Fields:
    yaw = np.mod(c.state["heading"] + c.noise(0.01) + np.pi, 2 * np.pi) - np.pi
    return {
        "time_boot_ms": c.boot_ms,
        "roll": c.noise(0.015),
        "pitch": c.noise(0.015),
        "yaw": yaw,
        "rollspeed": c.noise(0.01),
        "pitchspeed": c.noise(0.01),
        "yawspeed": c.noise(0.005),
    }


def _global_position_int(c: _Context) -> _Fields:
    depth = c.state["depth"]
    fields: _Fields = {
        "time_boot_ms": c.boot_ms,
        "relative_alt": np.rint(-depth * 1000).astype(np.int32),
        "vx": np.rint(c.state["vn"] * 100).astype(np.int16),
        "vy": np.rint(c.state["ve"] * 100).astype(np.int16),
        "vz": np.rint(c.state["vd"] * 100).astype(np.int16),
        "hdg": _cdeg(c.state["heading"]).astype(np.uint16),
    }
    if c.vehicle.gps:
        lat, lon = c.latlon(0.02)
        fields.update(lat=lat, lon=lon, alt=np.rint((c.site.elevation_m - depth) * 1000).astype(np.int32))
    # Without a fix ArduSub leaves lat, lon and alt at zero: that means "no position", not 0 N 0 E.
    return fields


def _gps_raw_int(c: _Context) -> _Fields:
    if not c.vehicle.gps:
        return {"time_usec": c.boot_us, "fix_type": 0, "eph": 65535, "epv": 65535, "cog": 65535}
    lat, lon = c.latlon(0.04)
    speed = np.hypot(c.state["vn"], c.state["ve"])
    return {
        "time_usec": c.boot_us,
        "fix_type": 3,
        "lat": lat,
        "lon": lon,
        "alt": np.rint((c.site.elevation_m + c.noise(0.05)) * 1000).astype(np.int32),
        "eph": 70,
        "epv": 120,
        "vel": np.rint(speed * 100).astype(np.uint16),
        "cog": _cdeg(c.state["heading"]).astype(np.uint16),
        "satellites_visible": 14,
        "alt_ellipsoid": np.rint((c.site.elevation_m - 33.0) * 1000).astype(np.int32),
        "h_acc": 30,
        "v_acc": 50,
        "vel_acc": 20,
    }


def _local_position_ned(c: _Context) -> _Fields:
    east0, north0 = c.origin_east_m, c.origin_north_m
    std = 0.02 if c.vehicle.gps else 0.015  # DVL dead reckoning is quieter over a short survey
    return {
        "time_boot_ms": c.boot_ms,
        "x": c.state["north"] - north0 + c.noise(std),
        "y": c.state["east"] - east0 + c.noise(std),
        "z": c.state["depth"] + c.noise(0.005),
        "vx": c.state["vn"] + c.noise(0.01),
        "vy": c.state["ve"] + c.noise(0.01),
        "vz": c.state["vd"] + c.noise(0.01),
    }


def _gps_global_origin(c: _Context) -> _Fields:
    lat, lon = local_to_latlon(
        c.site.centre_lat_deg, c.site.centre_lon_deg, np.array(c.origin_east_m), np.array(c.origin_north_m)
    )
    return {
        "latitude": _deg_e7(lat),
        "longitude": _deg_e7(lon),
        "altitude": round(c.site.elevation_m * 1000),
        "time_usec": c.boot_us,
    }


def _scaled_pressure(c: _Context) -> _Fields:
    # The enclosure's own barometer: air warmed by the electronics, not the water.
    air_c = 30.0 + 1.5 * c.t_s / 600 + c.noise(0.05)
    return {
        "time_boot_ms": c.boot_ms,
        "press_abs": c.site.surface_pressure_hpa - 7.0 + c.noise(0.05),
        "temperature": np.rint(air_c * 100).astype(np.int16),
    }


def bar30_pressure_hpa(surface_pressure_hpa: float, depth_m: np.ndarray) -> np.ndarray:
    """Return the absolute pressure (hPa) at `depth_m` in fresh water under `surface_pressure_hpa`."""
    return surface_pressure_hpa + FRESH_WATER_DENSITY_KG_M3 * G_M_S2 * np.asarray(depth_m) / 100.0


def _scaled_pressure2(c: _Context) -> _Fields:
    water_c = c.site.field.measure_c(c.state["east"], c.state["north"], c.rng)
    return {
        "time_boot_ms": c.boot_ms,
        "press_abs": bar30_pressure_hpa(c.site.surface_pressure_hpa, c.state["depth"]) + c.noise(0.02),
        "temperature": np.rint(water_c * 100).astype(np.int16),
    }


def _vfr_hud(c: _Context) -> _Fields:
    speed = np.hypot(c.state["vn"], c.state["ve"])
    return {
        "groundspeed": speed + c.noise(0.01),
        "heading": (_cdeg(c.state["heading"]) // 100).astype(np.int16),
        "throttle": np.rint(50 + 20 * speed).astype(np.uint16),
        "alt": -c.state["depth"] + c.noise(0.005),
        "climb": -c.state["vd"],
    }


def _sys_status(c: _Context) -> _Fields:
    b = c.battery()
    return {
        "onboard_control_sensors_present": 321977391,
        "onboard_control_sensors_enabled": 304127023,
        "onboard_control_sensors_health": 321952783,
        "load": np.rint(200 + c.noise(10)).astype(np.uint16),
        "voltage_battery": b["voltage_mv"],
        "current_battery": b["current_ca"],
        "battery_remaining": b["remaining"],
    }


def _battery_status(c: _Context) -> _Fields:
    b = c.battery()
    voltages = np.full((c.n, 10), 65535, np.uint16)  # 65535: no such cell
    voltages[:, 0] = b["voltage_mv"]
    return {
        "current_consumed": b["consumed_mah"],
        "energy_consumed": b["energy_hj"],
        "temperature": 32767,  # unknown
        "voltages": voltages,
        "current_battery": b["current_ca"],
        "battery_remaining": b["remaining"],
        "charge_state": 1,
    }


def _thrusters(c: _Context) -> np.ndarray:
    """PWM of the six BlueROV2 thrusters: four horizontal push the vehicle on, two vertical hold depth."""
    speed = np.hypot(c.state["vn"], c.state["ve"])
    horizontal = 1500 + 180 * speed[:, None] * np.array([1, 1, -1, -1]) + c.noise(8, (4,))
    vertical = 1500 + 60 * (c.state["depth"] > 0.3)[:, None] * np.array([1, -1]) + c.noise(5, (2,))
    return np.rint(np.hstack([horizontal, vertical])).astype(np.uint16)


def _servo_output_raw(c: _Context) -> _Fields:
    pwm = _thrusters(c)
    fields: _Fields = {f"servo{i + 1}_raw": pwm[:, i] for i in range(6)}
    return {
        **fields,
        "time_usec": c.boot_us % 2**32,
        "servo7_raw": 1500,
        "servo8_raw": 1500,
        "servo9_raw": 1100,
    }


def _rc_channels(c: _Context) -> _Fields:
    fields: _Fields = {f"chan{i}_raw": 1500 for i in range(1, 9)}
    return {
        **fields,
        "time_boot_ms": c.boot_ms,
        "chancount": 16,
        "chan9_raw": 1100,
        "chan10_raw": 1100,
        "chan11_raw": 1100,
    }


def _system_time(c: _Context) -> _Fields:
    # Without GPS the autopilot does not know the date: it reports 0.
    return {"time_unix_usec": c.send_us if c.vehicle.gps else 0, "time_boot_ms": c.boot_ms}


_NAMED_VALUES = {"CamTilt": 0.5, "Lights1": 0.0, "PilotGain": 0.5}


def _named_value_float(c: _Context) -> _Fields:
    names = np.array(list(_NAMED_VALUES))[np.arange(c.n) % len(_NAMED_VALUES)]
    return {"time_boot_ms": c.boot_ms, "name": names, "value": np.array([_NAMED_VALUES[n] for n in names])}


def _ahrs2(c: _Context) -> _Fields:
    fields = {k: v for k, v in _attitude(c).items() if k in ("roll", "pitch", "yaw")}
    lat, lon = c.latlon(0.02) if c.vehicle.gps else (0, 0)
    return {**fields, "altitude": -c.state["depth"], "lat": lat, "lng": lon}


def _ekf_status_report(c: _Context) -> _Fields:
    return {
        "flags": 831,
        "velocity_variance": np.abs(0.03 + c.noise(0.005)),
        "pos_horiz_variance": np.abs(0.005 + c.noise(0.001)),
        "pos_vert_variance": np.abs(0.02 + c.noise(0.003)),
        "compass_variance": np.abs(0.012 + c.noise(0.002)),
    }


def _vibration(c: _Context) -> _Fields:
    v = np.abs(0.015 + c.noise(0.003, (3,)))
    return {"time_usec": c.boot_us, "vibration_x": v[:, 0], "vibration_y": v[:, 1], "vibration_z": v[:, 2]}


def _imu(c: _Context) -> dict[str, np.ndarray]:
    accel = np.rint(np.array([0, 0, -981]) + c.noise(15, (3,))).astype(np.int16)
    gyro = np.rint(c.noise(10, (3,))).astype(np.int16)
    mag = np.rint(np.array([-157, 71, 346]) + c.noise(3, (3,))).astype(np.int16)
    columns = np.hstack([accel, gyro, mag])
    names = [f"{a}{q}" for q in ("acc", "gyro", "mag") for a in "xyz"]
    return {n: columns[:, i] for i, n in enumerate(names)}


def _raw_imu(c: _Context) -> _Fields:
    return {**_imu(c), "time_usec": c.boot_us, "temperature": 2970}


def _scaled_imu2(c: _Context) -> _Fields:
    return {**_imu(c), "time_boot_ms": c.boot_ms}


def _power_status(c: _Context) -> _Fields:
    return {"Vcc": np.rint(5000 + c.noise(5)).astype(np.uint16)}


def _meminfo(c: _Context) -> _Fields:
    return {"freemem": 65535, "freemem32": 262144}


def _mission_current(c: _Context) -> _Fields:
    return {"seq": np.minimum(c.t_s // 30, 40).astype(np.uint16), "total": 41, "mission_state": 3}


def _nav_controller_output(c: _Context) -> _Fields:
    bearing = (_cdeg(c.state["heading"]) // 100).astype(np.int16)
    return {
        "nav_roll": c.noise(0.5),
        "nav_pitch": c.noise(0.5),
        "nav_bearing": bearing,
        "target_bearing": bearing,
        "wp_dist": np.rint(np.abs(c.noise(2))).astype(np.uint16),
        "alt_error": c.noise(0.01),
    }


_Builder = Callable[[_Context], _Fields]

#: ArduSub stream rates (Hz) of the sample campaign's vehicles, and the builder of each message.
CAMPAIGN_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "ATTITUDE": 10.0,
    "GLOBAL_POSITION_INT": 5.0,
    "GPS_RAW_INT": 5.0,
    "LOCAL_POSITION_NED": 5.0,
    "GPS_GLOBAL_ORIGIN": 1 / 30,
    "SCALED_PRESSURE": 2.0,
    "SCALED_PRESSURE2": 5.0,
    "VFR_HUD": 4.0,
    "SYS_STATUS": 2.0,
    "BATTERY_STATUS": 1.0,
    "SERVO_OUTPUT_RAW": 2.0,
    "RC_CHANNELS": 2.0,
    "SYSTEM_TIME": 1.0,
    "NAMED_VALUE_FLOAT": 3.0,
}
#: The benchmark log adds the rest of a BlueROV2's usual telemetry (24 message types in all).
BENCHMARK_RATES_HZ: dict[str, float] = {
    **CAMPAIGN_RATES_HZ,
    "AHRS2": 10.0,
    "EKF_STATUS_REPORT": 3.0,
    "VIBRATION": 3.0,
    "RAW_IMU": 5.0,
    "SCALED_IMU2": 5.0,
    "POWER_STATUS": 2.0,
    "MEMINFO": 2.0,
    "MISSION_CURRENT": 2.0,
    "NAV_CONTROLLER_OUTPUT": 2.0,
}
_BUILDERS: dict[str, _Builder] = {
    "HEARTBEAT": _heartbeat,
    "ATTITUDE": _attitude,
    "GLOBAL_POSITION_INT": _global_position_int,
    "GPS_RAW_INT": _gps_raw_int,
    "LOCAL_POSITION_NED": _local_position_ned,
    "GPS_GLOBAL_ORIGIN": _gps_global_origin,
    "SCALED_PRESSURE": _scaled_pressure,
    "SCALED_PRESSURE2": _scaled_pressure2,
    "VFR_HUD": _vfr_hud,
    "SYS_STATUS": _sys_status,
    "BATTERY_STATUS": _battery_status,
    "SERVO_OUTPUT_RAW": _servo_output_raw,
    "RC_CHANNELS": _rc_channels,
    "SYSTEM_TIME": _system_time,
    "NAMED_VALUE_FLOAT": _named_value_float,
    "AHRS2": _ahrs2,
    "EKF_STATUS_REPORT": _ekf_status_report,
    "VIBRATION": _vibration,
    "RAW_IMU": _raw_imu,
    "SCALED_IMU2": _scaled_imu2,
    "POWER_STATUS": _power_status,
    "MEMINFO": _meminfo,
    "MISSION_CURRENT": _mission_current,
    "NAV_CONTROLLER_OUTPUT": _nav_controller_output,
}


@dataclass(frozen=True)
class Samples:
    """The water-temperature samples a survey took (one per SCALED_PRESSURE2 frame), with true positions."""

    time_us: np.ndarray  # UTC µs at which the frame was sent
    east_m: np.ndarray
    north_m: np.ndarray
    depth_m: np.ndarray
    temperature_c: np.ndarray  # as written to the log (0.01 °C steps)


@dataclass(frozen=True)
class Survey:
    """One simulated vehicle run: its telemetry streams and the samples they carry."""

    site: Site
    vehicle: Vehicle
    track: Track
    streams: tuple[Stream, ...]
    samples: Samples


def _send_times_us(start_us: int, duration_s: float, rate_hz: float, rng: np.random.Generator) -> np.ndarray:
    period_us = _US / rate_hz
    phase_us = rng.uniform(0, period_us)
    k = np.arange(int((duration_s * _US - phase_us) // period_us) + 1)
    jitter = rng.integers(-_SCHEDULER_JITTER_US, _SCHEDULER_JITTER_US + 1, k.size)
    return start_us + np.rint(phase_us + k * period_us).astype(np.int64) + jitter


def simulate_survey(
    site: Site,
    vehicle: Vehicle,
    rng: np.random.Generator,
    rates_hz: dict[str, float] = CAMPAIGN_RATES_HZ,
    duration_s: float | None = None,
) -> Survey:
    """Simulate one vehicle's lawnmower survey of a site's region and the telemetry ArduSub sends.

    Args:
        site: where, when, and the water.
        vehicle: which vehicle, its track and its position sensors.
        rng: every random number comes from it.
        rates_hz: message types to send and their rates.
        duration_s: None for one survey (dive, lawnmower, surface); otherwise the lawnmower is
            run back and forth, at the vehicle's depth, for that long.
    """
    waypoints = lawnmower_waypoints(vehicle, site.field.region_size_m)
    dive_s = 0.0 if vehicle.gps else 15.0
    track = Track(waypoints, vehicle.speed_m_s, vehicle.depth_m, dive_s, loop=duration_s is not None)
    duration = track.duration_s if duration_s is None else duration_s
    start_us = site.start_us + round(vehicle.start_delay_s * _US)
    drain = 5.0 / 3600  # % per second: a BlueROV2 battery lasts about 3 h of survey
    # ArduSub sets the EKF origin at the first GPS fix; a DVL-only vehicle gets it from the
    # operator, at the launch point.
    if vehicle.gps:
        origin = (float(waypoints[0, 0]), float(waypoints[0, 1]))
    else:
        origin = (site.ekf_origin_east_m, site.ekf_origin_north_m)

    streams = []
    samples: Samples | None = None
    for name, rate in rates_hz.items():
        send = _send_times_us(start_us, duration, rate, rng)
        t_s = (send - start_us) / _US
        state = track.at(t_s)
        state["depth"] = state["depth"] + (0.01 if vehicle.gps else 0.02) * rng.standard_normal(t_s.size)
        c = _Context(site, vehicle, send, t_s, state, rng, drain, *origin)
        fields = _BUILDERS[name](c)
        streams.append(Stream(name, send + _LINK_LATENCY_US, fields, vehicle.system_id, 1))
        if name == "SCALED_PRESSURE2":
            samples = Samples(
                send, state["east"], state["north"], state["depth"], fields["temperature"] / 100.0
            )
    gcs = _send_times_us(start_us, duration, 1.0, rng)
    gcs_heartbeat = {"type": 6, "autopilot": 8, "base_mode": 192, "system_status": 4, "mavlink_version": 3}
    streams.append(Stream("HEARTBEAT", gcs, gcs_heartbeat, GCS_SYSTEM_ID, GCS_COMPONENT_ID))
    if samples is None:
        empty = np.zeros(0)
        samples = Samples(np.zeros(0, np.int64), empty, empty, empty, empty)
    return Survey(site, vehicle, track, tuple(streams), samples)


# ---------------------------------------------------------------------------------------------
# Damage


@dataclass(frozen=True)
class Damage:
    """Where a tlog was damaged on purpose, in the damaged file's byte offsets."""

    garbage: tuple[tuple[int, int], ...]  # (offset, length) of bytes inserted between records
    flipped: tuple[tuple[int, str, int], ...]  # (record offset, message type, byte offset of the flipped bit)
    intact_frames: dict[str, int]  # valid frames left of each message type


def _garbage(rng: np.random.Generator, fake_header: bool) -> bytes:
    """Random bytes; with `fake_header`, a MAVLink 2 magic and a header that claims a long payload."""
    junk = rng.integers(0, 256, int(rng.integers(5, 40)), dtype=np.uint8).tobytes()
    if fake_header:
        # A reader that trusts this length would skip the real frames that follow.
        junk = junk[:3] + bytes([0xFD, 200, 0, 0, 7, 1, 1, 30, 0, 0]) + junk[3:]
    return junk


def damage(
    encoded: EncodedTlog, rng: np.random.Generator, garbage_blocks: int = 3, bit_flips: int = 2
) -> tuple[bytes, Damage]:
    """Insert garbage between records and flip one payload bit in a few frames, at places drawn from `rng`.

    Flips go only into types with at least 100 frames, so no type loses its only frames. The
    first garbage block carries a fake frame header.
    """
    n = len(encoded.offset)
    names, counts = np.unique(encoded.name, return_counts=True)
    common = np.isin(encoded.name, names[counts >= 100])
    flip_records = np.sort(rng.choice(np.flatnonzero(common), bit_flips, replace=False))
    garbage_before = np.sort(rng.choice(np.arange(1, n), garbage_blocks, replace=False))
    data = bytearray(encoded.data)
    flips = []
    for r in flip_records:
        header = 10 if data[encoded.offset[r] + 8] == 0xFD else 6
        payload_len = data[encoded.offset[r] + 9]
        at = int(encoded.offset[r]) + 8 + header + int(rng.integers(0, payload_len))
        data[at] ^= 1 << int(rng.integers(0, 8))
        flips.append((int(r), str(encoded.name[r]), at))
    out = bytearray()
    garbage = []
    cut = 0
    shift = np.zeros(n + 1, np.int64)  # bytes inserted before each record
    for i, r in enumerate(garbage_before):
        out += data[cut : encoded.offset[r]]
        junk = _garbage(rng, fake_header=i == 0)
        garbage.append((len(out), len(junk)))
        out += junk
        shift[r:] += len(junk)
        cut = int(encoded.offset[r])
    out += data[cut:]
    intact = encoded.frame_counts()
    for _, name, _ in flips:
        intact[name] -= 1
    flipped = tuple((int(encoded.offset[r] + shift[r]), name, at + int(shift[r])) for r, name, at in flips)
    return bytes(out), Damage(tuple(garbage), flipped, intact)


# ---------------------------------------------------------------------------------------------
# BlueOS recordings

#: Sites whose dives the sample campaign also holds as BlueOS MCAP, in a `<site>-blueos` folder.
BLUEOS_SITES: tuple[str, ...] = ("carnegie",)
# One chunk holds a few seconds of a dive; larger chunks compress no better.
_MCAP_CHUNK_BYTES = 1024 * 1024


def _json_column(column: np.ndarray) -> list[Any]:
    """One field's values as mavlink2rest writes them: numbers, lists for arrays, bytes for chars."""
    if column.dtype == np.float32:
        # mavlink2rest prints a float32 in the fewest digits that read back to it (1016.4); via
        # float64 it would carry the float32's binary tail (1016.4000244140625): longer, no truer.
        return column.astype(str).astype(np.float64).tolist()
    return column.tolist()


def blueos_records(encoded: EncodedTlog) -> list[tuple[int, Message]]:
    """Return a tlog's frames as BlueOS records them: (log_time ns, decoded message), in file order.

    BlueOS's mavlink2rest decodes every frame it forwards and its recorder stamps each when it
    arrives, so the recording of a dive holds the tlog's messages at the tlog's times. Pass the
    clean `encoded` tlog: a recorder never sees a frame that fails its CRC.
    """
    tables = decode_tlog(np.frombuffer(encoded.data, np.uint8), "BlueOS recording").messages
    columns = {
        name: (
            {f: _json_column(t[f]) for f in t.values.dtype.names or ()},
            t.sysid.tolist(),
            t.compid.tolist(),
        )
        for name, t in tables.items()
    }
    next_row = dict.fromkeys(tables, 0)
    records = []
    for time_us, name in zip(encoded.time_us.tolist(), encoded.name.tolist(), strict=True):
        fields, sysid, compid = columns[name]
        j = next_row[name]
        next_row[name] = j + 1
        message = Message(name, {f: values[j] for f, values in fields.items()}, sysid[j], compid[j])
        records.append((time_us * 1000, message))
    return records


# ---------------------------------------------------------------------------------------------
# The bundled sample campaign and the benchmark log


def _site_truth(site: Site) -> dict[str, Any]:
    half = site.field.region_size_m / 2
    corners = {}
    for key, (e, n) in {
        "nw": (-half, half),
        "ne": (half, half),
        "sw": (-half, -half),
        "se": (half, -half),
    }.items():
        lat, lon = local_to_latlon(site.centre_lat_deg, site.centre_lon_deg, np.array(e), np.array(n))
        corners[key] = [round(float(lat), 9), round(float(lon), 9)]
    f = site.field
    return {
        "title": site.title,
        "centre_lat_deg": site.centre_lat_deg,
        "centre_lon_deg": site.centre_lon_deg,
        "elevation_m": site.elevation_m,
        "surface_pressure_hpa": site.surface_pressure_hpa,
        "water_density_kg_m3": FRESH_WATER_DENSITY_KG_M3,
        "start_utc_us": site.start_us,
        "region": {
            "size_m": f.region_size_m,
            "corners_lat_lon_deg": corners,
            "grid": {"rows": f.cells_per_side, "cols": f.cells_per_side, "cell_size_m": f.cell_size_m},
            "orientation": "row 0 is the north edge, column 0 the west edge",
        },
        "temperature_field": {
            "range_c": list(f.range_c),
            "centre_c": f.centre_c,
            "east_gradient_c_per_m": f.east_gradient_c_per_m,
            "north_gradient_c_per_m": f.north_gradient_c_per_m,
            "sensor_noise_c": f.sensor_noise_c,
            "depth_dependence": "none (vertically mixed over 0-2 m)",
            "patches": [asdict(p) for p in f.patches],
        },
    }


def _file_truth(
    survey: Survey, encoded: EncodedTlog, data: bytes, hurt: Damage, origin: dict[str, float]
) -> dict[str, Any]:
    v = survey.vehicle
    return {
        "format": "tlog",
        "site": survey.site.key,
        "vehicle": v.name,
        "system_id": v.system_id,
        "position": "GPS (GLOBAL_POSITION_INT, GPS_RAW_INT fix 3)"
        if v.gps
        else "DVL only (LOCAL_POSITION_NED + GPS_GLOBAL_ORIGIN)",
        "depth_m": v.depth_m,
        "lanes": v.lanes,
        "speed_m_s": v.speed_m_s,
        "mavlink_version": 2,
        "bytes": len(data),
        "sha256": hashlib.sha256(data).hexdigest(),
        "records": len(encoded.offset),
        "first_time_us": int(encoded.time_us[0]),
        "last_time_us": int(encoded.time_us[-1]),
        "temperature_samples": len(survey.samples.time_us),
        "ekf_origin_lat_lon_deg": [origin["lat"], origin["lon"]],
        "intact_frames": hurt.intact_frames,
        "garbage": [{"offset": o, "length": n} for o, n in hurt.garbage],
        "bit_flipped_frames": [{"record_offset": r, "type": t, "byte_offset": b} for r, t, b in hurt.flipped],
    }


def _mcap_truth(
    survey: Survey, tlog_rel: str, records: list[tuple[int, Message]], data: bytes
) -> dict[str, Any]:
    by_topic = Counter(f"mavlink/{m.system_id}/{m.component_id}/{m.name}" for _, m in records)
    by_topic[FIREHOSE_TOPIC] = len(records)  # BlueOS sends every message out once more there
    return {
        "format": "blueos-mcap",
        "site": survey.site.key,
        "vehicle": survey.vehicle.name,
        "system_id": survey.vehicle.system_id,
        "same_survey_as": tlog_rel,
        "damage": "none",
        "compression": "zstd",
        "bytes": len(data),
        "sha256": hashlib.sha256(data).hexdigest(),
        "messages": sum(by_topic.values()),
        "messages_by_topic": dict(sorted(by_topic.items())),
        "first_log_time_ns": records[0][0],
        "last_log_time_ns": records[-1][0],
        "temperature_samples": len(survey.samples.time_us),
    }


def sample_campaign(seed: int = 2019) -> list[tuple[Survey, EncodedTlog, bytes, Damage]]:
    """Simulate every vehicle of every site of the sample campaign: the survey, its clean and damaged bytes."""
    runs = []
    for site_index, site in enumerate(SITES):
        for vehicle in site.vehicles:
            rng = np.random.default_rng([seed, site_index, vehicle.system_id])
            survey = simulate_survey(site, vehicle, rng)
            encoded = encode_streams(survey.streams)
            data, hurt = damage(encoded, rng)
            runs.append((survey, encoded, data, hurt))
    return runs


def write_sample_campaign(folder: Path, seed: int = 2019) -> dict[str, Any]:
    """Write the synthetic sample campaign into `folder`: one tlog per vehicle per site, truth.json.

    The dives of each site of `BLUEOS_SITES` are written once more, undamaged, as the BlueOS MCAP
    of the same simulation (`<site>-blueos/<site>-<vehicle>.mcap`, firehose included). Returns
    the truth record that `truth.json` holds. The folder is replaced atomically.
    """
    truth: dict[str, Any] = {
        "synthetic": True,
        "description": "Synthetic BlueROV2 (ArduSub) telemetry for testing and demos; no real vehicle "
        "recorded it. Sites, dates and temperatures are modelled on the UW-MARL paper's July-2019 field work.",
        "seed": seed,
        "sites": {site.key: _site_truth(site) for site in SITES},
        "files": {},
    }
    files: dict[str, bytes] = {}
    for survey, encoded, data, hurt in sample_campaign(seed):
        key = survey.site.key
        stem = f"{key}-{survey.vehicle.file_stem}"
        rel = f"{key}/{stem}.tlog"
        origin_stream = next(s for s in survey.streams if s.name == "GPS_GLOBAL_ORIGIN")
        origin = {
            "lat": int(np.asarray(origin_stream.fields["latitude"]).ravel()[0]) / 1e7,
            "lon": int(np.asarray(origin_stream.fields["longitude"]).ravel()[0]) / 1e7,
        }
        truth["files"][rel] = _file_truth(survey, encoded, data, hurt, origin)
        files[rel] = data
        if key in BLUEOS_SITES:
            records = blueos_records(encoded)
            mcap = encode_blueos_mcap(records, chunk_size=_MCAP_CHUNK_BYTES)
            mcap_rel = f"{key}-blueos/{stem}.mcap"
            truth["files"][mcap_rel] = _mcap_truth(survey, rel, records, mcap)
            files[mcap_rel] = mcap
    with replace_dir(folder) as tmp:
        for rel, data in files.items():
            write_bytes(tmp / rel, data)
        write_text(tmp / "truth.json", manifest.dumps(truth))
        manifest.seal(tmp, manifest.build("sample-campaign", {"seed": seed}, []))
    return truth


def write_benchmark_tlog(path: Path, duration_s: float = 3600.0, seed: int = 0) -> EncodedTlog:
    """Write a long, clean tlog of one surface BlueROV2 sending 24 message types (~14 MB per hour)."""
    site = SITES[0]
    survey = simulate_survey(
        site, site.vehicles[0], np.random.default_rng(seed), BENCHMARK_RATES_HZ, duration_s
    )
    encoded = encode_streams(survey.streams)
    write_bytes(path, encoded.data)
    return encoded
