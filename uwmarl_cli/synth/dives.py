"""The sample campaign's sites and vehicles, and the tracks their lawnmower dives follow."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uwmarl_cli.synth.water import Patch, TemperatureField

_US = 1_000_000


@dataclass(frozen=True)
class SimVehicle:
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
class SimSite:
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
    vehicles: tuple[SimVehicle, ...]


def _vehicles(speed_m_s: float) -> tuple[SimVehicle, ...]:
    return (
        SimVehicle("sys1", 1, True, 0.12, "east-west", 2 / 3, speed_m_s, 0.0, 412.0, 87.0),
        SimVehicle("sys2", 2, False, 1.5, "north-south", 2 / 3, speed_m_s, 20.0, 538.0, 92.0),
    )


#: The two sites of the sample campaign, modelled on the paper's July-2019 field work.
SITES: tuple[SimSite, ...] = (
    SimSite(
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
    SimSite(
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


def lawnmower_waypoints(vehicle: SimVehicle, region_size_m: float, margin_m: float = 0.05) -> np.ndarray:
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
