"""`uwmarl grid` end to end: a campaign folder in, `CAMPAIGN/grid/` out, errors as one line."""

from __future__ import annotations

import json
import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from common import LAT0, LON0, in_box, in_notched_square, notched_square, sealed_manifest, site_samples
from typer.testing import CliRunner

from uwmarl_cli.cli import app
from uwmarl_cli.errors import ArtifactError, ConfigError, OptionError
from uwmarl_cli.grid import GridOptions, grid_campaign, grid_samples, load_grid

OUTPUTS = {
    "cells.parquet",
    "grid.json",
    "cells.geojson",
    "manifest.json",
    "mean.png",
    "var.png",
    "reward_expanded.png",
    "count.png",
}


@pytest.fixture
def campaign(tmp_path: Path) -> Path:
    """A campaign folder holding a small samples table."""
    folder = tmp_path / "campaign"
    folder.mkdir()
    site_samples(3000, seed=21).to_parquet(folder / "samples.parquet")
    return folder


@pytest.fixture(scope="module")
def gridded_once(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """The small campaign gridded by `uwmarl grid` with the default options, once for the module
    (tests only read it); returns the campaign and what the command printed."""
    folder = tmp_path_factory.mktemp("gridded") / "campaign"
    folder.mkdir()
    site_samples(3000, seed=21).to_parquet(folder / "samples.parquet")
    result = CliRunner().invoke(app, ["grid", str(folder)])
    assert result.exit_code == 0, result.output
    return folder, result.stdout


@pytest.fixture
def gridded(gridded_once: tuple[Path, str], tmp_path: Path) -> Path:
    """A copy of the gridded campaign, to damage."""
    return Path(shutil.copytree(gridded_once[0], tmp_path / "campaign"))


def test_grid_writes_tables_geojson_heatmaps_and_a_manifest(gridded_once: tuple[Path, str]) -> None:
    campaign, stdout = gridded_once
    assert "grid: 4 x 4 cells" in stdout and "CRS EPSG:32618" in stdout
    assert "3000 inside, 0 outside the region" in stdout
    assert "16/16 cells observed; highest variance" in stdout
    grid = campaign / "grid"
    assert {p.name for p in grid.iterdir()} == OUTPUTS
    doc = json.loads((grid / "grid.json").read_text())
    assert doc["spec"]["rows"] == 4 and doc["ddof"] == 1 and doc["min_samples"] == 5
    assert doc["manifest"]["inputs"][0]["path"] == "samples.parquet"
    cells = pd.read_parquet(grid / "cells.parquet")
    assert len(cells) == 16 and int(cells["count"].sum()) == 3000
    for png in ("mean.png", "var.png", "reward_expanded.png", "count.png"):
        assert (grid / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_rerunning_gives_the_same_bytes(cli: CliRunner, campaign: Path) -> None:
    assert cli.invoke(app, ["grid", str(campaign), "--rows", "3", "--cols", "2"]).exit_code == 0
    first = {p.name: p.read_bytes() for p in (campaign / "grid").iterdir()}
    assert cli.invoke(app, ["grid", str(campaign), "--rows", "3", "--cols", "2"]).exit_code == 0
    assert {p.name: p.read_bytes() for p in (campaign / "grid").iterdir()} == first


def test_load_grid_reads_back_what_was_computed(cli: CliRunner, campaign: Path) -> None:
    assert (
        cli.invoke(app, ["grid", str(campaign), "--depth-layers", "0,2", "--min-samples", "3"]).exit_code == 0
    )
    samples = pd.read_parquet(campaign / "samples.parquet")
    expected = grid_samples(samples, GridOptions(depth_layers=(0.0, 2.0), min_samples=3)).maps[0]
    loaded = load_grid(campaign, layer=0)
    assert loaded.spec == expected.spec
    assert loaded.layer == (0.0, 2.0) and loaded.ddof == 1 and loaded.min_samples == 3
    for field in ("count", "mean", "var", "std", "min", "max", "observed", "reward_raw", "reward_expanded"):
        assert np.array_equal(
            getattr(loaded, field),
            getattr(expected, field),
            equal_nan=field != "observed" and field != "count",
        ), field
    assert load_grid(campaign, layer=1).count.sum() == 0  # every sample is 1 m deep
    with pytest.raises(ArtifactError, match="no layer 2"):
        load_grid(campaign, layer=2)


def test_load_grid_without_a_grid_is_an_artifact_error(tmp_path: Path) -> None:
    with pytest.raises(ArtifactError, match="run the stage that writes it first"):
        load_grid(tmp_path)


def test_region_polygon_excludes_cells_and_records_the_file(
    cli: CliRunner, campaign: Path, tmp_path: Path
) -> None:
    span, notch = 0.0001, 0.0000375
    region = tmp_path / "notched.geojson"
    region.write_text(json.dumps({"type": "Polygon", "coordinates": [notched_square(span, notch)]}))
    result = cli.invoke(app, ["grid", str(campaign), "--region", str(region), "--projection", "aeqd"])
    assert result.exit_code == 0, result.output
    assert "+proj=aeqd" in result.stdout
    inside = int(in_notched_square(pd.read_parquet(campaign / "samples.parquet"), span, notch).sum())
    assert f"samples: {inside} inside, {3000 - inside} outside the region" in result.stdout
    assert "15/15 cells observed" in result.stdout
    doc = json.loads((campaign / "grid" / "grid.json").read_text())
    assert doc["excluded_cells"] == [[0, 3]]
    assert doc["manifest"]["parameters"]["region_file"] == "notched.geojson"
    assert doc["samples"]["inside"] == inside
    assert len(json.loads((campaign / "grid" / "cells.geojson").read_text())["features"]) == 15


def test_a_bbox_smaller_than_its_cells_counts_only_the_samples_in_the_box(
    cli: CliRunner, campaign: Path
) -> None:
    south, west = LAT0 + 0.00002, LON0 + 0.00002
    bbox = (south, west, south + 3.4 / 111_030, west + 4.4 / 84_420)  # 4.4 m x 3.4 m
    result = cli.invoke(
        app, ["grid", str(campaign), "--bbox", ",".join(map(str, bbox)), "--cell-size-m", "3"]
    )
    assert result.exit_code == 0, result.output
    assert "grid: 2 x 2 cells of 3.00 m x 3.00 m" in result.stdout
    inside = int(in_box(pd.read_parquet(campaign / "samples.parquet"), bbox).sum())
    assert f"samples: {inside} inside, {3000 - inside} outside the region" in result.stdout


def bad_region(tmp_path: Path) -> str:
    path = tmp_path / "bad.geojson"
    path.write_text(json.dumps({"type": "LineString", "coordinates": [[0, 0], [1, 1]]}))
    return str(path)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--bbox", f"{LAT0},{LON0},{LAT0},{LON0 + 0.001}"], "empty region"),
        (["--bbox", f"{LAT0 + 1},{LON0},{LAT0 + 1.001},{LON0 + 0.001}"], "no samples inside the region"),
        (["--bbox", "1,2,3"], "expected four numbers"),
        (["--cell-size-m", "100"], "error: --cell-size-m 100: the samples' extent ("),
        (["--cell-size-m", "100"], "smaller than one 100 m cell; choose smaller cells"),
        (["--rows", "0"], "error: --rows 0: must be at least 1\n"),
        (
            ["--cell-size-m", "2", "--cols", "3"],
            "error: --cell-size-m 2.0: cannot be combined with rows/cols\n",
        ),
        (["--bbox", "91,0,92,1"], "error: --bbox 91,0,92,1: latitude 91 is outside [-90, 90]\n"),
        (["--bbox", "1,2,3,4", "--region", "r.geojson"], "error: --bbox 1,2,3,4: give one region"),
        (["--projection", "mercator"], "error: --projection 'mercator': expected one of utm, aeqd\n"),
        (["--ddof", "2", "--min-samples", "2"], "error: --min-samples 2: must exceed ddof 2 so every"),
        (["--variable", "turbidity_ntu"], "no variable column 'turbidity_ntu'; it has temperature_c"),
        (["--depth-layers", "0,x"], "--depth-layers '0,x': expected comma-separated numbers"),
        (["--region", "BAD"], "geometry type 'LineString'"),
        (
            ["--variable", "lat_deg"],
            "--variable lat_deg: a column the samples are placed by, not a measured variable",
        ),
        (["--variable", "time_ns"], "--variable time_ns: a column the samples are placed by"),
        (
            ["--rows", "100000"],
            "a 100000 x 4 grid is 400,000 cells: drawing its maps would take about 53 minutes; choose fewer or "
            "larger cells, or give --allow-large (at most 50,000 without it)",
        ),
        (
            ["--rows", "300", "--cols", "100", "--depth-layers", "0,1"],
            "a 300 x 100 grid x 2 layers is 60,000 cells",
        ),
    ],
)
def test_errors_are_one_line_exit_1_and_write_nothing(
    cli: CliRunner, campaign: Path, tmp_path: Path, args: list[str], message: str
) -> None:
    args = [bad_region(tmp_path) if a == "BAD" else a for a in args]
    result = cli.invoke(app, ["grid", str(campaign), *args])
    assert result.exit_code == 1
    assert result.stderr.startswith("error: ") and message in result.stderr
    assert result.stderr.count("\n") == 1
    assert not (campaign / "grid").exists()


