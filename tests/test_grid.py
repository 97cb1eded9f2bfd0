"""The grid stage's library: geometry, per-cell statistics, regions, and the artifact."""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from common import LAT0, LON0, in_box, in_notched_square, notched_square, samples_frame, site_samples
from hypothesis import given, settings
from hypothesis import strategies as st

from uwmarl_cli.errors import ConfigError, InputError, OptionError
from uwmarl_cli.grid import (
    GridOptions,
    GridSpec,
    aeqd_crs,
    bbox_region,
    cell_stats,
    cells_geojson,
    grid_samples,
    highest_variance_cell,
    read_region_geojson,
    utm_crs,
)


def metres_between(lat1: np.ndarray, lon1: np.ndarray, lat2: np.ndarray, lon2: np.ndarray) -> np.ndarray:
    """Geodesic distance on WGS 84 (pyproj's Geod), an oracle independent of the grid's projection."""
    from pyproj import Geod

    _, _, dist = Geod(ellps="WGS84").inv(lon1, lat1, lon2, lat2)
    return np.asarray(dist)


# --- geometry ---------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    lat=st.floats(-79.5, 83.5),
    lon=st.floats(-179.9, 179.9),
    dx=st.floats(-2000, 2000),
    dy=st.floats(-2000, 2000),
    aeqd=st.booleans(),
)
def test_latlon_to_metres_and_back_is_within_a_centimetre(
    lat: float, lon: float, dx: float, dy: float, aeqd: bool
) -> None:
    crs = aeqd_crs(lat, lon) if aeqd else utm_crs(lat, lon)
    spec = GridSpec(4, 4, 2.0, 2.0, crs, 0.0, 0.0)
    x, y = spec.to_xy(lat, lon)
    back_lat, back_lon = spec.to_latlon(x + dx, y + dy)
    again_x, again_y = spec.to_xy(back_lat, back_lon)
    assert math.hypot(float(again_x) - float(x) - dx, float(again_y) - float(y) - dy) < 0.01
    lat2, lon2 = spec.to_latlon(x, y)
    assert float(metres_between(np.array(lat), np.array(lon), lat2, lon2)) < 0.01


def test_projected_metres_match_geodesic_distance_near_the_site() -> None:
    spec = GridSpec(4, 4, 2.0, 2.0, utm_crs(LAT0, LON0), 0.0, 0.0)
    x, y = spec.to_xy([LAT0, LAT0 + 0.001], [LON0, LON0 + 0.001])
    planar = math.hypot(x[1] - x[0], y[1] - y[0])
    geodesic = float(
        metres_between(np.array(LAT0), np.array(LON0), np.array(LAT0 + 0.001), np.array(LON0 + 0.001))
    )
    # UTM's scale factor stays within 0.1 % of one near the zone's central meridian.
    assert planar == pytest.approx(geodesic, rel=1e-3)


def test_utm_zone_follows_the_standard_formula() -> None:
    assert utm_crs(40.7, -74.0) == "EPSG:32618"
    assert utm_crs(-33.9, 151.2) == "EPSG:32756"
    assert utm_crs(51.5, -0.1) == "EPSG:32630"
    assert utm_crs(10.0, 180.0) == "EPSG:32660"


def test_row_zero_is_north_and_column_zero_is_west() -> None:
    spec = GridSpec(3, 5, 2.0, 1.0, utm_crs(LAT0, LON0), 100.0, 50.0)
    row, col = spec.cell_of([100.5, 109.5, 100.5], [49.5, 49.5, 47.5])
    assert row.tolist() == [0, 0, 2]  # the third point is further south: a larger row
    assert col.tolist() == [0, 4, 0]  # the second point is further east: a larger column
    x, y = spec.cell_center_xy([0, 2], [0, 4])
    assert x.tolist() == [101.0, 109.0]
    assert y.tolist() == [49.5, 47.5]
    # North in latitude is north in rows.
    lat, lon = spec.cell_center_latlon([0, 2], [0, 0])
    assert lat[0] > lat[1]
    lat, lon = spec.cell_center_latlon([0, 0], [0, 4])
    assert lon[1] > lon[0]


