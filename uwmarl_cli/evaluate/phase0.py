"""The Phase-0 survey every method starts from: flown, recorded as ArduSub tlogs, ingested and gridded.

Each vehicle sweeps its own strip of the region with lanes the scenario's `lane_spacing_m`
apart (the planners' strip lawnmower with a fixed lane count). The tlogs carry what a
BlueROV2 sends for this: HEARTBEAT, GLOBAL_POSITION_INT (all-zero position without GPS),
LOCAL_POSITION_NED with GPS_GLOBAL_ORIGIN on the DVL vehicle, and the Bar30's SCALED_PRESSURE2
(water temperature and pressure at the sensor rate); `uwmarl_cli.ingest.ingest` and
the grid stage (`uwmarl_cli.grid.stage`) make the campaign folder from them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from uwmarl_cli import layout
from uwmarl_cli._atomic import write_bytes
from uwmarl_cli.evaluate.fly import Item, Track, position_error, sample_times, track_of
from uwmarl_cli.evaluate.scenario import Scenario, ScenarioVehicle
from uwmarl_cli.evaluate.world import World
from uwmarl_cli.mavlink.writer import Stream, encode_streams
from uwmarl_cli.planners import PlannerVehicle, Region
from uwmarl_cli.planners.lawnmower import lane_points, strip
from uwmarl_cli.synth import bar30_pressure_hpa, latlon_to_local, local_to_latlon

#: When every simulated Phase-0 survey starts: 2019-07-16 14:00:00 UTC, in µs.
START_US = 1_563_285_600_000_000
SURFACE_PRESSURE_HPA = 1013.25
POSITION_RATE_HZ = 5.0
_US = 1_000_000
_ORIGIN_PERIOD_S = 30.0


@dataclass(frozen=True, eq=False)
class Phase0:
    """The campaign folder of a seed's Phase-0 survey and its samples in the local frame."""

    campaign: Path
    duration_s: float  # the longest vehicle's survey
    x_m: np.ndarray  # positions as ingested (the vehicles' navigation, errors included)
    y_m: np.ndarray
    value_c: np.ndarray
    end_xy: tuple[tuple[float, float], ...]  # where each vehicle finished


def phase0_items(scenario: Scenario) -> list[list[Item]]:
    """Each vehicle's Phase-0 waypoints: its strip swept with lanes `lane_spacing_m` apart."""
    region = Region(-scenario.width_m / 2, -scenario.height_m / 2, scenario.width_m / 2, scenario.height_m / 2)
    n = len(scenario.vehicles)
    out = []
    for k, v in enumerate(scenario.vehicles):
        part = strip(region, k, n)
        across = min(part.width_m, part.height_m)
        lanes = max(1, round(across / scenario.lane_spacing_m))
        vehicle = PlannerVehicle(v.id, v.start_east_m, v.start_north_m, v.cruise_speed_m_s, v.hold_s, v.depth_m)
        points = lane_points(vehicle, part, lanes)
        out.append([(x, y, v.depth_m, 0.0, v.cruise_speed_m_s) for x, y in points])
    return out


def survey_phase0(world: World, seed: int, folder: Path) -> Phase0:
    """Fly the Phase-0 survey of `world`, write its tlogs under `folder/logs`, ingest and grid into `folder/campaign`."""
    from uwmarl_cli.grid import GridOptions
    from uwmarl_cli.grid import stage as grid_stage
    from uwmarl_cli.grid.options import Projection
    from uwmarl_cli.ingest import ingest, read_samples

    s = world.scenario
    tracks = [track_of(v, items) for v, items in zip(s.vehicles, phase0_items(s), strict=True)]
    duration = max(t.mission_s for t in tracks)
    logs = folder / "logs"
    for k, (v, track) in enumerate(zip(s.vehicles, tracks, strict=True)):
        rng = np.random.default_rng([seed, 0xF0, k])
        streams = _streams(world, v, track, rng)
        write_bytes(logs / f"{s.name}-{v.id}.tlog", encode_streams(streams).data)
    campaign = folder / "campaign"
    ingest([logs], campaign)
    (south, west), (north, east) = _corners(s)
    options = GridOptions(rows=s.rows, cols=s.cols, bbox=(south, west, north, east), projection=Projection.AEQD)
    # The grid stage as it is, but for the heatmaps: nobody looks at them, the methods read the tables.
    grid_stage.write(campaign / layout.GRID_DIR, grid_stage.compute(campaign, options), heatmaps=False)
    samples = read_samples(campaign, ["lat_deg", "lon_deg", "temperature_c"])
    x, y = latlon_to_local(
        s.centre_lat_deg, s.centre_lon_deg, samples["lat_deg"].to_numpy(), samples["lon_deg"].to_numpy()
    )
    ends = tuple((float(t.x_m[-1]), float(t.y_m[-1])) for t in tracks)
    return Phase0(campaign, duration, np.asarray(x), np.asarray(y), samples["temperature_c"].to_numpy(), ends)