def test_a_library_caller_is_told_the_fields_not_the_flags(campaign: Path) -> None:
    with pytest.raises(OptionError, match=r"^variable = lat_deg: a column the samples are placed by"):
        grid_campaign(campaign, GridOptions(variable="lat_deg"))
    with pytest.raises(ConfigError, match=r"larger cells, or give `allow_large` \(at most 50,000 without it\)$"):
        grid_campaign(campaign, GridOptions(rows=100000))
    assert not (campaign / "grid").exists()


def test_a_campaign_without_samples_is_an_error(cli: CliRunner, tmp_path: Path) -> None:
    result = cli.invoke(app, ["grid", str(tmp_path)])
    assert result.exit_code == 1
    assert "samples.parquet: no samples table; run `uwmarl ingest` first" in result.stderr
    assert not (tmp_path / "grid").exists()


def edit_json(path: Path, change: Callable[[Any], Any]) -> None:
    """Rewrite a JSON file through `change` (which edits in place or returns a replacement)."""
    doc = json.loads(path.read_text())
    replaced = change(doc)
    path.write_text(json.dumps(doc if replaced is None else replaced))


def spec_key(key: str, value: object) -> Callable[[Any], None]:
    return lambda doc: doc["spec"].__setitem__(key, value)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (spec_key("rows", "4"), 'spec.rows is "4"; expected a whole number of at least 1'),
        (spec_key("cols", 0), "spec.cols is 0; expected a whole number of at least 1"),
        (spec_key("cell_width_m", -2.0), "spec.cell_width_m is -2.0; expected a positive number of metres"),
        (
            spec_key("crs", "EPSG:4326"),
            'spec.crs is "EPSG:4326"; expected a projected CRS in metres (it is not',
        ),
        (spec_key("crs", "EPSG:2263"), "expected a projected CRS in metres (its axes are in US survey foot)"),
        (
            spec_key("crs", "no such crs"),
            'spec.crs is "no such crs"; expected a projected CRS in metres (pyproj',
        ),
        (lambda doc: doc.__delitem__("variable"), "variable is missing; expected a string"),
        (lambda doc: doc.__setitem__("spec", None), "spec is null; expected an object"),
        (lambda doc: doc.__setitem__("layers", 3), "layers is 3; expected a list;"),
        (lambda doc: doc.__setitem__("layers", []), "layers is []; expected a non-empty list"),
        (lambda doc: doc.__setitem__("layers", [[1.0]]), "layers[0] is [1.0]; expected a list of 2 values"),
        (lambda doc: doc.__setitem__("ddof", True), "ddof is true; expected a whole number;"),
        (lambda doc: doc.__setitem__("ddof", -1), "ddof is -1; expected a whole number of at least 0"),
        (lambda doc: doc.__setitem__("min_samples", 0), "min_samples is 0; expected a whole number of at least 1"),
        (lambda doc: [doc], "the top level is [{"),
    ],
)
def test_a_hand_edited_grid_json_is_one_error_line_naming_the_file_and_key(
    cli: CliRunner, gridded: Path, change: Callable[[Any], Any], message: str
) -> None:
    grid_json = gridded / "grid" / "grid.json"
    edit_json(grid_json, change)
    with pytest.raises(ArtifactError, match=re.escape(message)) as info:
        load_grid(gridded)
    assert str(info.value).startswith(f"{grid_json}: ")
    # Through a command that reads the grid: one line, exit 1.
    result = cli.invoke(app, ["train", str(gridded), "--steps", "10"])
    assert result.exit_code == 1
    assert result.stderr.startswith(f"error: {grid_json}: ") and message in result.stderr
    assert result.stderr.count("\n") == 1


