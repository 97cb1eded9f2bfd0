"""`uwmarl evaluate` end to end on a tiny scenario: what is flown, budgets, the oracle, determinism, outputs."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from pymavlink import mavutil, mavwp
from typer.testing import CliRunner

from uwmarl_cli.cli import app
from uwmarl_cli.evaluate import COLUMNS, METHODS, EvaluateOptions, evaluate, load_scenario
from uwmarl_cli.evaluate.fly import fly, track_of
from uwmarl_cli.evaluate.methods import read_items
from uwmarl_cli.evaluate.statistics import median_ci, verdict
from uwmarl_cli.evaluate.summary import ratios
from uwmarl_cli.evaluate.world import draw_world
from uwmarl_cli.synth import latlon_to_local

from .tiny import tiny_scenario

BUDGETS = (0.5, 2.0)
SEEDS = 2


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, str]:
    """One `uwmarl evaluate` of the tiny scenario: every method, two budgets, two seeds, two jobs."""
    folder = tmp_path_factory.mktemp("evaluate")
    scenario = tiny_scenario(folder)
    result = CliRunner().invoke(
        app,
        ["evaluate", str(scenario), "-o", str(folder / "out"), "--seeds", str(SEEDS), "--budgets", "0.5,2", "--jobs", "2"],
    )
    assert result.exit_code == 0, result.output
    return folder / "out" / "evaluate", scenario, result.stdout


def test_results_hold_one_row_per_scenario_method_budget_seed(run: tuple[Path, Path, str]) -> None:
    folder, _, stdout = run
    table = pd.read_parquet(folder / "results.parquet")
    assert tuple(table.columns) == COLUMNS
    assert len(table) == len(METHODS) * len(BUDGETS) * SEEDS
    assert set(table["method"]) == set(METHODS)
    assert table[["scenario", "method", "budget_factor", "seed"]].drop_duplicates().shape[0] == len(table)
    assert table["variability_rmse"].notna().all() and table["mean_rmse"].notna().all()
    assert f"evaluate: {len(table)} runs" in stdout


def test_every_method_that_flies_uses_its_budget_within_one_percent(run: tuple[Path, Path, str]) -> None:
    table = pd.read_parquet(run[0] / "results.parquet")
    flown = table[table["vehicles_flown"] > 0]
    assert np.all(np.abs(flown["mission_s"] - flown["budget_s"]) <= 0.01 * flown["budget_s"])
    # The planners fill the budget themselves: no vehicle holds after its mission for more than 1 %
    # of it, and nothing planned is left unflown beyond 1 %.
    oracle = flown["method"] == "oracle"
    own = pd.Series(True, index=flown.index)
    own[oracle] = ~_copies(flown[oracle], table)
    planned = flown[(flown["method"] != "uwmarl") & own]
    fleet = 2 * planned["budget_s"]
    assert np.all(planned["idle_s"] <= 0.01 * fleet)
    assert np.all(flown["unflown_s"] <= 0.01 * 2 * flown["budget_s"])
    # Only the paper's plan may leave vehicles ashore (a vehicle whose energy cannot cover a region).
    ashore = table[table["vehicles_flown"] == 0]
    assert set(ashore["method"]) <= {"uwmarl", "oracle"}
    assert _copies(ashore[ashore["method"] == "oracle"], table).all()
    assert np.allclose(flown["energy_wh"], flown["vehicles_flown"] * 100.0 * flown["budget_s"] / 3600.0)


def test_what_is_flown_is_exactly_the_mission_files_items(run: tuple[Path, Path, str]) -> None:
    folder, scenario_path, _ = run
    scenario = load_scenario(str(scenario_path))
    world = draw_world(scenario, 0)
    kept = sorted((folder / "missions" / scenario.name).iterdir())
    assert {p.name for p in kept} == {f"{m}-0.5x" for m in METHODS}
    for mission_dir in kept:
        items = read_items(scenario, mission_dir)
        for vid, flown in items.items():
            # Read the QGC WPL 110 twin with pymavlink, independently of the project's reader.
            loader = mavwp.MAVWPLoader()
            loader.load(str(mission_dir / f"{vid}.waypoints"))
            every = [loader.wp(i) for i in range(1, loader.count())]
            wps = [w for w in every if w.command == mavutil.mavlink.MAV_CMD_NAV_WAYPOINT]
            speeds, speed = [], None
            for w in every:
                if w.command == mavutil.mavlink.MAV_CMD_DO_CHANGE_SPEED:
                    speed = w.param2
                elif w.command == mavutil.mavlink.MAV_CMD_NAV_WAYPOINT:
                    speeds.append(speed)
            x, y = latlon_to_local(
                scenario.centre_lat_deg,
                scenario.centre_lon_deg,
                np.array([w.x for w in wps]),
                np.array([w.y for w in wps]),
            )
            assert len(wps) == len(flown)
            assert np.allclose([f[0] for f in flown], x, atol=0.02)
            assert np.allclose([f[1] for f in flown], y, atol=0.02)
            assert [f[2] for f in flown] == pytest.approx([-w.z for w in wps])
            assert [f[3] for f in flown] == [w.param1 for w in wps]
            vehicle = next(v for v in scenario.vehicles if v.id == vid)
            # Legs before any DO_CHANGE_SPEED run at the plan's cruise speed, the vehicle's.
            assert [f[4] for f in flown] == pytest.approx([vehicle.cruise_speed_m_s if s is None else s for s in speeds])
            track = track_of(vehicle, flown)
            # The track passes through every item, in order, and holds there for its hold time.
            arrive = track.t_s[1::2]
            assert np.allclose(track.x_m[1::2], [f[0] for f in flown])
            assert np.allclose(track.y_m[2::2], [f[1] for f in flown])
            assert np.allclose(track.t_s[2::2] - arrive, [f[3] for f in flown])
            flight = fly(world, vehicle, track, 0.0, track.mission_s, np.random.default_rng(0))
            px, py, _ = track.at(flight.t_s)
            assert np.array_equal(flight.x_m, px) and np.array_equal(flight.y_m, py)


def _copies(oracle_rows: pd.DataFrame, table: pd.DataFrame) -> pd.Series:
    """For each of the oracle's rows: is it another method's result at the same budget and seed (its hindsight pick)?"""
    measured = [c for c in COLUMNS if c != "method"]
    others = table[table["method"] != "oracle"][measured].fillna(-1.0)
    picked = set(others.itertuples(index=False))
    return pd.Series(
        [row in picked for row in oracle_rows[measured].fillna(-1.0).itertuples(index=False)],
        index=oracle_rows.index,
        dtype=bool,
    )


def test_the_oracle_beats_every_other_method_on_variability(run: tuple[Path, Path, str]) -> None:
    table = pd.read_parquet(run[0] / "results.parquet")
    median = table.groupby("method")["variability_rmse"].median()
    for method in METHODS:
        if method != "oracle":
            assert median["oracle"] < median[method], method
    # Run by run it is never worse: it takes another method's missions only where they map better.
    runs = table.pivot_table(index=["budget_factor", "seed"], columns="method", values="variability_rmse")
    assert (runs["oracle"].to_numpy()[:, None] <= runs.drop(columns="oracle").to_numpy()).all()


def test_summary_verdicts_follow_from_the_results(run: tuple[Path, Path, str]) -> None:
    folder = run[0]
    table = pd.read_parquet(folder / "results.parquet")
    text = (folder / "summary.md").read_text(encoding="utf-8")
    lines = re.findall(r"^- tiny: (\w+) vs lawnmower at 0.5× budget: variability RMSE ratio ([\d.]+) \[([\d.]+)–([\d.]+)\] — (.+)$", text, re.M)
    assert {m for m, *_ in lines} == set(METHODS) - {"lawnmower"}
    for method, med, _, _, said in lines:
        rows = table[table["budget_factor"] == 0.5].set_index("seed")
        paired = rows[rows["method"] == method]["variability_rmse"] / rows[rows["method"] == "lawnmower"]["variability_rmse"]
        ci = median_ci(paired.to_numpy(), 0)
        assert float(med) == pytest.approx(ci.median, abs=0.005)
        assert said == verdict(ci)
    assert {r.method for r in ratios(table)} == set(METHODS) - {"lawnmower"}
    assert "Not measured: the evaluation did not include river-200m and lake-500m." in text


def test_outputs_figures_and_manifest(run: tuple[Path, Path, str]) -> None:
    folder = run[0]
    names = {p.name for p in folder.iterdir()}
    assert {"results.parquet", "summary.md", "rmse_vs_budget.png", "maps-tiny.png", "manifest.json"} <= names
    stage = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
    assert stage["stage"] == "evaluate"
    assert stage["parameters"]["seeds"] == SEEDS and stage["parameters"]["budgets"] == list(BUDGETS)
    assert [i["path"] for i in stage["inputs"]] == ["tiny.toml"]
    assert "results.parquet" in stage["outputs"]
    assert (folder / "rmse_vs_budget.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_task_computes_on_one_thread_of_every_library_it_uses_loaded_or_not() -> None:
    # threadpoolctl limits only what is loaded: a fresh process has loaded no scipy BLAS and no
    # OpenMP when the limit begins, and would compute on every core (other bytes than a pool's).
    probe = (
        "from threadpoolctl import threadpool_info\n"
        "from uwmarl_cli.evaluate.stage import _one_blas_thread\n"
        "with _one_blas_thread():\n"
        "    import scipy.linalg, sklearn.gaussian_process\n"
        "    print(sorted({i['num_threads'] for i in threadpool_info()}))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[1]"


def test_same_seeds_give_the_same_results_bytes_with_any_number_of_jobs(tmp_path: Path) -> None:
    scenario = str(tiny_scenario(tmp_path))
    options = {"scenarios": (scenario,), "methods": ("lawnmower", "random"), "budgets": (1.0,), "seeds": 2}
    one = evaluate(tmp_path / "one", EvaluateOptions(**options, jobs=1))  # type: ignore[arg-type]
    two = evaluate(tmp_path / "two", EvaluateOptions(**options, jobs=2))  # type: ignore[arg-type]
    assert (one.folder / "results.parquet").read_bytes() == (two.folder / "results.parquet").read_bytes()
    other = evaluate(tmp_path / "other", EvaluateOptions(**{**options, "seeds": 1}, seed=5))  # type: ignore[arg-type]
    assert not pd.read_parquet(other.folder / "results.parquet").equals(pd.read_parquet(one.folder / "results.parquet"))


def test_lawnmower_with_time_to_cover_the_region_finely_gets_close_to_the_truth(tmp_path: Path) -> None:
    scenario = tiny_scenario(tmp_path)
    result = evaluate(
        tmp_path / "out", EvaluateOptions(scenarios=(str(scenario),), methods=("lawnmower",), budgets=(0.5, 8.0), seeds=1)
    )
    table = pd.read_parquet(result.folder / "results.parquet").set_index("budget_factor")
    world = draw_world(load_scenario(str(scenario)), 0)
    top_std = max(p.std_c for p in world.patches)
    fine = table.loc[8.0]
    assert fine["variability_rmse"] < 0.15 * top_std
    assert fine["mean_rmse"] < 0.02
    assert fine["variability_rmse"] < table.loc[0.5, "variability_rmse"]
    assert fine["top_cell_recall"] >= 0.8
    assert not math.isnan(fine["first_patch_s"])


def test_a_vehicles_later_missions_are_flown_after_its_first_in_order(tmp_path: Path) -> None:
    from uwmarl_cli.evaluate.methods import _write
    from uwmarl_cli.planners import Waypoint

    scenario = load_scenario(str(tiny_scenario(tmp_path)))
    first, second = (tmp_path / "first", tmp_path / "second")
    v = scenario.vehicles[0]
    empty: tuple[tuple[Waypoint, ...], ...] = tuple(() for _ in scenario.vehicles[1:])
    _write(scenario, ((Waypoint(1.0, 0.5, v.depth_m, 2.0),), *empty), first)
    _write(scenario, ((Waypoint(-1.0, -0.5, v.depth_m, 3.0), Waypoint(0.0, 1.0, v.depth_m, 0.0)), *empty), second)
    day = tmp_path / "day"
    day.mkdir()
    for suffix in (".plan", ".waypoints"):
        (day / f"{v.id}{suffix}").write_bytes((first / f"{v.id}{suffix}").read_bytes())
        (day / f"{v.id}-2{suffix}").write_bytes((second / f"{v.id}{suffix}").read_bytes())
    (day / f"{v.id}-4.plan").write_bytes((second / f"{v.id}.plan").read_bytes())  # no -3: not of this day
    flown = read_items(scenario, day)[v.id]
    assert flown == read_items(scenario, first)[v.id] + read_items(scenario, second)[v.id]
    assert [f[3] for f in flown] == [2.0, 3.0, 0.0]
