"""The survey simulator: geometry, the water, the tracks, the telemetry and the damage it applies."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil
from pyproj import Transformer

from uwmarl_cli import synth
from uwmarl_cli.mavlink.writer import encode_records, encode_streams

RARITAN = synth.SITES[0]


def _pymavlink_counts(path: Path) -> Counter[str]:
    conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    counts: Counter[str] = Counter()
    while (msg := conn.recv_match()) is not None:
        counts[msg.get_type()] += 1
    return counts


def test_local_metres_agree_with_an_azimuthal_equidistant_projection() -> None:
    lat0, lon0 = RARITAN.centre_lat_deg, RARITAN.centre_lon_deg
    east = np.array([-20.0, -4.0, 0.0, 3.5, 20.0])
    north = np.array([15.0, -4.0, 0.0, 2.0, -20.0])
    lat, lon = synth.local_to_latlon(lat0, lon0, east, north)
    aeqd = Transformer.from_crs(
        "EPSG:4326", f"+proj=aeqd +lat_0={lat0} +lon_0={lon0} +datum=WGS84", always_xy=True
    )
    x, y = aeqd.transform(lon, lat)
    assert np.max(np.abs(x - east)) < 1e-3
    assert np.max(np.abs(y - north)) < 1e-3
    back_east, back_north = synth.latlon_to_local(lat0, lon0, lat, lon)
    assert np.allclose(back_east, east, atol=1e-9) and np.allclose(back_north, north, atol=1e-9)


def test_ten_metres_of_fresh_water_weigh_about_one_atmosphere() -> None:
    # 1 atm (1013.25 hPa) is 10.36 m of water at 997 kg/m³.
    assert synth.bar30_pressure_hpa(1000.0, np.array(10.36)) - 1000.0 == pytest.approx(1013.25, abs=1.0)


def _dense_measurements(field: synth.TemperatureField, n: int = 40_000) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(7)
    half = field.region_size_m / 2
    east, north = rng.uniform(-half, half, (2, n))
    return east, north, field.measure_c(east, north, rng)


@pytest.mark.parametrize("site", synth.SITES, ids=lambda s: s.key)
def test_the_field_stays_in_its_range_and_its_patches_hold_the_most_variance(site: synth.SimSite) -> None:
    field = site.field
    east, north, temp = _dense_measurements(field)
    low, high = field.range_c
    assert low <= temp.min() and temp.max() <= high
    row, col = field.cell_of(east, north)
    var = np.array([[temp[(row == r) & (col == c)].var() for c in range(4)] for r in range(4)])
    ranked = np.argsort(var, axis=None)[::-1][: len(field.patches)]
    assert {divmod(int(i), 4) for i in ranked} == {(p.row, p.col) for p in field.patches}
    # A patch's variance stands well clear of every plain cell's.
    plain = np.ones_like(var, bool)
    for p in field.patches:
        plain[p.row, p.col] = False
    assert min(var[p.row, p.col] for p in field.patches) > 4 * var[plain].max()


def test_cells_follow_the_grid_orientation_row_0_north_col_0_west() -> None:
    field = RARITAN.field
    row, col = field.cell_of(np.array([-3.9, 3.9, 0.1, 9.0]), np.array([3.9, -3.9, 0.1, 0.0]))
    assert row.tolist() == [0, 3, 1, -1]
    assert col.tolist() == [0, 3, 2, -1]


@pytest.mark.parametrize("vehicle", RARITAN.vehicles, ids=lambda v: v.name)
def test_lawnmower_track_covers_every_cell_inside_the_region(vehicle: synth.SimVehicle) -> None:
    survey = synth.simulate_survey(RARITAN, vehicle, np.random.default_rng(1))
    s = survey.samples
    row, col = RARITAN.field.cell_of(s.east_m, s.north_m)
    assert (row >= 0).all()
    counts = np.zeros((4, 4), int)
    np.add.at(counts, (row, col), 1)
    assert counts.min() >= 50


def test_dvl_vehicle_dives_to_its_depth_and_surfaces_again() -> None:
    vehicle = RARITAN.vehicles[1]
    survey = synth.simulate_survey(RARITAN, vehicle, np.random.default_rng(1))
    depth = survey.samples.depth_m
    assert depth[0] < 0.3 and depth[-1] < 0.3
    assert np.median(depth) == pytest.approx(vehicle.depth_m, abs=0.05)


def test_same_seed_gives_the_same_bytes_and_another_seed_does_not() -> None:
    vehicle = RARITAN.vehicles[0]

    def encode(seed: int) -> bytes:
        return encode_streams(
            synth.simulate_survey(RARITAN, vehicle, np.random.default_rng(seed)).streams
        ).data

    assert encode(3) == encode(3)
    assert encode(3) != encode(4)


def test_damage_is_where_it_says_and_spliced_out_leaves_only_the_flipped_frames_bad(tmp_path: Path) -> None:
    survey = synth.simulate_survey(RARITAN, RARITAN.vehicles[0], np.random.default_rng(5))
    encoded = encode_streams(survey.streams)
    data, hurt = synth.damage_tlog(encoded, np.random.default_rng(6))
    assert len(data) == len(encoded.data) + sum(n for _, n in hurt.garbage)
    spliced = bytearray(data)
    for offset, length in sorted(hurt.garbage, reverse=True):
        del spliced[offset : offset + length]
    clean = bytearray(encoded.data)
    diff = np.flatnonzero(np.frombuffer(bytes(spliced), np.uint8) != np.frombuffer(bytes(clean), np.uint8))
    assert len(diff) == len(hurt.flipped)
    for (_, _, byte_offset), at in zip(sorted(hurt.flipped), diff, strict=True):
        shift = sum(n for o, n in hurt.garbage if o < byte_offset)
        assert byte_offset - shift == at
        assert bin(spliced[at] ^ clean[at]).count("1") == 1
    path = tmp_path / "spliced.tlog"
    path.write_bytes(bytes(spliced))
    counts = _pymavlink_counts(path)
    assert counts.pop("BAD_DATA") == len(hurt.flipped)
    assert dict(counts) == hurt.intact_frames


def test_benchmark_log_sends_24_message_types_at_an_hours_rate_of_about_14_mb(tmp_path: Path) -> None:
    path = tmp_path / "bench.tlog"
    encoded = synth.write_benchmark_tlog(path, duration_s=120.0, seed=0)
    counts = _pymavlink_counts(path)
    assert "BAD_DATA" not in counts
    assert dict(counts) == encoded.frame_counts()
    assert len(counts) == 24
    per_hour = 3600 / 120
    assert 12e6 < path.stat().st_size * per_hour < 16e6
    assert 250_000 < sum(counts.values()) * per_hour < 350_000


@pytest.mark.parametrize("vehicle", RARITAN.vehicles, ids=lambda v: v.name)
def test_blueos_records_are_the_tlogs_frames_and_pymavlink_encodes_them_back_to_its_bytes(
    vehicle: synth.SimVehicle,
) -> None:
    survey = synth.simulate_survey(RARITAN, vehicle, np.random.default_rng(2), duration_s=12.0)
    encoded = encode_streams(survey.streams)
    records = synth.blueos_records(encoded)
    assert [t for t, _ in records] == (encoded.time_us * 1000).tolist()
    assert [m.name for _, m in records] == encoded.name.tolist()
    # Shortest-digit float32 values still pack to the same bits, so the frames come back exactly.
    assert encode_records([(t // 1000, m) for t, m in records]) == encoded.data
