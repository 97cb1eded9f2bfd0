"""`uwmarl train` and `uwmarl sweep` end to end on a tiny campaign, and the findings' verdicts."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from common import sealed_manifest
from hypothesis import given
from hypothesis import strategies as st
from typer.testing import CliRunner

from uwmarl_cli.cli import app
from uwmarl_cli.grid import load_grid
from uwmarl_cli.marl.findings import NOT_REPRODUCED, NOT_TESTABLE, REPRODUCED, average_ranks, findings
from uwmarl_cli.marl.options import SweepOptions
from uwmarl_cli.marl.stage import Convergence
from uwmarl_cli.marl.sweep import planned_runs, planned_studies
from uwmarl_cli.marl.train import correlation, tv_distance

LAT0, LON0 = 40.0, -74.0
TRAIN_OUTPUTS = {
    "q_table.npy",
    "actions.npy",
    "cells.parquet",
    "convergence.json",
    "learning_curve.csv",
    "q_policy.png",
    "visits_vs_reward.png",
    "learning_curve.png",
    "time_breakdown.png",
    "manifest.json",
}


def _samples(n: int = 2000, seed: int = 4) -> pd.DataFrame:
    """Two vehicles over ~40 m × 40 m; the water is warm and patchy in the north-east corner."""
    rng = np.random.default_rng(seed)
    north, east = rng.uniform(0, 40, n), rng.uniform(0, 40, n)
    patch = (north > 30) & (east > 30)
    temperature = 15.0 + rng.normal(0, 0.05, n) + np.where(patch, rng.normal(2.0, 1.0, n), 0.0)
    return pd.DataFrame(
        {
            "time_ns": np.arange(n, dtype=np.int64) * 1_000_000_000,
            "vehicle": np.where(np.arange(n) % 2 == 0, "sys1@a.tlog", "sys2@b.tlog"),
            "source_file": "a.tlog",
            "lat_deg": LAT0 + north / 111_000.0,
            "lon_deg": LON0 + east / (111_000.0 * np.cos(np.radians(LAT0))),
            "depth_m": np.full(n, 1.0),
            "position_source": "global_position_int",
            "depth_source": "scaled_pressure2",
            "position_dt_ns": np.zeros(n, dtype=np.int64),
            "temperature_c": temperature,
        }
    )


@pytest.fixture(scope="module")
def gridded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A gridded 4 × 4 campaign, made once per module."""
    folder = tmp_path_factory.mktemp("gridded") / "campaign"
    folder.mkdir()
    _samples().to_parquet(folder / "samples.parquet")
    result = CliRunner().invoke(app, ["grid", str(folder)])
    assert result.exit_code == 0, result.output
    return folder


@pytest.fixture
def campaign(gridded: Path, tmp_path: Path) -> Path:
    """A fresh copy of the gridded campaign for one test."""
    return Path(shutil.copytree(gridded, tmp_path / "campaign"))


def test_train_writes_tables_convergence_figures_and_reruns_to_the_same_bytes(
    cli: CliRunner, campaign: Path
) -> None:
    args = ["train", str(campaign), "--agents", "3", "--steps", "1500", "--seed", "2"]
    result = cli.invoke(app, args)
    assert result.exit_code == 0, result.output
    out = campaign / "train"
    assert {p.name for p in out.iterdir()} == TRAIN_OUTPUTS
    first = {p.name: p.read_bytes() for p in out.iterdir()}
    doc = json.loads(first["convergence.json"])
    # Converged means: the last policy change, followed by at least a window of quiet steps.
    last, converged = doc["policy_last_changed_at_step"], doc["policy_converged_at_step"]
    assert converged == (last if 1500 - last >= doc["window"] else None)
    assert (
        f"policy: converged after {last} steps" if converged else "policy: did not converge"
    ) in result.stdout
    cells = pd.read_parquet(out / "cells.parquet")
    assert int(cells["visits"].sum()) == 3 * 1500
    assert np.load(out / "q_table.npy").shape == (4, 4, 4)
    # The warm, patchy north-east corner is the highest-reward cell, and agents go there most.
    assert cells.loc[cells["reward"].idxmax(), ["row", "col"]].tolist() == [0, 3]
    assert cells.loc[cells["visits"].idxmax(), ["row", "col"]].tolist() == [0, 3]
    assert cli.invoke(app, args).exit_code == 0
    assert {p.name: p.read_bytes() for p in out.iterdir()} == first
    record = Convergence.from_json(first["convergence.json"].decode(), out / "convergence.json")
    assert record.policy_converged_at_step == converged
    assert record.action_last_changed_at_step is not None and record.action_last_changed_at_step >= last
    assert record.policy_loss is not None and record.policy_loss >= 0
    assert record.optimal_action_share is not None and 0 <= record.optimal_action_share <= 1
    assert "policy quality: loss" in result.stdout


