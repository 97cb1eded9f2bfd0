"""Phase 1 on a real ArduSub tlog: ingest, grid, then train from the vehicle's last position."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from typer.testing import CliRunner

from uwmarl_cli.cli import app
from uwmarl_cli.grid import load_grid


def test_real_ardusub_log_trains_from_its_last_position(
    cli: CliRunner, tmp_path: Path, real_logs: Path
) -> None:
    campaign = tmp_path / "campaign"
    for args in (
        ["ingest", str(real_logs / "ardusub-small.tlog"), "-o", str(campaign)],
        ["grid", str(campaign)],
    ):
        result = cli.invoke(app, args)
        assert result.exit_code == 0, result.output
    result = cli.invoke(app, ["train", str(campaign), "--agents", "2", "--steps", "400", "--start", "logs"])
    assert result.exit_code == 0, result.output
    maps = load_grid(campaign)
    cells = pd.read_parquet(campaign / "train" / "cells.parquet")
    observed = cells["observed"].to_numpy()
    assert not observed.all(), "this log covers only part of its grid"
    # Unobserved cells keep a missing reward in the table, while every Q-value stays finite.
    assert cells.loc[~observed, "reward"].isna().all()
    assert np.isfinite(np.load(campaign / "train" / "q_table.npy")).all()
    samples = pd.read_parquet(campaign / "samples.parquet").sort_values("time_ns")
    last = samples.iloc[-1]
    row, col = maps.spec.cell_of(*maps.spec.to_xy(np.array([last["lat_deg"]]), np.array([last["lon_deg"]])))
    doc = json.loads((campaign / "train" / "convergence.json").read_text())
    assert doc["start_cells"] == [[int(row[0]), int(col[0])]] * 2  # one vehicle: both agents start there