@pytest.mark.parametrize(
    ("damage", "message"),
    [
        ("grid.json", "grid.json: unreadable (Expecting value"),
        ("cells.parquet", "cells.parquet: unreadable ("),
    ],
)
def test_damaged_grid_files_are_artifact_errors(gridded: Path, damage: str, message: str) -> None:
    (gridded / "grid" / damage).write_bytes(b"\x00garbage")
    with pytest.raises(ArtifactError, match=re.escape(message)):
        load_grid(gridded)


def test_a_cells_table_missing_a_cell_is_an_artifact_error(gridded: Path) -> None:
    grid = gridded / "grid"
    cells = pd.read_parquet(grid / "cells.parquet")
    cells.iloc[1:].to_parquet(grid / "cells.parquet")
    with pytest.raises(
        ArtifactError, match=r"cells.parquet: layer 0 has 15 cells, not each of the 4 x 4 cells"
    ):
        load_grid(gridded)
    cells.drop(columns=["var"]).to_parquet(grid / "cells.parquet")
    with pytest.raises(ArtifactError, match=r"cells.parquet: no column\(s\) var; rerun `uwmarl grid`"):
        load_grid(gridded)


def test_the_grid_records_exactly_the_manifest_a_run_expects(campaign: Path, tmp_path: Path) -> None:
    from uwmarl_cli import manifest
    from uwmarl_cli.grid import expected_manifest

    region = tmp_path / "notched.geojson"
    region.write_text(json.dumps({"type": "Polygon", "coordinates": [notched_square(0.0001, 0.00004)]}))
    options = GridOptions(region_file=str(region), min_samples=3)
    grid_campaign(campaign, options)
    assert sealed_manifest(campaign / "grid") == expected_manifest(campaign, options).as_read()
    region.write_text(json.dumps({"type": "Polygon", "coordinates": [notched_square(0.0001, 0.00005)]}))
    # The region's bytes changed.
    assert manifest.read(campaign / "grid").unsealed() != expected_manifest(campaign, options).as_read()