def test_new_options_reach_the_run_and_its_manifest(cli: CliRunner, campaign: Path) -> None:
    base = ["train", str(campaign), "--agents", "3", "--steps", "300", "--seed", "1"]
    assert cli.invoke(app, base).exit_code == 0
    q_default = np.load(campaign / "train" / "q_table.npy")
    result = cli.invoke(app, [*base, "--gamma", "0.5", "--decay-per", "update", "--unobserved", "max"])
    assert result.exit_code == 0, result.output
    params = json.loads((campaign / "train" / "manifest.json").read_text())["parameters"]
    assert (params["gamma"], params["decay_per"], params["unobserved"]) == (0.5, "update", "max")
    assert not np.array_equal(np.load(campaign / "train" / "q_table.npy"), q_default)
    curve = pd.read_csv(campaign / "train" / "learning_curve.csv")
    # Per update, 3 agents halve the temperature's gap every 200 / 3 steps.
    assert curve["temperature"].iloc[200] == pytest.approx(0.01 + 999.99 * 2.0 ** (-600 / 200), rel=1e-12)


def test_train_starts_from_the_vehicles_last_logged_cells(cli: CliRunner, campaign: Path) -> None:
    result = cli.invoke(app, ["train", str(campaign), "--agents", "2", "--steps", "200", "--start", "logs"])
    assert result.exit_code == 0, result.output
    spec = load_grid(campaign).spec
    samples = _samples()
    expected = []
    for vehicle in ("sys1@a.tlog", "sys2@b.tlog"):
        last = samples[samples["vehicle"] == vehicle].iloc[-1]
        row, col = spec.cell_of(*spec.to_xy(np.array([last["lat_deg"]]), np.array([last["lon_deg"]])))
        expected.append([int(row[0]), int(col[0])])
    doc = json.loads((campaign / "train" / "convergence.json").read_text())
    assert doc["start_cells"] == expected


def test_train_takes_given_start_cells_and_names_bad_ones(cli: CliRunner, campaign: Path) -> None:
    ok = cli.invoke(app, ["train", str(campaign), "--agents", "2", "--steps", "50", "--start", "0,0;3,2"])
    assert ok.exit_code == 0, ok.output
    doc = json.loads((campaign / "train" / "convergence.json").read_text())
    assert doc["start_cells"] == [[0, 0], [3, 2]]
    assert doc["policy_converged_at_step"] is None  # 50 steps cannot fill a 100-step window
    bad = cli.invoke(app, ["train", str(campaign), "--agents", "1", "--start", "4,0"])
    assert bad.exit_code == 1 and "error: start cell 4,0 is off the 4 × 4 grid" in bad.stderr
    wrong = cli.invoke(app, ["train", str(campaign), "--agents", "3", "--start", "0,0"])
    assert wrong.exit_code == 1 and "1 cells given for 3 agents" in wrong.stderr


