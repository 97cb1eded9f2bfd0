"""The simulator's vehicles: fly a mission's items and sample the water along the whole path.

A vehicle starts on the surface at its launch point, runs each leg in a straight line at cruise
speed (depth changes on the way), holds at each waypoint for its hold time, and when the
mission ends holds at the last waypoint (ArduSub keeps position at the end of a mission) until
the budget is spent. The sensor reads at its rate the whole time. Logged positions carry the
scenario's positioning error: white GPS error on the surface, a DVL random-walk drift submerged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from uwmarl_cli.evaluate.scenario import Scenario, ScenarioVehicle
from uwmarl_cli.evaluate.world import World

#: (x_m, y_m, depth_m, hold_s) of one mission waypoint in the local frame.
Item = tuple[float, float, float, float]


@dataclass(frozen=True, eq=False)
class Track:
    """A vehicle's true path: knots (time, x, y, depth) joined by straight legs."""

    t_s: np.ndarray
    x_m: np.ndarray
    y_m: np.ndarray
    depth_m: np.ndarray
    mission_s: float  # when the last item's hold ends

    def at(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """True x, y and depth at each time (seconds since the track began); after the end it holds."""
        return (
            np.interp(t_s, self.t_s, self.x_m),
            np.interp(t_s, self.t_s, self.y_m),
            np.interp(t_s, self.t_s, self.depth_m),
        )


def track_of(vehicle: ScenarioVehicle, items: Sequence[Item]) -> Track:
    """The track of a vehicle flying `items` from its launch point on the surface."""
    t, x, y, d = [0.0], [vehicle.start_east_m], [vehicle.start_north_m], [0.0]
    for ix, iy, idepth, hold in items:
        leg = math.dist((x[-1], y[-1], d[-1]), (ix, iy, idepth)) / vehicle.cruise_speed_m_s
        for dt in (leg, hold):
            t.append(t[-1] + dt)
            x.append(ix)
            y.append(iy)
            d.append(idepth)
    return Track(np.array(t), np.array(x), np.array(y), np.array(d), mission_s=t[-1])


@dataclass(frozen=True, eq=False)
class Flight:
    """The samples of one vehicle's flight: times, true and logged positions, readings."""

    t_s: np.ndarray  # since the flight began
    x_m: np.ndarray  # true
    y_m: np.ndarray
    depth_m: np.ndarray
    logged_x_m: np.ndarray  # as the vehicle's navigation reports it
    logged_y_m: np.ndarray
    value_c: np.ndarray


def sample_times(duration_s: float, rate_hz: float, rng: np.random.Generator) -> np.ndarray:
    """Sensor times over `duration_s` at `rate_hz`, from a random phase."""
    period = 1.0 / rate_hz
    return rng.uniform(0, period) + period * np.arange(max(0, math.floor(duration_s * rate_hz)))


def position_error(
    vehicle: ScenarioVehicle, scenario: Scenario, t_s: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """East and north error of the logged position at increasing times `t_s`."""
    n = t_s.size
    if vehicle.gps:
        return scenario.gps_std_m * rng.standard_normal(n), scenario.gps_std_m * rng.standard_normal(n)
    dt = np.diff(t_s, prepend=0.0)
    step = scenario.dvl_drift_m_per_sqrt_s * np.sqrt(np.maximum(dt, 0.0))
    return np.cumsum(step * rng.standard_normal(n)), np.cumsum(step * rng.standard_normal(n))


def fly(
    world: World,
    vehicle: ScenarioVehicle,
    track: Track,
    t0_s: float,
    duration_s: float,
    rng: np.random.Generator,
) -> Flight:
    """Fly `track` for `duration_s` from time `t0_s` of the world, sampling at the survey's sensor rate."""
    scenario = world.scenario
    t = sample_times(duration_s, scenario.sensor_rate_hz, rng)
    x, y, depth = track.at(t)
    ex, ey = position_error(vehicle, scenario, t, rng)
    value = world.measure_c(x, y, t0_s + t, rng)
    return Flight(t, x, y, depth, x + ex, y + ey, value)
