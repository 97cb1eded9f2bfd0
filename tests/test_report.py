"""The campaign report: self-contained, escaped, consistent with the artifacts, and it renders in Chromium."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from sealed import sealed_manifest
from test_run import body, parse, shown
from typer.testing import CliRunner

from uwmarl_cli.cli import app
from uwmarl_cli.grid import GridOptions, grid_campaign
from uwmarl_cli.ingest import ingest
from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR
from uwmarl_cli.marl.sweep import SweepConfig, sweep
from uwmarl_cli.marl.train import TrainConfig
from uwmarl_cli.plan.stage import PlanOptions
from uwmarl_cli.report import build_report
from uwmarl_cli.run import SAMPLE_FLEET, RunOptions, Site, run_pipeline

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
)  # fmt: skip
# Injected first into <head>: collects every error (scripts and failed resources, which do not
# bubble but are seen in the capture phase) and, once the page has loaded, writes whether each
# image decoded into the DOM that --dump-dom prints.
PROBE = """<script>
window.__errors = [];
addEventListener("error", function (e) {
  __errors.push(e.message || ("failed to load " + String((e.target && e.target.src) || "?").slice(0, 60)));
}, true);
addEventListener("load", function () {
  var images = Array.prototype.map.call(document.images, function (i) { return i.complete && i.naturalWidth > 0; });
  var out = document.createElement("pre");
  out.id = "probe";
  out.textContent = JSON.stringify({errors: __errors, images: images});
  document.body.appendChild(out);
});
</script>"""


@pytest.fixture(scope="session")
def chromium() -> Path:
    """Debian's Chromium, installed with apt when it is missing and we are root (as on CI)."""
    if not CHROMIUM.exists():
        if os.geteuid() != 0:
            pytest.fail(f"{CHROMIUM} is missing and only root can install it: apt-get install -y chromium")
        env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
        subprocess.run(["apt-get", "update", "-q"], check=True, env=env, capture_output=True)
        subprocess.run(
            ["apt-get", "install", "-y", "-q", "chromium"], check=True, env=env, capture_output=True
        )
    return CHROMIUM