def test_train_without_a_grid_says_which_stage_to_run(cli: CliRunner, tmp_path: Path) -> None:
    result = cli.invoke(app, ["train", str(tmp_path)])
    assert result.exit_code == 1
    assert "no manifest.json; run the stage that writes it first" in result.stderr


def test_sweep_writes_the_runs_table_figures_and_findings(cli: CliRunner, campaign: Path) -> None:
    args = [
        "sweep",
        str(campaign),
        "--agents",
        "1,5",
        "--a-half",
        "50,200",
        "--t-half",
        "50,200",
        "--seeds",
        "3",
        "--steps",
        "800",
        "--jobs",
        "1",
    ]
    result = cli.invoke(app, args)
    assert result.exit_code == 0, result.output
    out = campaign / "sweep"
    table = pd.read_parquet(out / "runs.parquet")
    config = SweepOptions(agents=(1, 5), a_half=(50.0, 200.0), t_half=(50.0, 200.0), seeds=3, steps=800)
    assert len(table) == len(planned_runs(config)) == len(planned_studies(config))
    assert table["study"].tolist() == planned_studies(config)
    assert int((table["study"] == "main").sum()) == 2 * (4 + 3) * 3
    # Controls: 4 rescaled-raw pairs, 2 agent counts per update and at γ = 0.99, 1 and 5 agents at 100/100.
    assert table["study"].value_counts().to_dict() == {
        "main": 42,
        "rescaled raw": 12,
        "decay per update": 6,
        "gamma 0.99": 6,
        "paper visits": 6,
    }
    assert table["policy_loss"].ge(0).all() and table["optimal_action_share"].between(0, 1).all()
    assert (table["policy_last_change"] <= table["action_last_change"]).all()
    assert table["policy_steps"].dropna().le(800 - 100).all()
    assert len(pd.read_csv(out / "runs.csv")) == len(table)
    assert np.load(out / "visits.npy").sum() == (table["agents"] * 800).sum()
    recorded = json.loads((out / "manifest.json").read_text())["parameters"]
    assert SweepOptions.from_parameters(recorded) == config
    text = (out / "findings.md").read_text()
    assert text.count("| **") == 7  # one table row per finding, verdict in bold
    assert text.count("- Verdict: **") == 7  # and one section each
    assert {p.name for p in out.glob("*.png")} >= {
        "steps_vs_t_half_1_agent.png",
        "steps_vs_agents_by_a_half.png",
        "visits_1_vs_5_agents.png",
        "steps_raw_vs_expanded.png",
    }


def test_sweep_too_short_to_converge_reports_na_not_numbers(cli: CliRunner, campaign: Path) -> None:
    args = [
        "sweep",
        str(campaign),
        "--agents",
        "1",
        "--a-half",
        "50",
        "--t-half",
        "50",
        "--seeds",
        "2",
        "--steps",
        "60",
    ]
    assert cli.invoke(app, args).exit_code == 0
    table = pd.read_parquet(campaign / "sweep" / "runs.parquet")
    assert table["policy_steps"].isna().all()
    assert set(pd.read_csv(campaign / "sweep" / "runs.csv", keep_default_na=False)["policy_steps"]) == {"NA"}


def _table(raw_steps: float, expanded_steps: float) -> pd.DataFrame:
    rows = []
    for kind, base in (("raw", raw_steps), ("expanded", expanded_steps)):
        for seed in range(4):
            rows.append(
                {
                    "reward": kind,
                    "agents": 1,
                    "t_half": 200.0,
                    "a_half": 200.0,
                    "seed": seed,
                    "policy_steps": base + seed,
                    "value_steps": base + seed,
                    "action_steps": base + seed,
                    "policy_loss": 0.1,
                    "optimal_action_share": 0.5,
                    "visit_reward_corr": 0.5,
                    "visit_reward_rank_corr": 0.5,
                    "most_visited_is_top_reward": True,
                }
            )
    table = pd.DataFrame(rows)
    for column in ("policy_steps", "value_steps", "action_steps"):
        table[column] = table[column].astype("Int64")
    return table


