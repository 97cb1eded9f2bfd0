"""ArduSub telemetry of a simulated dive: every message stream a BlueROV2 sends, at its rates."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from uwmarl_cli.mavlink.writer import Stream
from uwmarl_cli.synth.dives import SimSite, SimVehicle, Track, lawnmower_waypoints
from uwmarl_cli.synth.geo import local_to_latlon

G_M_S2 = 9.80665
FRESH_WATER_DENSITY_KG_M3 = 997.0
GCS_SYSTEM_ID = 255
GCS_COMPONENT_ID = 190  # QGroundControl
_US = 1_000_000
_LINK_LATENCY_US = 18_000  # vehicle to ground station; the tlog stamps arrival times
_SCHEDULER_JITTER_US = 2_000


@dataclass(frozen=True)
class _Context:
    """What every message builder may read about the vehicle at its stream's send times."""

    site: SimSite
    vehicle: SimVehicle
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
class SimSurvey:
    """One simulated vehicle run: its telemetry streams and the samples they carry."""

    site: SimSite
    vehicle: SimVehicle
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
    site: SimSite,
    vehicle: SimVehicle,
    rng: np.random.Generator,
    rates_hz: dict[str, float] = CAMPAIGN_RATES_HZ,
    duration_s: float | None = None,
) -> SimSurvey:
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
    return SimSurvey(site, vehicle, track, tuple(streams), samples)