@settings(max_examples=80, deadline=None)
@given(
    rows=st.integers(1, 7),
    cols=st.integers(1, 7),
    width=st.floats(0.1, 50.0),
    height=st.floats(0.1, 50.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_every_sample_in_the_lattice_lands_in_exactly_the_one_cell_that_holds_it(
    rows: int, cols: int, width: float, height: float, seed: int
) -> None:
    spec = GridSpec(rows, cols, width, height, "EPSG:32618", 500_000.0, 4_500_000.0)
    rng = np.random.default_rng(seed)
    # Points around and on the lattice, including its exact edges and corners.
    x = spec.west_m + rng.uniform(-0.2, 1.2, 400) * cols * width
    y = spec.north_m - rng.uniform(-0.2, 1.2, 400) * rows * height
    x[:4] = [spec.west_m, spec.east_m, spec.west_m, spec.east_m]
    y[:4] = [spec.north_m, spec.north_m, spec.south_m, spec.south_m]
    row, col = spec.cell_of(x, y)
    # Only points within a micrometre of an edge can go either way; keep the sample clear of them.
    near_edge = (np.minimum(abs(x - spec.west_m), abs(x - spec.east_m)) < 1e-6) | (
        np.minimum(abs(y - spec.north_m), abs(y - spec.south_m)) < 1e-6
    )
    near_edge[:4] = False
    x, y, row, col = x[~near_edge], y[~near_edge], row[~near_edge], col[~near_edge]
    inside = (x >= spec.west_m) & (x <= spec.east_m) & (y >= spec.south_m) & (y <= spec.north_m)
    inside[:4] = True  # the lattice's own corners belong to it
    assert np.array_equal(row >= 0, inside)
    assert np.array_equal(col >= 0, inside)
    r, c = row[inside], col[inside]
    slack = 1e-6
    assert (spec.west_m + c * width - slack <= x[inside]).all()
    assert (x[inside] <= spec.west_m + (c + 1) * width + slack).all()
    assert (spec.north_m - (r + 1) * height - slack <= y[inside]).all()
    assert (y[inside] <= spec.north_m - r * height + slack).all()


# --- statistics -------------------------------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    n_cells=st.integers(1, 12),
    n=st.integers(1, 400),
    ddof=st.integers(0, 2),
    offset=st.sampled_from([0.0, 28.0, 28.123456, 1.0e4]),
    spread=st.sampled_from([1e-4, 0.01, 1.0]),
    seed=st.integers(0, 2**32 - 1),
)
def test_cell_statistics_equal_a_direct_numpy_computation(
    n_cells: int, n: int, ddof: int, offset: float, spread: float, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    cell = rng.integers(-1, n_cells, n)  # -1: outside, ignored
    values = offset + rng.normal(0.0, spread, n)
    stats = cell_stats(cell, values, n_cells, ddof)
    for k in range(n_cells):
        v = values[cell == k]
        assert stats.count[k] == v.size
        if v.size == 0:
            assert np.isnan(stats.mean[k]) and np.isnan(stats.min[k]) and np.isnan(stats.max[k])
            continue
        assert stats.mean[k] == pytest.approx(v.mean(), rel=1e-14, abs=1e-14 * np.abs(v).max())
        assert stats.min[k] == v.min() and stats.max[k] == v.max()
        if v.size <= ddof:
            assert np.isnan(stats.var[k])
        else:
            expected = v.var(ddof=ddof)
            assert stats.var[k] == pytest.approx(expected, rel=1e-9, abs=1e-12 * spread**2)


def test_variance_of_28_degree_values_is_exact_where_a_sum_of_squares_is_not() -> None:
    rng = np.random.default_rng(3)
    values = 28.123456 + rng.normal(0.0, 1e-5, 100_000)
    cell = np.zeros(values.size, dtype=np.int64)
    expected = values.var(ddof=1)
    got = cell_stats(cell, values, 1, ddof=1).var[0]
    # What a one-pass bincount of sums and sums of squares would give: off by percent.
    naive = (np.bincount(cell, values**2)[0] - np.bincount(cell, values)[0] ** 2 / values.size) / (
        values.size - 1
    )
    assert got == pytest.approx(expected, rel=1e-8)
    assert abs(naive - expected) > 1e-2 * expected


# --- gridding samples ---------------------------------------------------------------------------


def test_default_grid_is_the_papers_four_by_four_over_the_samples_extent() -> None:
    samples = site_samples(2000, seed=1)
    result = grid_samples(samples, GridOptions())
    spec = result.spec
    assert (spec.rows, spec.cols) == (4, 4)
    assert spec.crs == "EPSG:32618"
    assert result.samples_inside == 2000
    assert result.maps[0].count.sum() == 2000
    x, y = spec.to_xy(samples["lat_deg"], samples["lon_deg"])
    assert spec.west_m == pytest.approx(x.min()) and spec.east_m == pytest.approx(x.max())
    assert spec.north_m == pytest.approx(y.max()) and spec.south_m == pytest.approx(y.min())


def test_unobserved_cells_are_masked_not_zero() -> None:
    # Many samples in the south-west corner, three in the north-east corner: below the minimum.
    rng = np.random.default_rng(2)
    lat = np.concatenate([LAT0 + rng.random(200) * 0.00002, LAT0 + 0.0001 - rng.random(3) * 0.00001])
    lon = np.concatenate([LON0 + rng.random(200) * 0.00002, LON0 + 0.0001 - rng.random(3) * 0.00001])
    values = 28.0 + rng.normal(0, 0.1, lat.size)
    maps = grid_samples(samples_frame(lat, lon, values), GridOptions(min_samples=5)).maps[0]
    assert maps.count[0, 3] == 3 and not maps.observed[0, 3]
    assert maps.count[3, 0] == 200 and maps.observed[3, 0]
    for field in ("mean", "var", "std", "min", "max", "reward_raw", "reward_expanded"):
        grid = getattr(maps, field)
        assert np.isnan(grid[~maps.observed]).all(), field
        assert np.isfinite(grid[maps.observed]).all(), field
    assert maps.count[1, 1] == 0


def test_rewards_are_the_variance_and_its_expansion() -> None:
    maps = grid_samples(site_samples(3000, seed=4), GridOptions(min_samples=2)).maps[0]
    observed = maps.observed
    assert np.array_equal(maps.reward_raw[observed], maps.var[observed])
    assert np.allclose(maps.reward_expanded[observed], 100.0 ** np.sqrt(maps.var[observed]))
    assert np.allclose(maps.std[observed] ** 2, maps.var[observed])


def test_ddof_selects_population_or_sample_variance() -> None:
    samples = site_samples(500, seed=5)
    sample_var = grid_samples(samples, GridOptions(ddof=1)).maps[0]
    population_var = grid_samples(samples, GridOptions(ddof=0)).maps[0]
    n = sample_var.count
    assert np.allclose(population_var.var, sample_var.var * (n - 1) / n)


def test_highest_variance_cell_is_where_the_variable_varies_most() -> None:
    rng = np.random.default_rng(6)
    samples = site_samples(4000, seed=6)
    spec = grid_samples(samples, GridOptions()).spec
    x, y = spec.to_xy(samples["lat_deg"], samples["lon_deg"])
    row, col = spec.cell_of(x, y)
    noisy = (row == 2) & (col == 1)
    samples.loc[noisy, "temperature_c"] += rng.normal(0, 1.0, int(noisy.sum()))
    assert highest_variance_cell(grid_samples(samples, GridOptions()).maps[0]) == (2, 1)


def test_samples_outside_the_bbox_are_counted_and_dropped() -> None:
    samples = site_samples(1000, seed=7)
    bbox = (LAT0, LON0, LAT0 + 0.00005, LON0 + 0.00005)
    result = grid_samples(samples, GridOptions(bbox=bbox), bbox_region(bbox))
    assert result.samples_inside == int(in_box(samples, bbox).sum()) > 0
    assert result.samples_inside + result.samples_outside_region == 1000
    assert result.maps[0].count.sum() == result.samples_inside


def test_cells_reaching_past_the_bbox_do_not_take_the_samples_beyond_it() -> None:
    # A 4.4 m x 3.4 m box cut into 3 m cells: the 2 x 2 lattice covers 6 m x 6 m.
    samples = site_samples(3000, seed=15)
    south, west = LAT0 + 0.00002, LON0 + 0.00002
    bbox = (south, west, south + 3.4 / 111_030, west + 4.4 / 84_420)
    result = grid_samples(samples, GridOptions(bbox=bbox, cell_size_m=3.0), bbox_region(bbox))
    spec = result.spec
    assert (spec.rows, spec.cols) == (2, 2) and spec.cell_width_m == 3.0
    inside = in_box(samples, bbox)
    x, y = spec.to_xy(samples["lat_deg"], samples["lon_deg"])
    in_lattice = spec.cell_index(x, y) >= 0
    assert (in_lattice & ~inside).sum() > 100  # the lattice does reach past the box
    assert result.samples_inside == int(inside.sum())
    assert result.samples_outside_region == 3000 - int(inside.sum())
    assert result.maps[0].count.sum() == int(inside.sum())


def star_ring(rng: np.random.Generator, vertices: int, radius_m: float) -> list[list[float]]:
    """A random star-shaped (simple) ring of (lon, lat) around the site, closed."""
    angles = np.sort(rng.uniform(0.0, 2 * np.pi, vertices))
    radii = radius_m * rng.uniform(0.2, 1.0, vertices)
    lat = LAT0 + 0.00005 + radii * np.sin(angles) / 111_030
    lon = LON0 + 0.00005 + radii * np.cos(angles) / 84_420
    ring = np.column_stack([lon, lat]).tolist()
    return [*ring, ring[0]]


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    polygon=st.booleans(),
    cell_size_m=st.one_of(st.none(), st.floats(0.7, 6.0)),
    shape=st.integers(1, 6),
)
def test_inside_counts_exactly_the_samples_the_region_contains(
    tmp_path_factory: pytest.TempPathFactory, seed: int, polygon: bool, cell_size_m: float | None, shape: int
) -> None:
    from matplotlib.path import Path as MplPath

    rng = np.random.default_rng(seed)
    samples = site_samples(1500, seed=seed % 1000)
    lat, lon = samples["lat_deg"].to_numpy(), samples["lon_deg"].to_numpy()
    size = {"cell_size_m": cell_size_m} if cell_size_m is not None else {"rows": shape, "cols": shape + 1}
    if polygon:
        ring = star_ring(rng, int(rng.integers(3, 12)), radius_m=float(rng.uniform(3.0, 6.0)))
        path = write_geojson(tmp_path_factory.mktemp("region"), {"type": "Polygon", "coordinates": [ring]})
        region = read_region_geojson(path)
        # matplotlib's point-in-path test, independent of the grid's own.
        contained = MplPath(np.array(ring)).contains_points(np.column_stack([lon, lat]))
    else:
        corners = LAT0 + rng.uniform(0, 0.0001, 2), LON0 + rng.uniform(0, 0.0001, 2)
        bbox = (float(corners[0][0]), float(corners[1][0]), float(corners[0][1]), float(corners[1][1]))
        region = bbox_region(bbox)
        contained = in_box(samples, (min(bbox[0], bbox[2]), min(bbox[1], bbox[3]),
                                     max(bbox[0], bbox[2]), max(bbox[1], bbox[3])))  # fmt: skip
    if not contained.any():
        return
    try:
        result = grid_samples(samples, GridOptions(**size), region)  # type: ignore[arg-type]
    except ConfigError as exc:
        assert "smaller than one" in str(exc) or "more than" in str(exc)
        return
    assert result.samples_inside == int(contained.sum())
    assert result.samples_outside_region == int((~contained).sum())
    assert int(result.maps[0].count.sum()) == result.samples_inside
    # Every sample that counts lies in a cell of the region.
    spec = result.spec
    row, col = spec.cell_of(*spec.to_xy(lat[contained], lon[contained]))
    assert (row >= 0).all() and result.in_region[row, col].all()


def test_cell_size_sets_square_cells_that_cover_the_region() -> None:
    samples = site_samples(1000, seed=8)  # about 8.4 m x 11.1 m
    spec = grid_samples(samples, GridOptions(cell_size_m=2.0)).spec
    assert spec.cell_width_m == spec.cell_height_m == 2.0
    assert (spec.rows, spec.cols) == (6, 5)


def test_depth_layers_split_samples_by_depth_half_open() -> None:
    rng = np.random.default_rng(9)
    n = 900
    lat = LAT0 + rng.random(n) * 0.0001
    lon = LON0 + rng.random(n) * 0.0001
    depth = np.repeat([0.5, 1.0, 7.5], n // 3)
    depth[0] = np.nan
    depth[1] = -0.2  # above the first bound
    result = grid_samples(
        samples_frame(lat, lon, 28.0 + rng.random(n), depth), GridOptions(depth_layers=(0.0, 1.0, 2.0))
    )
    assert [m.layer for m in result.maps] == [(0.0, 1.0), (1.0, 2.0), (2.0, math.inf)]
    assert [int(m.count.sum()) for m in result.maps] == [298, 300, 300]
    assert result.samples_no_layer == 2


def test_samples_without_value_or_position_are_counted_not_gridded() -> None:
    samples = site_samples(300, seed=10)
    samples.loc[:9, "temperature_c"] = np.nan
    samples.loc[10:14, "lat_deg"] = np.nan
    result = grid_samples(samples, GridOptions())
    assert result.samples_no_value == 10
    assert result.samples_no_position == 5
    assert result.samples_inside == 285


@pytest.mark.parametrize(
    ("options", "message"),
    [
        (GridOptions(cell_size_m=50.0), "smaller than one 50 m cell"),
        (GridOptions(variable="salinity_psu"), "no column 'salinity_psu'"),
    ],
)
def test_unusable_options_raise_config_errors(options: GridOptions, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        grid_samples(site_samples(100, seed=11), options)


def test_samples_all_at_one_point_are_an_empty_region() -> None:
    samples = samples_frame(np.full(10, LAT0), np.full(10, LON0), np.full(10, 28.0))
    with pytest.raises(ConfigError, match="empty region"):
        grid_samples(samples, GridOptions())


def test_a_region_away_from_every_sample_is_an_error() -> None:
    bbox = (LAT0 + 1.0, LON0, LAT0 + 1.001, LON0 + 0.001)
    with pytest.raises(ConfigError, match="no samples inside the region"):
        grid_samples(site_samples(100, seed=12), GridOptions(bbox=bbox), bbox_region(bbox))


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"rows": 0}, r"^rows = 0: must be at least 1$"),
        ({"cell_size_m": 2.0, "rows": 3}, r"^cell_size_m = 2\.0: cannot be combined with rows/cols$"),
        ({"cell_size_m": -1.0}, r"^cell_size_m = -1\.0: must be a positive number"),
        ({"projection": "mercator"}, r"^projection = 'mercator': expected one of utm, aeqd$"),
        ({"ddof": 1, "min_samples": 1}, r"^min_samples = 1: must exceed ddof 1 so every observed cell"),
        ({"depth_layers": (0.0, 2.0, 1.0)}, r"^depth_layers = 0,2,1: bounds must be finite and increasing$"),
        (
            {"bbox": (1.0, 2.0, 3.0, 4.0), "region_file": "r.geojson"},
            r"^bbox = 1,2,3,4: give one region: a box or a region file, not both$",
        ),
    ],
)
def test_invalid_options_are_refused_naming_the_field(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(OptionError, match=message):
        GridOptions(**kwargs)  # type: ignore[arg-type]


def test_bbox_with_equal_corners_is_an_empty_region() -> None:
    with pytest.raises(OptionError, match=r"^bbox = 40\.7,-74,40\.7,-73\.999: empty region"):
        bbox_region((LAT0, LON0, LAT0, LON0 + 0.001))


# --- polygon regions and GeoJSON ----------------------------------------------------------------


def write_geojson(tmp_path: Path, doc: object) -> Path:
    path = tmp_path / "region.geojson"
    path.write_text(json.dumps(doc))
    return path


def test_cells_wholly_outside_the_polygon_are_excluded_and_its_outside_samples_dropped(
    tmp_path: Path,
) -> None:
    # A 4 x 4 grid over a square whose notch covers 3/8 of each side: the notch's edges run
    # through the middle of row 1 and column 2, so only cell (0, 3) lies wholly in the notch.
    span, notch = 0.0001, 0.0000375
    doc = {
        "type": "FeatureCollection",
        "features": [
            {
                "type": "Feature",
                "properties": {},
                "geometry": {"type": "Polygon", "coordinates": [notched_square(span, notch)]},
            }
        ],
    }
    region = read_region_geojson(write_geojson(tmp_path, doc))
    samples = site_samples(3000, seed=13)
    result = grid_samples(samples, GridOptions(), region)
    expected = np.ones((4, 4), dtype=bool)
    expected[0, 3] = False
    assert np.array_equal(result.in_region, expected)
    maps = result.maps[0]
    assert not maps.observed[0, 3] and maps.count[0, 3] == 0
    # Cells the notch cuts keep only their samples inside the polygon.
    inside = in_notched_square(samples, span, notch)
    assert result.samples_inside == int(inside.sum())
    assert result.samples_outside_region == 3000 - int(inside.sum()) > 0
    spec = result.spec
    row, col = spec.cell_of(*spec.to_xy(samples["lat_deg"][inside], samples["lon_deg"][inside]))
    assert np.array_equal(maps.count, np.bincount(row * 4 + col, minlength=16).reshape(4, 4))


def test_a_cell_the_polygon_only_grazes_is_in_the_region(tmp_path: Path) -> None:
    # In units of the square's side, the polygon is x + y <= 1.1 (x east, y north of the
    # south-west corner): cells whose every corner has x + y > 1.1 lie wholly outside it; the
    # diagonal x + y = 1.1 cuts the corner off three cells whose centre (x + y = 1.25) is outside.
    s = 0.0001
    unit = [[0, 0], [1, 0], [1, 0.1], [0.1, 1], [0, 1], [0, 0]]
    ring = [[LON0 + s * x, LAT0 + s * y] for x, y in unit]
    region = read_region_geojson(write_geojson(tmp_path, {"type": "Polygon", "coordinates": [ring]}))
    result = grid_samples(site_samples(3000, seed=16), GridOptions(), region)
    expected = np.ones((4, 4), dtype=bool)
    expected[0, 2] = expected[0, 3] = expected[1, 3] = False
    assert np.array_equal(result.in_region, expected)
    grazed = ([0, 1, 2], [1, 2, 3])
    assert not region.contains(*result.spec.cell_center_latlon(*grazed)).any()
    assert (result.maps[0].count[grazed] > 0).all()


def test_multipolygon_and_holes_are_honoured(tmp_path: Path) -> None:
    s = 0.0001
    outer = [[LON0, LAT0], [LON0 + s, LAT0], [LON0 + s, LAT0 + s], [LON0, LAT0 + s], [LON0, LAT0]]
    hole = [
        [LON0 + s / 4, LAT0 + s / 4],
        [LON0 + s / 4, LAT0 + 3 * s / 4],
        [LON0 + 3 * s / 4, LAT0 + 3 * s / 4],
        [LON0 + 3 * s / 4, LAT0 + s / 4],
        [LON0 + s / 4, LAT0 + s / 4],
    ]
    far = [[c[0] + 0.01, c[1]] for c in outer]
    region = read_region_geojson(
        write_geojson(tmp_path, {"type": "MultiPolygon", "coordinates": [[outer, hole], [far]]})
    )
    inside = region.contains(
        np.array([LAT0 + s / 2, LAT0 + s / 8, LAT0 + s / 2, LAT0 + s / 2]),
        np.array([LON0 + s / 2, LON0 + s / 8, LON0 + 0.01 + s / 2, LON0 + 0.005]),
    )
    assert inside.tolist() == [False, True, True, False]


@pytest.mark.parametrize(
    ("doc", "message"),
    [
        ({"type": "Point", "coordinates": [LON0, LAT0]}, "geometry type 'Point'"),
        (
            {"type": "Polygon", "coordinates": [[[LON0, LAT0], [LON0 + 1, LAT0], [LON0, LAT0 + 1]]]},
            "at least 4",
        ),
        (
            {
                "type": "Polygon",
                "coordinates": [[[LON0, LAT0], [LON0 + 1, LAT0], [LON0, LAT0 + 1], [LON0, LAT0 + 2]]],
            },
            "not closed",
        ),
        (
            {"type": "Polygon", "coordinates": [[[200, LAT0], [201, LAT0], [200, LAT0 + 1], [200, LAT0]]]},
            "outside lon",
        ),
        ({"type": "FeatureCollection", "features": []}, "has 0 features"),
        ([1, 2], "top level is not an object"),
        (
            {"type": "Polygon", "coordinates": [[[LON0, LAT0], [LON0, LAT0], [LON0, LAT0], [LON0, LAT0]]]},
            "empty region",
        ),
    ],
)
def test_invalid_geojson_is_refused_naming_the_file(tmp_path: Path, doc: object, message: str) -> None:
    path = write_geojson(tmp_path, doc)
    with pytest.raises(InputError, match=message) as info:
        read_region_geojson(path)
    assert str(path) in str(info.value)


def test_geojson_that_is_not_json_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "broken.geojson"
    path.write_text('{"type": "Polygon", ')
    with pytest.raises(InputError, match="invalid GeoJSON: not readable JSON"):
        read_region_geojson(path)


def shoelace(ring: list[list[float]]) -> float:
    return sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in itertools.pairwise(ring)) / 2


