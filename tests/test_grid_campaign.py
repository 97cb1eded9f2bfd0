"""`uwmarl grid` on real ingested logs: the bundled synthetic campaign and a real ArduSub tlog."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from uwmarl_cli.cli import app
from uwmarl_cli.grid import highest_variance_cell, load_grid
from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR


def ingest(cli: CliRunner, logs: Path, out: Path) -> None:
    result = cli.invoke(app, ["ingest", str(logs), "-o", str(out)])
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize("site", ["raritan", "carnegie"])
def test_sample_campaign_variance_peaks_where_the_generator_put_the_patches(
    cli: CliRunner, tmp_path: Path, site: str
) -> None:
    truth = json.loads((SAMPLE_CAMPAIGN_DIR / "truth.json").read_text())["sites"][site]
    corners = truth["region"]["corners_lat_lon_deg"]
    campaign = tmp_path / site
    ingest(cli, SAMPLE_CAMPAIGN_DIR / site, campaign)
    bbox = ",".join(str(v) for v in (*corners["sw"], *corners["ne"]))
    result = cli.invoke(app, ["grid", str(campaign), "--bbox", bbox])
    assert result.exit_code == 0, result.output
    maps = load_grid(campaign)
    assert (maps.spec.rows, maps.spec.cols) == (
        truth["region"]["grid"]["rows"],
        truth["region"]["grid"]["cols"],
    )
    assert maps.spec.cell_width_m == pytest.approx(truth["region"]["grid"]["cell_size_m"], abs=0.05)
    assert maps.observed.all()
    patches = {(p["row"], p["col"]) for p in truth["temperature_field"]["patches"]}
    assert highest_variance_cell(maps) in patches
    in_patch = np.zeros(maps.var.shape, dtype=bool)
    for r, c in patches:
        in_patch[r, c] = True
    # Every patch cell is more variable than every other cell, by a clear margin.
    assert maps.var[in_patch].min() > 3 * maps.var[~in_patch].max()


def test_real_ardusub_tlog_grids_end_to_end(cli: CliRunner, tmp_path: Path, real_logs: Path) -> None:
    campaign = tmp_path / "real"
    ingest(cli, real_logs / "ardusub-small.tlog", campaign)
    ingested = json.loads((campaign / "ingest.json").read_text())["samples"]
    result = cli.invoke(app, ["grid", str(campaign), "--min-samples", "3"])
    assert result.exit_code == 0, result.output
    doc = json.loads((campaign / "grid" / "grid.json").read_text())
    assert doc["spec"]["crs"] == "EPSG:32610"  # the log was recorded near 124.6 W: UTM zone 10 north
    assert doc["samples"]["inside"] == doc["samples"]["total"] == ingested > 0
    maps = load_grid(campaign)
    assert maps.observed.any()
    assert int(maps.count.sum()) == doc["samples"]["inside"]
