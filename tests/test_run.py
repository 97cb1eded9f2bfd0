"""`uwmarl run` end to end on the sample campaign: every artifact, their consistency, and reuse."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from common import body, parse, shown
from typer.testing import CliRunner

from uwmarl_cli.cli import app
from uwmarl_cli.grid import load_grid
from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR
from uwmarl_cli.mission import read_mission
from uwmarl_cli.run import SAMPLE_FLEET, sample_sites

# The sites the sample campaign ships, as its own record of its files says: one folder each.
_TRUTH = json.loads((SAMPLE_CAMPAIGN_DIR / "truth.json").read_text(encoding="utf-8"))
SITES = tuple(sorted({Path(name).parts[0] for name in _TRUTH["files"]}))
# Small learning runs keep the whole chain of every site to a few seconds; the plan is the paper's.
FAST = ["--steps", "300", "--planner", "paper"]
STATUS = re.compile(r"^([\w.-]+): (\w+)\s+(reused|computed|skipped)", re.MULTILINE)


def statuses(output: str) -> dict[tuple[str, str], str]:
    return {(site, stage): status for site, stage, status in STATUS.findall(output)}


@pytest.fixture(scope="module")
def campaign_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A copy of the sample campaign with a campaign file naming its sites."""
    root = tmp_path_factory.mktemp("sample") / "sample-campaign"
    shutil.copytree(SAMPLE_CAMPAIGN_DIR, root)
    toml = root / "campaign.toml"
    toml.write_text("".join(f'[[sites]]\nname = "{s}"\nfolder = "{s}"\n\n' for s in SITES), encoding="utf-8")
    return toml


@pytest.fixture(scope="module")
def first_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, str]:
    """One `uwmarl run` with no input (the bundled sample campaign); returns the output folder and what it printed."""
    out = tmp_path_factory.mktemp("run") / "demo"
    result = CliRunner().invoke(app, ["run", "-o", str(out), *FAST])
    assert result.exit_code == 0, result.output
    return out, result.stdout


def rerun(out: Path, *extra: str) -> dict[tuple[str, str], str]:
    result = CliRunner().invoke(app, ["run", "-o", str(out), *FAST, *extra])
    assert result.exit_code == 0, result.output
    return statuses(result.stdout)


def test_a_run_with_no_input_processes_every_sample_site_and_says_where_the_report_is(
    first_run: tuple[Path, str],
) -> None:
    out, printed = first_run
    done = statuses(printed)
    assert {site for site, _ in done} == set(SITES)
    for site in SITES:
        for stage in ("ingest", "grid", "train", "plan", "report"):
            assert done[(site, stage)] == "computed"
        assert done[(site, "sweep")] == "skipped"
    assert printed.strip().endswith(f"report: {out / 'index.html'}")


def test_every_artifact_of_every_site_exists(first_run: tuple[Path, str]) -> None:
    out, _ = first_run
    for site in SITES:
        c = out / site
        expected = [
            "manifest.json", "samples.parquet", "ingest.json",
            "grid/manifest.json", "grid/cells.parquet", "grid/grid.json", "grid/var.png",
            "train/manifest.json", "train/q_table.npy", "train/convergence.json", "train/learning_curve.png",
            "plan/manifest.json", "plan/assignment.json", "plan/rois.geojson", "plan/plan.png",
            "report/manifest.json", "report/index.html",
        ]  # fmt: skip
        missing = [name for name in expected if not (c / name).is_file()]
        assert not missing, f"{site}: {missing}"
    index = parse(out / "index.html")
    assert sorted(index.links) == sorted(f"{s}/report/index.html" for s in SITES)


def test_report_numbers_equal_the_artifacts(first_run: tuple[Path, str]) -> None:
    out, _ = first_run
    for site in SITES:
        c = out / site
        page = parse(c / "report" / "index.html")
        ingest = json.loads((c / "ingest.json").read_text())
        assert int(page.ids["samples-total"]) == ingest["samples"]
        assert {r[0] for r in body(page, "vehicles")} == set(ingest["vehicles"])
        doc = json.loads((c / "plan" / "assignment.json").read_text())
        rois = {int(r[0]): r for r in body(page, "rois")}
        assert set(rois) == {r["id"] for r in doc["rois"]} and rois
        for r in doc["rois"]:
            row = rois[r["id"]]
            assert row[1] == " ".join(f"({a},{b})" for a, b in r["cells"])
            assert shown(row[2], r["D_area_m2"]) and shown(row[3], r["Gamma_mean_reward"])
            assert shown(row[4], r["Lambda_priority"]) and int(row[5]) == r["slots"]
        routes = body(page, "routes")
        assert len(routes) == len(doc["routes"]) > 0
        for row, r in zip(routes, doc["routes"], strict=True):
            assert (row[0], int(row[1]), int(row[2])) == (r["vehicle"], r["roi"], r["waypoints"])
            assert (
                shown(row[3], r["travel_m"]) and shown(row[4], r["time_s"]) and shown(row[5], r["energy_wh"])
            )
        for href in page.links:
            assert (c / "report" / href).resolve().is_file(), href