def test_cells_geojson_is_rfc7946_lon_lat_closed_counter_clockwise() -> None:
    result = grid_samples(site_samples(2000, seed=14), GridOptions(rows=3, cols=5))
    doc = cells_geojson(result)
    assert doc["type"] == "FeatureCollection" and len(doc["features"]) == 15
    spec = result.spec
    for feature in doc["features"]:
        ring = feature["geometry"]["coordinates"][0]
        assert len(ring) == 5 and ring[0] == ring[-1]
        assert shoelace(ring) > 0  # counter-clockwise exterior
        lons, lats = zip(*ring, strict=True)
        assert all(abs(lon - LON0) < 0.001 for lon in lons) and all(abs(lat - LAT0) < 0.001 for lat in lats)
        props = feature["properties"]
        lat, lon = spec.cell_center_latlon(props["row"], props["col"])
        assert min(lats) < lat < max(lats) and min(lons) < lon < max(lons)
        assert props["count"] == result.maps[0].count[props["row"], props["col"]]
    # Row 0 is the northern edge in the file too.
    north = next(f for f in doc["features"] if f["properties"]["row"] == 0)
    south = next(f for f in doc["features"] if f["properties"]["row"] == 2)
    assert (
        min(p[1] for p in north["geometry"]["coordinates"][0])
        > max(p[1] for p in south["geometry"]["coordinates"][0]) - 1e-9
    )


def test_long_arrays_project_in_threads_to_the_same_bits() -> None:
    from pyproj import Transformer

    from uwmarl_cli.grid.spec import _THREADED_MIN_POINTS, project

    n = 3 * _THREADED_MIN_POINTS + 17
    rng = np.random.default_rng(5)
    lat = 40.52 + rng.random(n) * 1e-3
    lon = -74.53 + rng.random(n) * 1e-3
    x, y = project("EPSG:32618", lat, lon)
    ex, ey = Transformer.from_crs("EPSG:4326", "EPSG:32618", always_xy=True).transform(lon, lat)
    assert np.array_equal(x, ex) and np.array_equal(y, ey)
