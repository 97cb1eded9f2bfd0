"""What cell size the samples' positions support: the fleet's accuracies, else the position sources'."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest

from uwmarl_cli.accuracy import Resolution, resolution
from uwmarl_cli.ingest import read_samples


def _samples(rows: list[tuple[str, str]]) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "vehicle": [v for v, _ in rows],
            "position_source": [s for _, s in rows],
            "lat_deg": [40.0] * len(rows),
            "lon_deg": [-74.0] * len(rows),
        }
    )


def test_the_worst_position_source_sets_the_cell_size() -> None:
    res = resolution(_samples([("sys1@a", "local_ned+origin"), ("sys2@b", "global_position_int")]))
    assert res == Resolution(2.5, "position source global_position_int", 5.0)
    dvl = resolution(_samples([("sys1@a", "local_ned+origin")]))
    assert (dvl.accuracy_m, dvl.supported_cell_m) == (1.0, 2.0)


def test_the_fleets_accuracy_replaces_the_sources_default() -> None:
    samples = _samples([("sys1@a", "global_position_int"), ("sys2@b", "local_ned+origin")])
    res = resolution(samples, {"sys1@a": 0.1})
    assert (res.accuracy_m, res.limited_by) == (1.0, "position source local_ned+origin")
    assert resolution(samples, {"sys1@a": 0.1, "sys2@b": 0.25}) == Resolution(0.25, "vehicle sys2", 0.5)


def test_cells_finer_than_supported_get_a_warning_saying_what_size_is_needed() -> None:
    res = Resolution.of(1.0, "vehicle sys2")
    assert res.warning(2.0, 2.5) is None
    assert res.warning(0.16, 0.40) == (
        "cells of 0.16 m x 0.40 m are finer than the positions support: vehicle sys2 is located to "
        "about 1 m, so cells of at least 2 m are needed"
    )


def test_a_real_small_log_gridded_finely_is_below_its_accuracy(real_logs: Path, tmp_path: Path) -> None:
    from uwmarl_cli.ingest import IngestOptions, ingest

    log = real_logs / "ardusub-small.tlog"
    if not log.is_file():
        pytest.skip(f"{log} not found")
    ingest([log], tmp_path / "c", IngestOptions())
    res = resolution(read_samples(tmp_path / "c"))
    assert res.accuracy_m >= 1.0
    assert res.warning(0.16, 0.40) is not None


def test_a_cell_within_a_percent_of_the_supported_size_passes() -> None:
    res = Resolution.of(0.5, "vehicle sys1")
    assert res.warning(0.9996, 1.002) is None
    assert res.warning(0.985, 1.0) is not None
