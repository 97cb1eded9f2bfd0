"""QARTOD quality control: a stuck and a spiking sensor are flagged, and the grid's variance does not see them."""

from __future__ import annotations

import dataclasses
import json
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from ioos_qc import qartod
from typer.testing import CliRunner

from uwmarl_cli.cli import app
from uwmarl_cli.ingest import ingest
from uwmarl_cli.ingest.options import WATER_TEMPERATURE_LIMITS
from uwmarl_cli.ingest.qc import FAIL, FLAG_NAMES, GOOD, SUSPECT, flat_line_flags, qartod_flags

T0_S = 1_563_285_600
N = 1800  # half an hour at 1 Hz
SPIKE = 400
STUCK = slice(900, 1400)  # 500 s of one repeated value


def _clean() -> np.ndarray:
    """Water warming and cooling slowly, with the sensor's noise."""
    k = np.arange(N)
    # Rounded as the CSV writes them, so what is read back is exactly this.
    return np.round(12.0 + 0.4 * np.sin(k / 150.0) + np.random.default_rng(3).normal(0.0, 0.01, N), 7)


def _faulty() -> np.ndarray:
    values = _clean()
    values[SPIKE] += 3.0
    values[STUCK] = values[STUCK.start]
    return values


@pytest.mark.parametrize("period_s", [1.0, 0.25])
def test_a_spike_fails_and_a_stuck_sensor_turns_suspect_after_five_minutes(period_s: float) -> None:
    n = int(N / period_s)
    t = T0_S * 10**9 + np.arange(n) * round(period_s * 1e9)
    values = np.interp(np.arange(n) * period_s, np.arange(N), _clean())
    spike, stuck = int(SPIKE / period_s), slice(int(STUCK.start / period_s), int(STUCK.stop / period_s))
    values[spike] += 3.0
    values[stuck] = values[stuck.start]
    flags = qartod_flags(values, t, WATER_TEMPERATURE_LIMITS)
    assert flags[spike] == FAIL
    flagged_stuck = np.flatnonzero(flags[stuck] == SUSPECT)
    assert len(flagged_stuck) and abs(flagged_stuck[0] * period_s - 300) <= 5
    assert (flags[stuck][flagged_stuck[0] :] == SUSPECT).all()
    assert (flags[: spike - 2] == GOOD).all() and (flags[stuck.stop + 1 :] == GOOD).all()
    assert (
        qartod_flags(np.interp(np.arange(n) * period_s, np.arange(N), _clean()), t, WATER_TEMPERATURE_LIMITS)
        == GOOD
    ).all()


def _survey(path: Path, values: np.ndarray) -> Path:
    """A vehicle holding station in a 10 m box (one grid cell), reporting each second."""
    k = np.arange(N)
    pd.DataFrame(
        {
            "time": T0_S + k,
            "lat": 40.52 + 4e-5 * np.sin(k / 60.0),
            "lon": -74.53 + 5e-5 * np.cos(k / 45.0),
            "depth_m": 2.0,
            "temperature_c": values,
        }
    ).to_csv(path, index=False, float_format="%.7f")
    return path


def test_flags_are_a_column_counted_in_ingest_json_and_on_the_terminal(
    tmp_path: Path, cli: CliRunner
) -> None:
    survey = _survey(tmp_path / "s.csv", _faulty())
    done = cli.invoke(app, ["ingest", str(survey), "-o", str(tmp_path / "c")])
    assert done.exit_code == 0, done.stderr
    samples = pd.read_parquet(tmp_path / "c" / "samples.parquet")
    assert str(samples["temperature_c_qc"].dtype) == "uint8"
    report = json.loads((tmp_path / "c" / "ingest.json").read_text())
    counts = report["qc"]["temperature_c"]
    assert counts["fail"] == 1 and counts["suspect"] >= 200 and sum(counts.values()) == N
    line = "  temperature_c QC (QARTOD): " + ", ".join(
        f"{counts[name]} {name}" for name in FLAG_NAMES.values() if name in counts
    )
    assert line in done.stdout.splitlines()
    assert report["parameters"]["qc_limits"]["temperature_c"]["spike_fail"] == 2.0