def render(chromium: Path, page: Path, tmp: Path) -> dict[str, list[object]]:
    """Load `page` (with the probe) in headless Chromium; return the probe's errors and images."""
    probed = page.with_name(f"probed-{page.name}")
    probed.write_text(
        page.read_text(encoding="utf-8").replace("<head>", "<head>" + PROBE, 1), encoding="utf-8"
    )
    done = subprocess.run(
        [str(chromium), *CHROMIUM_FLAGS, f"--user-data-dir={tmp / 'chromium-profile'}",
         "--virtual-time-budget=20000", "--dump-dom", probed.as_uri()],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    found = re.search(r'<pre id="probe">(.*?)</pre>', done.stdout, re.DOTALL)
    assert found, f"the page never finished loading: {done.stderr[-2000:]}"
    result: dict[str, list[object]] = json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    return result


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One sample site run through every stage, the parameter study included (small), vehicles surfacing to talk."""
    logs = tmp_path_factory.mktemp("logs") / "raritan"
    shutil.copytree(SAMPLE_CAMPAIGN_DIR / "raritan", logs)
    out = tmp_path_factory.mktemp("campaign") / "raritan"
    options = RunOptions(
        train=TrainConfig(steps=300, comms="underwater", surface_every_s=30.0),
        sweep=SweepConfig(
            agents=(1, 5), a_half=(50.0, 200.0), t_half=(50.0, 200.0), seeds=2, steps=400,
            comms="underwater", surface_every=(20.0, 60.0),
        ),
        plan=PlanOptions(planner="paper", steps=300, comms="underwater", surface_every_s=30.0),
    )  # fmt: skip
    run_pipeline([Site("raritan", (logs,), SAMPLE_FLEET)], out, options)
    return out


def test_report_loads_in_chromium_without_errors_and_every_image_decodes(
    chromium: Path, campaign: Path, tmp_path: Path
) -> None:
    page = campaign / "report" / "index.html"
    images = len(re.findall(r"<img ", page.read_text(encoding="utf-8")))
    result = render(chromium, page, tmp_path)
    assert result["errors"] == []
    assert len(result["images"]) == images >= 10
    assert all(result["images"])


def test_the_browser_check_catches_an_image_that_does_not_decode(chromium: Path, tmp_path: Path) -> None:
    page = tmp_path / "broken.html"
    page.write_text(
        '<!DOCTYPE html><html><head></head><body><img src="data:image/png;base64,AAAA"></body></html>'
    )
    result = render(chromium, page, tmp_path)
    assert result["images"] == [False]


def test_report_is_self_contained(campaign: Path) -> None:
    text = (campaign / "report" / "index.html").read_text(encoding="utf-8")
    sources = re.findall(r'src="([^"]*)"', text)
    assert sources and all(s.startswith("data:image/png;base64,") for s in sources)
    markup = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "", text)
    assert "<script" not in markup and "<link" not in markup and "http" not in markup


def test_findings_table_carries_the_verdicts_of_findings_md(campaign: Path) -> None:
    page = parse(campaign / "report" / "index.html")
    verdicts = re.findall(r"- Verdict: \*\*(.+?)\*\*\.", (campaign / "sweep" / "findings.md").read_text())
    rows = body(page, "findings")
    assert [r[2] for r in rows] == verdicts and len(rows) == 7


def test_provenance_lists_each_stage_inputs_with_their_hashes(campaign: Path) -> None:
    page = parse(campaign / "report" / "index.html")
    for stage in ("ingest", "grid", "train", "sweep", "plan"):
        folder = campaign if stage == "ingest" else campaign / stage
        recorded = json.loads((folder / "manifest.json").read_text())["inputs"]
        assert [(r[0], r[2]) for r in body(page, f"inputs-{stage}")] == [
            (i["path"], i["sha256"]) for i in recorded
        ]


def test_text_from_the_logs_is_escaped(campaign: Path, tmp_path: Path) -> None:
    copy = tmp_path / "hostile"
    shutil.copytree(campaign, copy)
    report = json.loads((copy / "ingest.json").read_text())
    report["warnings"] = ['<script>alert("x")</script> & <img src=x onerror=alert(1)>']
    (copy / "ingest.json").write_text(json.dumps(report))
    text = build_report(copy).read_text(encoding="utf-8")
    assert "<script>" not in text and "<img src=x" not in text
    assert (
        "&lt;script&gt;alert(&quot;x&quot;)&lt;/script&gt; &amp; &lt;img src=x onerror=alert(1)&gt;" in text
    )


def test_stages_not_run_are_named_with_the_command_that_runs_them(tmp_path: Path) -> None:
    out = tmp_path / "only-ingest"
    ingest([SAMPLE_CAMPAIGN_DIR / "carnegie"], out)
    text = build_report(out).read_text(encoding="utf-8")
    for command in ("uwmarl grid CAMPAIGN", "uwmarl train CAMPAIGN", "uwmarl plan CAMPAIGN --fleet FLEET"):
        assert f"Not run: <code>{command}</code>" in text


def test_report_command_without_an_ingest_says_what_is_missing(cli: CliRunner, tmp_path: Path) -> None:
    result = cli.invoke(app, ["report", str(tmp_path)])
    assert result.exit_code == 1
    assert result.stderr.strip() == f"error: {tmp_path / 'ingest.json'}: not found; run `uwmarl ingest` first"


def test_stages_whose_inputs_changed_since_they_ran_are_marked_out_of_date(
    campaign: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "regridded"
    shutil.copytree(campaign, copy)
    assert 'id="stale-' not in build_report(copy).read_text(encoding="utf-8")
    grid_campaign(copy, GridOptions(rows=2, cols=2))
    page = build_report(copy).read_text(encoding="utf-8")
    stale = set(re.findall(r'id="stale-(\w+)"', page))
    assert stale == {"train", "sweep", "plan"}
    assert "Out of date: grid/cells.parquet, grid/grid.json changed since this stage ran" in page


def set_key(*path: str | int, value: object) -> Callable[[Any], None]:
    """An edit that sets the key at `path` (object keys and list indexes) to `value`."""

    def change(doc: Any) -> None:
        for key in path[:-1]:
            doc = doc[key]
        doc[path[-1]] = value

    return change


def delete_key(*path: str | int) -> Callable[[Any], None]:
    def change(doc: Any) -> None:
        for key in path[:-1]:
            doc = doc[key]
        del doc[path[-1]]

    return change


@pytest.mark.parametrize(
    ("file", "change", "message"),
    [
        ("ingest.json", set_key("files", 0, "report", value=None), "files[0].report is null; expected an object"),
        ("ingest.json", delete_key("samples"), "samples is missing; expected a whole number of at least 0"),
        ("ingest.json", set_key("warnings", value="oops"), 'warnings is "oops"; expected a list of strings'),
        ("grid/grid.json", delete_key("samples"), "samples is missing; expected an object"),
        ("grid/grid.json", set_key("spec", "rows", value="4"), 'spec.rows is "4"; expected a whole number'),
        ("grid/grid.json", set_key("spec", "crs", value="EPSG:9999999"), "spec.crs is \"EPSG:9999999\"; expected"),
        ("grid/manifest.json", set_key("inputs", 0, "sha256", value=5), "inputs[0].sha256 is 5; expected a string"),
        ("train/convergence.json", set_key("manifest", "parameters", value=None),
         "manifest.parameters is null; expected an object"),
        ("sweep/manifest.json", set_key("parameters", "agents", value="many"),
         "sweep manifest parameters unreadable"),
        ("plan/assignment.json", set_key("mode", value="best"), "assignments.best is missing; expected an object"),
        ("plan/assignment.json", set_key("rois", 0, "cells", value=[[1]]),
         "rois[0].cells is [[1]]; expected a list of [row, col]"),
    ],
)  # fmt: skip
def test_a_hand_edited_artifact_is_one_error_line_naming_the_file_and_key(
    cli: CliRunner, campaign: Path, tmp_path: Path, file: str, change: Callable[[Any], None], message: str
) -> None:
    copy = tmp_path / "edited"
    shutil.copytree(campaign, copy)
    path = copy / file
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))
    result = cli.invoke(app, ["report", str(copy)])
    assert result.exit_code == 1
    assert result.stderr.startswith(f"error: {path}: ") and message in result.stderr
    assert result.stderr.count("\n") == 1


def test_the_report_records_exactly_the_manifest_a_run_expects(campaign: Path, tmp_path: Path) -> None:
    from uwmarl_cli import manifest
    from uwmarl_cli.report import expected_manifest

    copy = tmp_path / "again"
    shutil.copytree(campaign, copy)
    build_report(copy)
    assert sealed_manifest(copy / "report") == expected_manifest(copy)
    (copy / "grid" / "var.png").write_bytes(b"changed")
    assert manifest.read(copy / "report") != expected_manifest(copy)


def test_the_mission_clock_of_train_shows_each_vehicles_time_as_convergence_json_records_it(
    campaign: Path,
) -> None:
    page = parse(campaign / "report" / "index.html")
    clock = json.loads((campaign / "train" / "convergence.json").read_text())["mission_clock"]
    assert shown(page.ids["train-mission-s"], clock["mission_s"])
    rows = body(page, "train-clock")
    assert [r[0] for r in rows] == list(clock["vehicles"]) and len(rows) == 5
    for row, parts in zip(rows, clock["vehicles"].values(), strict=True):
        recorded = [parts[f"{p}_s"] for p in ("moving", "sampling", "surfacing", "channel")] + [
            parts["total_s"]
        ]
        assert all(shown(text, value) for text, value in zip(row[1:], recorded, strict=True))


def test_the_cost_of_the_communication_constraint_is_shown_for_every_setting_and_vehicle_count(
    campaign: Path,
) -> None:
    import pandas as pd

    page = parse(campaign / "report" / "index.html")
    runs = pd.read_parquet(campaign / "sweep" / "comms_runs.parquet")
    rows = body(page, "comms-cost")
    settings = runs.groupby(["comms", "surface_every_s", "agents"], dropna=False)
    assert len(rows) == settings.ngroups == 3 * 2  # ideal and two intervals, 1 and 5 vehicles
    for row, ((mode, _, agents), group) in zip(rows, settings, strict=True):
        assert row[0].startswith(mode) and int(row[1]) == agents
        assert int(row[6]) == int(group["policy_steps"].isna().sum())
        steps = group["policy_steps"].dropna()
        assert row[2] == "nan" if steps.empty else shown(row[2], float(steps.median()))
    text = (campaign / "report" / "index.html").read_text(encoding="utf-8")
    start = text.index("<h3>What the communication constraint (underwater) costs</h3>")
    section = text[start : text.index("<h2>", start)]
    captions = re.findall(r"<figcaption>([^<]+)</figcaption>", section)
    pngs = sorted(p.stem.replace("_", " ") for p in (campaign / "sweep").glob("*.png"))
    assert (
        captions == [c for c in pngs if c.startswith("comms ") or c == "time breakdown"]
        and len(captions) == 5
    )


def test_a_study_without_a_communication_constraint_has_no_cost_section(
    campaign: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "ideal"
    shutil.copytree(campaign, copy)
    sweep(copy, SweepConfig(agents=(1, 5), a_half=(200.0,), t_half=(200.0,), seeds=1, steps=200))
    text = build_report(copy).read_text(encoding="utf-8")
    assert 'id="comms-cost"' not in text and "What the communication constraint" not in text
    assert "<figcaption>comms " not in text


def test_each_planned_route_shows_its_mission_clock_as_assignment_json_records_it(campaign: Path) -> None:
    page = parse(campaign / "report" / "index.html")
    doc = json.loads((campaign / "plan" / "assignment.json").read_text())
    rows = body(page, "plan-clock")
    assert len(rows) == len(doc["routes"]) > 0
    for row, route in zip(rows, doc["routes"], strict=True):
        assert (row[0], int(row[1])) == (route["vehicle"], route["roi"])
        clock = route["mission_clock"]
        recorded = [clock[f"{p}_s"] for p in ("moving", "sampling", "surfacing", "channel")]
        recorded += [clock["total_s"], route["energy_wh"]]
        assert all(shown(text, value) for text, value in zip(row[2:8], recorded, strict=True))
        assert row[8] == ("yes" if route["within_usable_energy"] else "no")
    text = (campaign / "report" / "index.html").read_text(encoding="utf-8")
    assert f"comms {doc['comms']['comms']}" in text and doc["comms"]["comms"] == "underwater"


def test_a_plan_without_a_mission_clock_shows_no_clock_table(campaign: Path, tmp_path: Path) -> None:
    copy = tmp_path / "older-plan"
    shutil.copytree(campaign, copy)
    path = copy / "plan" / "assignment.json"
    doc = json.loads(path.read_text())
    for route in doc["routes"]:
        del route["mission_clock"]
    path.write_text(json.dumps(doc))
    text = build_report(copy).read_text(encoding="utf-8")
    assert 'id="plan-clock"' not in text and 'id="routes"' in text
