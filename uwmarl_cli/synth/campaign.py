"""The bundled sample campaign's files with their truth, and the long benchmark log."""

from __future__ import annotations

import hashlib
from collections import Counter
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from uwmarl_cli import manifest
from uwmarl_cli._atomic import replace_dir, write_bytes, write_text
from uwmarl_cli.ingest.mcap_writer import FIREHOSE_TOPIC, encode_blueos_mcap
from uwmarl_cli.mavlink.writer import EncodedTlog, Message, encode_streams
from uwmarl_cli.synth.blueos import BLUEOS_SITES, blueos_records
from uwmarl_cli.synth.damage import Damage, damage_tlog
from uwmarl_cli.synth.dives import SITES, SimSite
from uwmarl_cli.synth.geo import local_to_latlon
from uwmarl_cli.synth.telemetry import (
    BENCHMARK_RATES_HZ,
    FRESH_WATER_DENSITY_KG_M3,
    SimSurvey,
    simulate_survey,
)

# One chunk of a BlueOS MCAP holds a few seconds of a dive; larger chunks compress no better.
_MCAP_CHUNK_BYTES = 1024 * 1024


def _site_truth(site: SimSite) -> dict[str, Any]:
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
    survey: SimSurvey, encoded: EncodedTlog, data: bytes, hurt: Damage, origin: dict[str, float]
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
    survey: SimSurvey, tlog_rel: str, records: list[tuple[int, Message]], data: bytes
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


def sample_campaign(seed: int = 2019) -> list[tuple[SimSurvey, EncodedTlog, bytes, Damage]]:
    """Simulate every vehicle of every site of the sample campaign: the survey, its clean and damaged bytes."""
    runs = []
    for site_index, site in enumerate(SITES):
        for vehicle in site.vehicles:
            rng = np.random.default_rng([seed, site_index, vehicle.system_id])
            survey = simulate_survey(site, vehicle, rng)
            encoded = encode_streams(survey.streams)
            data, hurt = damage_tlog(encoded, rng)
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