def test_grid_leaves_flagged_samples_out_and_its_variance_is_the_clean_one(
    tmp_path: Path, cli: CliRunner
) -> None:
    clean, faulty = _clean(), _faulty()
    ingest([_survey(tmp_path / "s.csv", faulty)], tmp_path / "c")
    flags = pd.read_parquet(tmp_path / "c" / "samples.parquet")["temperature_c_qc"].to_numpy()
    usable = np.isin(flags, (1, 2))
    # What QC keeps of the faulty sensor is what the clean sensor read then, but for the
    # first five minutes of the stuck run (not yet suspect) and its spike's neighbours.
    first_suspect = STUCK.start + int(np.flatnonzero(flags[STUCK] == SUSPECT)[0])
    expected_values = np.where(np.arange(N) < first_suspect, faulty, clean)[usable]
    for qc, values in (("good,not_evaluated", expected_values), ("all", faulty)):
        done = cli.invoke(app, ["grid", str(tmp_path / "c"), "--rows", "1", "--cols", "1", "--qc", qc])
        assert done.exit_code == 0, done.stderr
        cells = pd.read_parquet(tmp_path / "c" / "grid" / "cells.parquet")
        assert int(cells["count"].iloc[0]) == len(values)
        assert float(cells["var"].iloc[0]) == pytest.approx(float(np.var(values, ddof=1)), rel=1e-9)
    assert np.var(faulty, ddof=1) != pytest.approx(np.var(expected_values, ddof=1), rel=1e-3)
    bad = cli.invoke(app, ["grid", str(tmp_path / "c"), "--qc", "great"])
    assert bad.exit_code == 1
    assert (
        bad.stderr
        == "error: --qc 'great': expected all, or some of good, not_evaluated, suspect, fail, missing\n"
    )


@settings(max_examples=150, deadline=None)
@given(
    st.integers(3, 300),
    st.sampled_from([1.0, 1.5, 2.0, 3.0]),
    st.integers(1, 40),
    st.integers(40, 120),
    st.sampled_from([1e-6, 0.5, 1.5]),
    st.integers(1, 9),
    st.integers(0, 2**32 - 1),
)
def test_the_flat_line_flags_are_ioos_qcs(
    n: int, period_s: float, suspect_s: int, fail_s: int, tolerance: float, run: int, seed: int
) -> None:
    rng = np.random.default_rng(seed)
    values = np.repeat(np.round(rng.normal(0.0, 1.0, n // run + 1), 1), run)[:n]
    seconds = 1.5e9 + np.arange(n) * period_s
    limits = dataclasses.replace(
        WATER_TEMPERATURE_LIMITS,
        flat_suspect_s=float(suspect_s),
        flat_fail_s=float(fail_s),
        flat_tolerance=tolerance,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        expected = np.asarray(qartod.flat_line_test(values, seconds, suspect_s, fail_s, tolerance))
    assert np.array_equal(flat_line_flags(values, seconds, limits), expected)


def test_qc_limits_from_a_file_change_the_flags_and_are_recorded(tmp_path: Path, cli: CliRunner) -> None:
    survey = _survey(tmp_path / "s.csv", _faulty())
    limits = tmp_path / "qc.toml"
    # The stuck sensor's 500 s pass for a sensor allowed 10 minutes of one value; the spike still fails.
    limits.write_text("[temperature_c]\nflat_suspect_s = 600.0\nflat_fail_s = 1200.0\n")
    done = cli.invoke(app, ["ingest", str(survey), "-o", str(tmp_path / "c"), "--qc-limits", str(limits)])
    assert done.exit_code == 0, done.stderr
    report = json.loads((tmp_path / "c" / "ingest.json").read_text())
    assert report["qc"]["temperature_c"] == {"good": N - 3, "suspect": 2, "fail": 1}
    flags = pd.read_parquet(tmp_path / "c" / "samples.parquet")["temperature_c_qc"].to_numpy()
    assert flags[SPIKE] == FAIL and set(np.flatnonzero(flags == SUSPECT)) <= {SPIKE - 1, SPIKE + 1}
    recorded = report["parameters"]["qc_limits"]["temperature_c"]
    assert recorded["flat_suspect_s"] == 600.0 and recorded["spike_fail"] == 2.0  # the rest: the defaults


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "[temperature_c]\nspike_fail = -1\n",
            r"\[temperature_c\] spike_fail: -1: expected a number of at least 0",
        ),
        (
            "[temperature_c]\nfail_span = [45, -5]\n",
            r"\[temperature_c\] fail_span: \[45.0, -5.0\]: the low end",
        ),
        ("[temperature_c]\nspike = 1\n", r"\[temperature_c\] spike: not a QC limit"),
        ("[do_mg_l]\nspike_fail = 1\n", r"\[do_mg_l\] fail_span: missing"),
        ("temperature_c = 3\n", r"temperature_c: expected a table"),
    ],
)
def test_a_mistake_in_the_qc_limits_file_is_one_line_naming_the_file_and_key(
    tmp_path: Path, cli: CliRunner, text: str, message: str
) -> None:
    limits = tmp_path / "qc.toml"
    limits.write_text(text)
    done = cli.invoke(
        app,
        [
            "ingest",
            str(_survey(tmp_path / "s.csv", _clean())),
            "-o",
            str(tmp_path / "c"),
            "--qc-limits",
            str(limits),
        ],
    )
    assert done.exit_code == 1
    assert re.match(rf"error: {re.escape(str(limits))}: {message}", done.stderr), done.stderr
    assert done.stderr.count("\n") == 1 and not (tmp_path / "c").exists()