def test_each_mission_visits_the_region_the_report_assigns_it(first_run: tuple[Path, str]) -> None:
    out, _ = first_run
    for site in SITES:
        c = out / site
        page = parse(c / "report" / "index.html")
        spec = load_grid(c).spec
        cells_of = {
            int(r[0]): {tuple(int(v) for v in m) for m in re.findall(r"\((\d+),(\d+)\)", r[1])}
            for r in body(page, "rois")
        }
        for row in body(page, "routes"):
            vehicle, roi, waypoints = row[0], int(row[1]), int(row[2])
            mission = read_mission(c / "plan" / f"{vehicle}.plan")
            # The cruise speed first and the way back to the start last; ideal comms never surfaces.
            speed, *cells, end = mission.items
            assert (speed.command, end.alt_m, len(cells)) == (178, 0.0, waypoints)
            lat = np.array([i.lat_deg for i in cells])
            lon = np.array([i.lon_deg for i in cells])
            rows, cols = spec.cell_of(*spec.to_xy(lat, lon))
            visited = set(zip(rows.tolist(), cols.tolist(), strict=True))
            assert visited <= cells_of[roi], f"{site}: {vehicle} leaves RoI {roi}: {visited - cells_of[roi]}"
            assigned = next(r for r in body(page, "rois") if int(r[0]) == roi)[6]
            assert vehicle in assigned.split(", ")


def test_second_run_with_unchanged_inputs_recomputes_nothing(first_run: tuple[Path, str]) -> None:
    out, _ = first_run
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    done = rerun(out)
    assert {s for (_, stage), s in done.items() if stage != "sweep"} == {"reused"}
    assert {p: p.read_bytes() for p in out.rglob("*") if p.is_file()} == before


def test_a_changed_parameter_recomputes_its_stage_and_the_later_ones_only(
    first_run: tuple[Path, str],
) -> None:
    out, _ = first_run
    done = rerun(out, "--roi", "variance>p50")
    for site in SITES:
        assert [done[(site, s)] for s in ("ingest", "grid", "train", "plan", "report")] == [
            "reused", "reused", "reused", "computed", "computed"
        ]  # fmt: skip
    done = rerun(out, "--roi", "variance>p50", "--agents", "3")
    for site in SITES:
        assert [done[(site, s)] for s in ("ingest", "grid", "train", "plan", "report")] == [
            "reused", "reused", "computed", "computed", "computed"
        ]  # fmt: skip


def test_the_bundled_sample_is_one_site_per_folder_planned_with_the_example_fleet() -> None:
    sites = sample_sites()
    assert [s.name for s in sites] == list(SITES)
    assert all(s.inputs == (SAMPLE_CAMPAIGN_DIR / s.name,) and s.fleet == SAMPLE_FLEET for s in sites)


def test_logs_without_a_fleet_skip_the_plan_and_the_report_says_so(cli: CliRunner, tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    shutil.copytree(SAMPLE_CAMPAIGN_DIR / "carnegie", logs)
    out = tmp_path / "lake"
    # The ingest flags reach the run's ingest as they would `uwmarl ingest`.
    ingest_flags = ["--tolerance-s", "0.5", "--water", "sea", "--csv-timezone", "Europe/Paris"]
    result = cli.invoke(app, ["run", str(logs), "-o", str(out), *FAST, *ingest_flags])
    assert result.exit_code == 0, result.output
    recorded = json.loads((out / "ingest.json").read_text())["parameters"]
    assert (recorded["tolerance_s"], recorded["water"], recorded["csv_timezone"]) == (0.5, "sea", "Europe/Paris")
    done = statuses(result.stdout)
    assert done[("lake", "plan")] == "skipped" and "plan    skipped (no fleet file)" in result.stdout
    assert done[("lake", "report")] == "computed" and not (out / "plan").exists()
    assert (
        "Not run: <code>uwmarl plan CAMPAIGN --fleet FLEET</code>"
        in (out / "report" / "index.html").read_text()
    )
    assert result.stdout.strip().endswith(f"report: {out / 'report' / 'index.html'}")


def test_ingest_flags_with_a_campaign_file_are_refused_naming_the_flag(cli: CliRunner, tmp_path: Path) -> None:
    result = cli.invoke(app, ["run", "--campaign", "c.toml", "--water", "sea", "-o", str(tmp_path / "o")])
    assert result.exit_code == 1
    assert result.stderr.strip() == "error: --campaign c.toml: give ingest options in the campaign file, not --water"


def test_logs_and_a_campaign_file_together_are_refused(cli: CliRunner, tmp_path: Path) -> None:
    result = cli.invoke(app, ["run", "x.tlog", "--campaign", "c.toml", "-o", str(tmp_path)])
    assert result.exit_code == 1
    assert result.stderr.strip() == "error: --campaign c.toml: give either a campaign file or logs, not both"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--water", "brackish"], "error: --water 'brackish': expected one of fresh, sea"),
        (["--rows", "0"], "error: --rows 0: must be at least 1"),
        (["--steps", "0"], "error: --steps 0: need 1 to 10,000,000 steps"),
        (
            ["--surface-every", "0"],
            "error: --surface-every 0.0: need a number of seconds > 0 and at most a year",
        ),
        (["--planner", "nope"], "error: --planner 'nope': expected one of paper, informative"),
        (["--sweep", "--sweep-steps", "0"], "error: --sweep-steps 0: need 1 to 10,000,000 steps"),
        (["--sweep", "--sweep-seeds", "0"], "error: --sweep-seeds 0: need at least 1"),
    ],
)
def test_a_refused_option_is_named_by_the_run_flag_that_gave_it(
    cli: CliRunner, tmp_path: Path, args: list[str], message: str
) -> None:
    result = cli.invoke(app, ["run", "x.tlog", "-o", str(tmp_path / "o"), *args])
    assert result.exit_code == 1
    assert result.stderr.startswith(message) and result.stderr.count("\n") == 1
    assert not (tmp_path / "o").exists()