@pytest.mark.parametrize(("raw", "expanded", "verdict"), [(900, 300, REPRODUCED), (300, 900, NOT_REPRODUCED)])
def test_expanded_reward_verdict_follows_the_table(raw: float, expanded: float, verdict: str) -> None:
    config = SweepOptions(agents=(1,), a_half=(200.0,), t_half=(200.0,), seeds=4)
    first = findings(_table(raw, expanded), config)[0]
    assert "expanded" in first.claim and first.verdict == verdict
    # Censored medians are an actual run's value: of base + 0 … 3, base + 1.
    assert f"raw {raw + 1:.0f}, expanded {expanded + 1:.0f}" in first.ours
    assert "value convergence" in first.setting


def test_never_converged_runs_count_as_more_than_the_steps_in_the_medians() -> None:
    config = SweepOptions(agents=(1,), a_half=(200.0,), t_half=(200.0,), seeds=4, steps=5000)
    table = _table(900, 300)
    table.loc[table["reward"] == "raw", "value_steps"] = pd.NA  # raw never settles
    first = findings(table, config)[0]
    assert "raw > 5000" in first.ours and first.verdict == REPRODUCED
    table.loc[(table["reward"] == "raw") & (table["seed"] < 1), "value_steps"] = 900
    assert "raw > 5000" in findings(table, config)[0].ours  # 3 of 4 still never converged
    table["value_steps"] = pd.array([pd.NA] * len(table), dtype="Int64")
    first = findings(table, config)[0]  # values never settle: policy convergence stands in
    assert "policy convergence" in first.setting and first.verdict == REPRODUCED


def test_findings_without_the_needed_runs_say_not_testable() -> None:
    config = SweepOptions(agents=(1,), a_half=(200.0,), t_half=(200.0,), seeds=4)
    by_claim = {f.claim: f for f in findings(_table(500, 400), config)}
    assert (
        by_claim["tHalf = 50 is bad: the most visited state is not the highest-variance one."].verdict
        == NOT_TESTABLE
    )
    assert by_claim["With one agent, a lower tHalf needs fewer steps."].verdict == NOT_TESTABLE


def test_total_variation_distance_is_zero_when_visits_follow_the_reward_and_one_when_apart() -> None:
    reward = np.array([1.0, 3.0, 0.0, np.nan])
    assert tv_distance(np.array([10, 30, 0, 99]), reward) == pytest.approx(0.0)
    assert tv_distance(np.array([0, 0, 5, 0]), reward) == pytest.approx(1.0)
    assert tv_distance(np.zeros(4), reward) is None


def test_rank_correlation_follows_cell_order_where_pearson_follows_the_top_cell() -> None:
    visits = np.array([[100, 0], [1, 2]])
    reward = np.array([[10.0, 3.0], [2.0, np.nan]])  # the unobserved cell is left out
    pearson = correlation(visits, reward)
    spearman = correlation(visits, reward, rank=True)
    assert pearson is not None and pearson > 0.9
    assert spearman == pytest.approx(0.5)
    assert correlation(np.ones((2, 2)), reward) is None


@given(
    st.lists(st.sampled_from([0.0, 1.0, 2.5, -3.0, np.inf, -np.inf, np.nan]) | st.floats(-1e3, 1e3), max_size=60)
)
def test_average_ranks_are_pandas_average_ranks_exactly(values: list[float]) -> None:
    """Ties share their mean rank, infinities rank at the ends and a NaN stays unranked."""
    x = np.array(values, dtype=np.float64)
    expected = pd.Series(x, dtype=np.float64).rank().to_numpy()
    assert np.array_equal(average_ranks(x), expected, equal_nan=True)