def _corners(s: Scenario) -> tuple[tuple[float, float], tuple[float, float]]:
    """(lat, lon) of the region's south-west and north-east corners."""
    lat, lon = local_to_latlon(
        s.centre_lat_deg,
        s.centre_lon_deg,
        np.array([-s.width_m / 2, s.width_m / 2]),
        np.array([-s.height_m / 2, s.height_m / 2]),
    )
    return (float(lat[0]), float(lon[0])), (float(lat[1]), float(lon[1]))


def _deg_e7(deg: np.ndarray) -> np.ndarray:
    return np.rint(np.asarray(deg) * 1e7).astype(np.int32)


def _streams(world: World, v: ScenarioVehicle, track: Track, rng: np.random.Generator) -> list[Stream]:
    """The telemetry a BlueROV2 sends while flying `track`, as columns per message type."""
    s = world.scenario
    duration = track.mission_s
    sid = v.sysid

    def stamps(t: np.ndarray) -> np.ndarray:
        return START_US + np.rint(t * _US).astype(np.int64)

    def boot_ms(t: np.ndarray) -> np.ndarray:
        return np.rint(t * 1000).astype(np.uint32)

    heartbeat_t = np.arange(0.0, duration, 1.0)
    heartbeat = {"type": 12, "autopilot": 3, "base_mode": 209, "custom_mode": 3, "system_status": 4, "mavlink_version": 3}
    streams = [Stream("HEARTBEAT", stamps(heartbeat_t), heartbeat, sid, 1)]

    pos_t = sample_times(duration, POSITION_RATE_HZ, rng)
    x, y, depth = track.at(pos_t)
    ex, ey = position_error(v, s, pos_t, rng)
    gpi = {"time_boot_ms": boot_ms(pos_t), "relative_alt": np.rint(-depth * 1000).astype(np.int32), "hdg": 65535}
    if v.gps:
        lat, lon = local_to_latlon(s.centre_lat_deg, s.centre_lon_deg, x + ex, y + ey)
        gpi.update(lat=_deg_e7(lat), lon=_deg_e7(lon), alt=np.rint(-depth * 1000).astype(np.int32))
    streams.append(Stream("GLOBAL_POSITION_INT", stamps(pos_t), gpi, sid, 1))
    if not v.gps:
        ox, oy = v.start_east_m, v.start_north_m
        local = {"time_boot_ms": boot_ms(pos_t), "x": y + ey - oy, "y": x + ex - ox, "z": depth}
        streams.append(Stream("LOCAL_POSITION_NED", stamps(pos_t), local, sid, 1))
        olat, olon = local_to_latlon(s.centre_lat_deg, s.centre_lon_deg, np.array(ox), np.array(oy))
        origin_t = np.arange(0.0, duration, _ORIGIN_PERIOD_S)
        origin = {"latitude": _deg_e7(olat), "longitude": _deg_e7(olon), "altitude": 0}
        streams.append(Stream("GPS_GLOBAL_ORIGIN", stamps(origin_t), origin, sid, 1))

    sensor_t = sample_times(duration, s.sensor_rate_hz, rng)
    sx, sy, sdepth = track.at(sensor_t)
    water = world.measure_c(sx, sy, sensor_t, rng)
    pressure = {
        "time_boot_ms": boot_ms(sensor_t),
        "press_abs": bar30_pressure_hpa(SURFACE_PRESSURE_HPA, sdepth),
        "temperature": np.rint(water * 100).astype(np.int16),
    }
    streams.append(Stream("SCALED_PRESSURE2", stamps(sensor_t), pressure, sid, 1))
    return streams