def test_an_output_folder_uwmarl_did_not_write_is_left_alone(cli: CliRunner, tmp_path: Path) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("field notes")
    result = cli.invoke(app, ["run", str(SAMPLE_CAMPAIGN_DIR / "carnegie"), "-o", str(out), *FAST])
    assert result.exit_code == 1
    assert result.stderr.strip() == (
        f"error: {out}: folder holds files that uwmarl did not write; choose an empty or new folder"
    )
    assert [p.name for p in out.iterdir()] == ["notes.txt"]


def test_a_foreign_folder_keeps_its_index_when_a_campaign_of_sites_is_run_into_it(
    cli: CliRunner, campaign_file: Path, tmp_path: Path
) -> None:
    out = tmp_path / "season"
    out.mkdir()
    (out / "index.html").write_text("<p>my own index</p>")
    (out / "notes.txt").write_text("field notes")
    args = ["run", "--campaign", str(campaign_file), "-o", str(out), "--fleet", str(SAMPLE_FLEET), *FAST]
    result = cli.invoke(app, args)
    assert result.exit_code == 1
    assert result.stderr.strip() == (
        f"error: {out}: folder holds files that uwmarl did not write; choose an empty or new folder"
    )
    assert sorted(p.name for p in out.iterdir()) == ["index.html", "notes.txt"]
    assert (out / "index.html").read_text() == "<p>my own index</p>"


def test_a_campaign_of_sites_marks_its_output_as_uwmarls(first_run: tuple[Path, str]) -> None:
    out, _ = first_run
    recorded = json.loads((out / "manifest.json").read_text())
    assert recorded["tool"] == "uwmarl" and recorded["parameters"] == {"sites": list(SITES)}


def test_comms_options_reach_train_and_its_mission_clock_reaches_the_report(
    cli: CliRunner, tmp_path: Path
) -> None:
    out = tmp_path / "lake"
    args = ["run", str(SAMPLE_CAMPAIGN_DIR / "carnegie"), "-o", str(out), *FAST, "--comms", "underwater"]
    result = cli.invoke(app, [*args, "--surface-every", "30"])
    assert result.exit_code == 0, result.output
    clock = json.loads((out / "train" / "convergence.json").read_text())["mission_clock"]
    assert (clock["comms"], clock["surface_every_s"]) == ("underwater", 30.0) and clock["surfacings"] > 0
    page = parse(out / "report" / "index.html")
    assert [r[0] for r in body(page, "train-clock")] == list(clock["vehicles"])


def test_a_run_plans_with_the_default_planner_and_reports_its_routes(cli: CliRunner, tmp_path: Path) -> None:
    from uwmarl_cli.plan.options import DEFAULT_PLANNER

    out = tmp_path / "lake"
    args = ["run", str(SAMPLE_CAMPAIGN_DIR / "carnegie"), "-o", str(out), "--fleet", str(SAMPLE_FLEET)]
    result = cli.invoke(app, [*args, "--steps", "300"])
    assert result.exit_code == 0, result.output
    doc = json.loads((out / "plan" / "assignment.json").read_text())
    assert doc["planner"] == DEFAULT_PLANNER != "paper" and doc["rois"] == []
    routes = body(parse(out / "report" / "index.html"), "routes")
    assert [(r[0], int(r[2])) for r in routes] == [(r["vehicle"], r["waypoints"]) for r in doc["routes"]]
    assert all(
        r["waypoints"] > 0 and (out / "plan" / f"{r['vehicle']}.plan").is_file() for r in doc["routes"]
    )