@pytest.mark.parametrize(
    ("option", "value", "message"),
    [
        ("--agents", "1,0", "every value must be > 0"),
        ("--agents", "1.5", "expected whole numbers"),
        ("--t-half", "50,x", "expected comma-separated numbers"),
    ],
)
def test_sweep_rejects_bad_lists_naming_the_option(
    cli: CliRunner, campaign: Path, option: str, value: str, message: str
) -> None:
    result = cli.invoke(app, ["sweep", str(campaign), option, value])
    assert result.exit_code == 1
    assert f"error: {option} '{value}': {message}" in result.stderr
    assert not (campaign / "sweep").exists()


def test_train_underwater_every_cell_learns_as_ideal_and_accounts_the_surfacing(
    cli: CliRunner, campaign: Path
) -> None:
    args = ["train", str(campaign), "--agents", "3", "--steps", "300", "--seed", "1"]
    assert cli.invoke(app, args).exit_code == 0
    ideal_q = np.load(campaign / "train" / "q_table.npy")
    ideal = json.loads((campaign / "train" / "convergence.json").read_text())["mission_clock"]
    result = cli.invoke(app, [*args, "--comms", "underwater"])
    assert result.exit_code == 0, result.output
    assert "mission (underwater comms)" in result.stdout
    assert np.array_equal(np.load(campaign / "train" / "q_table.npy"), ideal_q)
    doc = json.loads((campaign / "train" / "convergence.json").read_text())["mission_clock"]
    assert doc["comms"] == "underwater" and doc["surfacings"] == 300 and doc["cells_between_surfacings"] == 1
    for name, vehicle in doc["vehicles"].items():
        parts = vehicle["moving_s"] + vehicle["sampling_s"] + vehicle["surfacing_s"] + vehicle["channel_s"]
        assert parts == pytest.approx(vehicle["total_s"], abs=1e-9)
        assert vehicle["surfacing_s"] == 300 * 10.0
        assert vehicle["sampling_s"] == ideal["vehicles"][name]["sampling_s"] == 300 * 6.0
    assert doc["mission_s"] > ideal["mission_s"]
    assert (campaign / "train" / "time_breakdown.png").is_file()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--comms", "acoustic"], "error: --comms 'acoustic': expected one of ideal, surface, underwater"),
        (["--seed", "-1"], "error: --seed -1: seeds are non-negative integers"),
        (["--agents", "20000"], "error: --agents 20000: need 1 to 10,000 agents"),
        (
            ["--comms", "underwater", "--surface-every", "1e300"],
            "error: --surface-every 1e+300: need a number of seconds > 0 and at most a year",
        ),
        (["--steps", str(10**15)], "error: --steps 1000000000000000: need 1 to 10,000,000 steps"),
        (["--steps", str(10**20)], "error: --steps 100000000000000000000: need 1 to 10,000,000 steps"),
        (["--t-half", "inf"], "error: --t-half inf: half-lives must be finite and > 0"),
        (["--a-half", "nan"], "error: --a-half nan: half-lives must be finite and > 0"),
        (["--gamma", "nan"], "error: --gamma nan: need 0 <= gamma < 1"),
        (["--decay-per", "day"], "error: --decay-per 'day': expected one of step, update"),
        (["--unobserved", "min"], "error: --unobserved 'min': expected one of zero, mean, max"),
        (
            ["--agents", "1000", "--steps", "1000000"],
            "error: agents × steps = 1000 × 1000000: 1e+09 agent-steps, about 0.014 h",
        ),
    ],
    ids=[
        "comms mode",
        "seed",
        "agents",
        "surfacing interval",
        "steps",
        "steps 1e20",
        "t-half inf",
        "a-half nan",
        "gamma nan",
        "decay units",
        "unobserved",
        "hours of work",
    ],
)
def test_train_refuses_what_it_cannot_run_in_one_line(
    cli: CliRunner, campaign: Path, args: list[str], message: str
) -> None:
    result = cli.invoke(app, ["train", str(campaign), *args])
    assert result.exit_code == 1
    assert message in result.stderr and "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not (campaign / "train").exists()


def test_sweep_refuses_hours_of_work_unless_allowed(cli: CliRunner, campaign: Path) -> None:
    result = cli.invoke(app, ["sweep", str(campaign), "--seeds", "100000"])
    assert result.exit_code == 1 and "Traceback" not in result.stderr
    assert "error: seeds × steps = 100000 × 5000:" in result.stderr
    assert "h at 20 M agent-steps/s" in result.stderr and "give --allow-long to run it anyway" in result.stderr
    assert not (campaign / "sweep").exists()
    with pytest.raises(Exception, match="steps = 1000000000: need 1 to 10,000,000 steps"):
        SweepOptions(steps=10**9)
    assert SweepOptions(seeds=100000, allow_long=True).seeds == 100000
    bad = cli.invoke(app, ["sweep", str(campaign), "--gamma", "0.9,1.5"])
    assert bad.exit_code == 1 and "error: --gamma 1.5: need 0 <= gamma < 1" in bad.stderr


def test_sweep_with_underwater_comms_writes_the_study_its_figures_and_costs(
    cli: CliRunner, campaign: Path
) -> None:
    args = [
        "sweep",
        str(campaign),
        "--agents",
        "1,3",
        "--a-half",
        "200",
        "--t-half",
        "200",
        "--seeds",
        "2",
        "--steps",
        "600",
        "--jobs",
        "1",
        "--comms",
        "underwater",
        "--surface-every",
        "10,100",
    ]
    result = cli.invoke(app, args)
    assert result.exit_code == 0, result.output
    out = campaign / "sweep"
    study = pd.read_csv(out / "comms_runs.csv")
    # ideal, then two intervals; each with 2 agent counts × 2 seeds.
    assert len(study) == 3 * 2 * 2
    spec = load_grid(campaign).spec
    slot = 6.0 + max(spec.cell_width_m, spec.cell_height_m) / 0.5
    # Intervals are whole survey slots: 10 s is shorter than one slot, so it surfaces every cell.
    expected = [slot * max(1, int(10 // slot)), slot * int(100 // slot)]
    assert sorted(set(study["surface_every_s"].dropna())) == pytest.approx(expected)
    under = study[study["comms"] == "underwater"]
    assert (under[under["agents"] == 3]["surfacings"] > 0).all()
    assert (under[under["agents"] == 1]["surfacings"] == 0).all()
    assert (under[under["agents"] == 3]["channel_share"] > 0.2).all()
    assert {
        "comms_steps_vs_interval.png",
        "comms_time_vs_interval.png",
        "comms_steps_vs_agents.png",
        "comms_time_vs_agents.png",
        "time_breakdown.png",
    } <= {p.name for p in out.glob("*.png")}
    text = (out / "findings.md").read_text()
    assert "## What the communication constraint (underwater) costs on this data" in text
    assert text.count("| underwater every ") == 4
    recorded = json.loads((out / "manifest.json").read_text())["parameters"]
    assert SweepOptions.from_parameters(recorded).surface_every == (10.0, 100.0)


def test_train_and_sweep_record_exactly_their_expected_manifest(cli: CliRunner, campaign: Path) -> None:
    from uwmarl_cli.marl import stage as train_stage
    from uwmarl_cli.marl import sweep as sweep_stage
    from uwmarl_cli.marl.options import TrainOptions

    config = TrainOptions(agents=2, steps=120, seed=4, start="logs")
    train_stage.train(campaign, config)
    recorded = sealed_manifest(campaign / "train")
    assert recorded == train_stage.expected_manifest(campaign, config).as_read()
    assert "samples.parquet" in {i.path for i in recorded.inputs}
    swept = SweepOptions(agents=(1,), a_half=(200.0,), t_half=(200.0,), seeds=1, steps=150, jobs=1)
    sweep_stage.sweep(campaign, swept)
    recorded = sealed_manifest(campaign / "sweep")
    assert recorded == sweep_stage.expected_manifest(campaign, swept).as_read()
    # Threads do not change results, so they are no part of what a sweep records.
    assert sweep_stage.expected_manifest(campaign, swept) == sweep_stage.expected_manifest(
        campaign, SweepOptions(agents=(1,), a_half=(200.0,), t_half=(200.0,), seeds=1, steps=150, jobs=2)
    )


@pytest.mark.parametrize(
    "command",
    [
        ["train", "--steps", "50"],
        ["sweep", "--agents", "1", "--a-half", "50", "--t-half", "50", "--seeds", "1", "--steps", "50"],
    ],
)
def test_a_stage_refuses_a_grid_made_from_another_samples_table(
    cli: CliRunner, campaign: Path, command: list[str]
) -> None:
    _samples(seed=5).to_parquet(campaign / "samples.parquet")
    result = cli.invoke(app, [command[0], str(campaign), *command[1:]])
    assert result.exit_code == 1
    assert (
        f"error: grid/ was made from another samples.parquet; rerun `uwmarl grid {campaign}`" in result.stderr
    )
    assert not (campaign / command[0]).exists()


def test_compared_panels_share_one_colour_scale_and_legends_stay_inside(campaign: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from uwmarl_cli.marl.figures import policy_figure, steps_figure, visit_maps_figure
    from uwmarl_cli.marl.options import TrainOptions
    from uwmarl_cli.marl.train import learn

    maps = load_grid(campaign)
    result = learn(maps, TrainOptions(agents=2, steps=300), (0, 5))
    fig = policy_figure(result)
    limits = {im.get_clim() for ax in fig.axes for im in ax.images}
    assert len(limits) == 1  # early and final Q on one scale
    visits = result.visits.astype(float)
    fig = visit_maps_figure([("a", visits), ("b", 3 * visits + 1)], maps.spec, "t", ("reward", result.reward))
    assert len({ax.images[0].get_clim() for ax in fig.axes[:2]}) == 1
    table = pd.DataFrame(
        {
            "agents": [1, 1, 5, 5],
            "series": ["x"] * 4,
            "policy_steps": pd.array([10, pd.NA, 5, pd.NA], "Int64"),
        }
    )
    fig = steps_figure(table, "agents", "series", "title", "agents", "", limit=100)
    FigureCanvasAgg(fig).draw()
    legend = fig.legends[0]
    box, page = legend.get_window_extent(), fig.bbox
    assert page.x0 <= box.x0 and box.x1 <= page.x1 and page.y0 <= box.y0 and box.y1 <= page.y1
    texts = [t.get_text() for t in legend.get_texts()]
    assert "x (2 of 4 runs never converged)" in texts


def test_sweep_options_reach_every_run_and_the_manifest(cli: CliRunner, campaign: Path) -> None:
    args = ["sweep", str(campaign), "--agents", "1", "--a-half", "50", "--t-half", "50", "--seeds", "1"]
    args += ["--steps", "200", "--gamma", "0.5,0.9", "--decay-per", "update", "--unobserved", "zero"]
    result = cli.invoke(app, args)
    assert result.exit_code == 0, result.output
    table = pd.read_parquet(campaign / "sweep" / "runs.parquet")
    main = table[table["study"] == "main"]
    assert sorted(set(main["gamma"])) == [0.5, 0.9] and set(main["decay_per"]) == {"update"}
    assert set(table.loc[table["study"] == "gamma 0.99", "gamma"]) == {0.99}
    params = json.loads((campaign / "sweep" / "manifest.json").read_text())["parameters"]
    assert (params["gamma"], params["decay_per"], params["unobserved"]) == ([0.5, 0.9], "update", "zero")
    assert "allow_long" not in params
    assert (
        "γ = 0.5, 0.9, half-lives per update, unobserved cells paid zero"
        in (campaign / "sweep" / "findings.md").read_text()
    )
