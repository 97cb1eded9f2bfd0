"""The campaign report: self-contained, escaped, consistent with the artifacts, and it renders in Chromium."""

from __future__ import annotations

import html
import json
import re
import shutil
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from common import body, parse, sealed_manifest, shown
from typer.testing import CliRunner

from uwmarl_cli.cli import app
from uwmarl_cli.grid import GridOptions, grid_campaign
from uwmarl_cli.ingest import ingest
from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR
from uwmarl_cli.marl.options import SweepOptions, TrainOptions
from uwmarl_cli.marl.sweep import sweep
from uwmarl_cli.plan.options import PlanOptions
from uwmarl_cli.report import build_report
from uwmarl_cli.run import SAMPLE_FLEET, RunOptions, Site, run_pipeline

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_FLAGS = (
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
)  # fmt: skip
#: The width a page is checked at: a laptop's browser window.
PAGE_WIDTH_PX = 1280
# Injected first into <head>: collects every error (scripts and failed resources, which do not
# bubble but are seen in the capture phase) and, once the page has loaded, writes into the DOM
# that --dump-dom prints whether each image decoded, which elements reach past the page's width,
# the first section and the text of the summary block.
PROBE = """<script>
window.__errors = [];
addEventListener("error", function (e) {
  __errors.push(e.message || ("failed to load " + String((e.target && e.target.src) || "?").slice(0, 60)));
}, true);
addEventListener("load", function () {
  var images = Array.prototype.map.call(document.images, function (i) { return i.complete && i.naturalWidth > 0; });
  var width = document.documentElement.clientWidth;
  var wide = Array.prototype.filter.call(document.body.querySelectorAll("*"), function (e) {
    return e.getBoundingClientRect().right > width + 0.5;
  }).map(function (e) { return e.tagName.toLowerCase() + (e.id ? "#" + e.id : ""); });
  var first = document.querySelector("body > section, body section");
  var summary = document.getElementById("summary");
  var out = document.createElement("pre");
  out.id = "probe";
  out.textContent = JSON.stringify({
    errors: __errors, images: images, width: width, scroll_width: document.documentElement.scrollWidth,
    wide: wide, first_section: first ? first.id : null, summary: summary ? summary.innerText : null
  });
  document.body.appendChild(out);
});
</script>"""


def seconds(text: str) -> int:
    """A duration as the page shows it (h:mm:ss) in seconds."""
    hours, minutes, secs = (int(part) for part in text.split(":"))
    return 3600 * hours + 60 * minutes + secs


def shown_duration(text: str, value: float) -> bool:
    """A duration as the page shows it equals the artifact's seconds, to the second."""
    return abs(seconds(text) - value) <= 0.5


@pytest.fixture(scope="session")
def chromium() -> Path:
    """Debian's Chromium, which the project's set-up (`make test`) installs; a test never installs it."""
    if not CHROMIUM.exists():
        pytest.fail(f"{CHROMIUM} is missing: `make test` installs it (as root: apt-get install -y chromium)")
    return CHROMIUM


def render(chromium: Path, page: Path, tmp: Path) -> dict[str, Any]:
    """Load `page` (with the probe) in headless Chromium at 1280 px wide; return what the probe found."""
    probed = page.with_name(f"probed-{page.name}")
    probed.write_text(
        page.read_text(encoding="utf-8").replace("<head>", "<head>" + PROBE, 1), encoding="utf-8"
    )
    try:
        done = subprocess.run(
            [str(chromium), *CHROMIUM_FLAGS, f"--user-data-dir={tmp / 'chromium-profile'}",
             f"--window-size={PAGE_WIDTH_PX},1000", "--hide-scrollbars", "--virtual-time-budget=20000",
             "--dump-dom", probed.as_uri()],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    finally:
        probed.unlink()
    found = re.search(r'<pre id="probe">(.*?)</pre>', done.stdout, re.DOTALL)
    assert found, f"the page never finished loading: {done.stderr[-2000:]}"
    result: dict[str, Any] = json.loads(html.unescape(found.group(1)))
    return result


@pytest.fixture(scope="module")
def season(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two sample sites run through every stage into one folder with an index page; the parameter study
    included (small), vehicles surfacing to talk."""
    out = tmp_path_factory.mktemp("season")
    sites = []
    for name in ("raritan", "carnegie"):
        logs = tmp_path_factory.mktemp("logs") / name
        shutil.copytree(SAMPLE_CAMPAIGN_DIR / name, logs)
        sites.append(Site(name, (logs,), SAMPLE_FLEET))
    options = RunOptions(
        train=TrainOptions(steps=300, comms="underwater", surface_every_s=30.0),
        sweep=SweepOptions(
            agents=(1, 5), a_half=(50.0, 200.0), t_half=(50.0, 200.0), seeds=2, steps=400,
            comms="underwater", surface_every=(20.0, 60.0),
        ),
        plan=PlanOptions(planner="paper", steps=300, comms="underwater", surface_every_s=30.0),
    )  # fmt: skip
    run_pipeline(sites, out, options)
    return out


@pytest.fixture(scope="module")
def campaign(season: Path) -> Path:
    """One site of the season."""
    return season / "raritan"


def mission_files(campaign: Path) -> list[str]:
    """The mission files the plan wrote."""
    return sorted(p.name for p in (campaign / "plan").iterdir() if p.suffix in (".plan", ".waypoints"))


@pytest.mark.slow
@pytest.mark.parametrize("page", ["raritan/report/index.html", "carnegie/report/index.html", "index.html"])
def test_every_page_renders_at_laptop_width_with_its_summary_first(
    chromium: Path, season: Path, tmp_path: Path, page: str
) -> None:
    path = season / page
    images = len(re.findall(r"<img ", path.read_text(encoding="utf-8")))
    result = render(chromium, path, tmp_path)
    assert result["errors"] == []
    assert len(result["images"]) == images >= (10 if page != "index.html" else 2)
    assert all(result["images"])
    assert result["width"] <= PAGE_WIDTH_PX and result["scroll_width"] == result["width"]
    assert result["wide"] == []
    assert result["first_section"] == "summary"
    if page != "index.html":
        files = mission_files(season / Path(page).parts[0])
        assert files and all(f in result["summary"] for f in files)


def test_a_page_without_a_plan_of_a_real_log_renders_with_its_summary_first(
    chromium: Path, real_logs: Path, tmp_path: Path
) -> None:
    real = real_campaign(real_logs, tmp_path)
    build_report(real)
    result = render(chromium, real / "report" / "index.html", tmp_path)
    assert result["errors"] == [] and len(result["images"]) == 4 and all(result["images"])
    assert result["wide"] == [] and result["first_section"] == "summary"
    assert "No plan yet" in result["summary"] and "mostly unobserved" in result["summary"]


def test_the_browser_check_catches_an_image_that_does_not_decode_and_a_page_too_wide(
    chromium: Path, tmp_path: Path
) -> None:
    page = tmp_path / "broken.html"
    page.write_text(
        '<!DOCTYPE html><html><head></head><body><img src="data:image/png;base64,AAAA">'
        '<table id="wide"><tr><td><div style="width: 2000px">x</div></td></tr></table></body></html>'
    )
    result = render(chromium, page, tmp_path)
    assert result["images"] == [False]
    assert "table#wide" in result["wide"] and result["scroll_width"] > result["width"]
    assert result["first_section"] is None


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
    cli: CliRunner, campaign: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "regridded"
    shutil.copytree(campaign, copy)
    assert 'id="stale-' not in build_report(copy).read_text(encoding="utf-8")
    grid_campaign(copy, GridOptions(rows=2, cols=2))
    page = build_report(copy).read_text(encoding="utf-8")
    stale = set(re.findall(r'id="stale-(\w+)"', page))
    assert stale == {"train", "sweep", "plan"}
    assert "Out of date: grid/cells.parquet, grid/grid.json changed since this stage ran" in page
    summary = page[page.index('<section id="summary">') : page.index("</section>")]
    for stage in ("train", "sweep", "plan"):
        assert f"{stage} is out of date: grid/cells.parquet, grid/grid.json changed since it ran" in summary
    printed = cli.invoke(app, ["report", str(copy)]).stderr
    assert [line.split(" is out of date")[0] for line in printed.splitlines() if "out of date" in line] == [
        "warning: train", "warning: sweep", "warning: plan"
    ]  # fmt: skip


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
        ("ingest.json", delete_key("samples"), "samples is missing; expected a whole number; run `uwmarl ingest` first"),
        ("ingest.json", set_key("warnings", value="oops"), 'warnings is "oops"; expected a list;'),
        ("grid/grid.json", delete_key("samples"), "samples is missing; expected an object"),
        ("grid/grid.json", set_key("spec", "rows", value="4"), 'spec.rows is "4"; expected a whole number'),
        ("grid/grid.json", set_key("spec", "crs", value="EPSG:9999999"), "spec.crs is \"EPSG:9999999\"; expected"),
        ("grid/manifest.json", set_key("inputs", 0, "sha256", value=5), "inputs[0].sha256 is 5; expected a string"),
        ("train/convergence.json", set_key("manifest", "parameters", value=None),
         "manifest.parameters is null; expected an object"),
        ("sweep/manifest.json", set_key("parameters", "agents", value="many"),
         "sweep manifest parameters unreadable"),
        ("plan/assignment.json", set_key("mode", value="best"), "mode is 'best', not one of the assignments"),
        ("plan/assignment.json", set_key("rois", 0, "cells", value=[[1]]),
         "rois[0].cells[0] is [1]; expected a list of 2 values"),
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
    assert sealed_manifest(copy / "report") == expected_manifest(copy).as_read()
    (copy / "grid" / "var.png").write_bytes(b"changed")
    assert manifest.read(copy / "report").unsealed() != expected_manifest(copy).as_read()


def test_the_mission_clock_of_train_shows_each_vehicles_time_as_convergence_json_records_it(
    campaign: Path,
) -> None:
    page = parse(campaign / "report" / "index.html")
    clock = json.loads((campaign / "train" / "convergence.json").read_text())["mission_clock"]
    assert shown_duration(page.ids["train-mission-s"], clock["mission_s"])
    rows = body(page, "train-clock")
    assert [r[0] for r in rows] == list(clock["vehicles"]) and len(rows) == 5
    for row, parts in zip(rows, clock["vehicles"].values(), strict=True):
        recorded = [parts[f"{p}_s"] for p in ("moving", "sampling", "surfacing", "channel")] + [
            parts["total_s"]
        ]
        assert all(shown_duration(text, value) for text, value in zip(row[1:], recorded, strict=True))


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
    captions = re.findall(r"<figcaption><b>([^<]+)</b>\. ([^<]+)</figcaption>", section)
    pngs = [
        p
        for p in (campaign / "sweep").glob("*.png")
        if p.stem.startswith("comms_") or p.stem == "time_breakdown"
    ]
    assert len(captions) == len(pngs) == 5 and len(section.split("<figure")) == 6
    assert all(title and look for title, look in captions)


def test_a_study_without_a_communication_constraint_has_no_cost_section(
    campaign: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "ideal"
    shutil.copytree(campaign, copy)
    sweep(copy, SweepOptions(agents=(1, 5), a_half=(200.0,), t_half=(200.0,), seeds=1, steps=200))
    text = build_report(copy).read_text(encoding="utf-8")
    assert 'id="comms-cost"' not in text and "What the communication constraint" not in text
    assert "Cost of the communication constraint" not in text


def test_each_planned_route_shows_its_mission_clock_as_assignment_json_records_it(campaign: Path) -> None:
    page = parse(campaign / "report" / "index.html")
    doc = json.loads((campaign / "plan" / "assignment.json").read_text())
    rows = body(page, "plan-clock")
    assert len(rows) == len(doc["routes"]) > 0
    for row, route in zip(rows, doc["routes"], strict=True):
        assert (row[0], int(row[1])) == (route["vehicle"], route["roi"])
        clock = route["mission_clock"]
        recorded = [clock[f"{p}_s"] for p in ("moving", "sampling", "surfacing", "channel", "total")]
        assert all(shown_duration(text, value) for text, value in zip(row[2:7], recorded, strict=True))
        assert row[7].endswith(" Wh") and abs(float(row[7][:-3]) - route["energy_wh"]) <= 0.05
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


def edited(campaign: Path, tmp_path: Path, file: str, change: Callable[[Any], None]) -> Path:
    """A copy of `campaign` with the JSON artifact `file` changed by `change`."""
    copy = tmp_path / "edited"
    shutil.copytree(campaign, copy)
    path = copy / file
    doc = json.loads(path.read_text())
    change(doc)
    path.write_text(json.dumps(doc))
    return copy


def summary_html(page: str) -> str:
    """The summary block of a page, its character references resolved."""
    return html.unescape(page[page.index('<section id="summary">') : page.index("</section>")])


def test_the_summary_gives_each_vehicles_mission_files_and_what_the_plan_says_they_cost(
    campaign: Path,
) -> None:
    from uwmarl_cli.mission import read_mission

    text = (campaign / "report" / "index.html").read_text(encoding="utf-8")
    assert text.index('<section id="summary">') < text.index(
        "<section", text.index('<section id="summary">') + 1
    )
    page = parse(campaign / "report" / "index.html")
    doc = json.loads((campaign / "plan" / "assignment.json").read_text())
    usable = {v["id"]: v["usable_energy_wh"] for v in doc["vehicles"]}
    rows = body(page, "missions")
    routes = sorted(doc["routes"], key=lambda r: r["vehicle"])
    assert [r[0] for r in rows] == [r["vehicle"] for r in routes] and len(rows) == 2
    for row, route in zip(rows, routes, strict=True):
        vehicle = route["vehicle"]
        mission = read_mission(campaign / "plan" / f"{vehicle}.plan")
        assert row[1] == f"{vehicle}.plan {vehicle}.waypoints"
        assert (int(row[2]), int(row[3])) == (route["roi"], len(mission.items))
        assert shown_duration(row[4], route["time_s"])
        energy, share = re.fullmatch(r"([\d.]+) Wh \(([\d.]+) % of usable\)", row[5]).groups()  # type: ignore[union-attr]
        assert abs(float(energy) - route["energy_wh"]) <= 0.05
        assert abs(float(share) - 100 * route["energy_wh"] / usable[vehicle]) <= 0.05
        depths = {round(-i.alt_m, 2) + 0.0 for i in mission.items if i.positional}  # + 0.0: the surface is 0, not -0
        assert row[6] == " to ".join(f"{d:.2f} m" for d in sorted(depths))
    assert {f"../plan/{r['vehicle']}{s}" for r in routes for s in (".plan", ".waypoints")} <= set(page.links)


def test_regions_left_without_a_vehicle_say_why_preferring_the_reason_the_plan_recorded(
    campaign: Path, tmp_path: Path
) -> None:
    doc = json.loads((campaign / "plan" / "assignment.json").read_text())
    left = doc["rois"][-1]["id"]

    def unserved(reason: str | None) -> Callable[[Any], None]:
        def change(d: Any) -> None:
            d["routes"] = [r for r in d["routes"] if r["roi"] != left]
            for decision in d["assignments"][d["mode"]]["decisions"]:
                if decision["roi"] == left:
                    decision.update(roi=None, decision="unassigned", reason="battery below its reserve")
            d["unassigned"] = [{"roi": left, "reason": reason}] if reason else []

        return change

    inferred = summary_html(build_report(edited(campaign, tmp_path / "a", "plan/assignment.json", unserved(None)))
                            .read_text("utf-8"))  # fmt: skip
    assert f"region {left} (priority " in inferred
    recorded = summary_html(
        build_report(edited(campaign, tmp_path / "b", "plan/assignment.json", unserved("no vehicle in reach")))
        .read_text("utf-8")
    )
    assert f"region {left} (priority " in recorded
    assert "no vehicle in reach" in recorded and "no vehicle in reach" not in inferred


def test_a_vehicle_the_plan_sends_nowhere_is_listed_with_the_reason(campaign: Path, tmp_path: Path) -> None:
    def idle(doc: Any) -> None:
        route = doc["routes"].pop(0)
        for decision in doc["assignments"][doc["mode"]]["decisions"]:
            if decision["vehicle"] == route["vehicle"]:
                decision.update(roi=None, decision="unassigned", reason="battery below its reserve")
        self_idle.append(route["vehicle"])

    self_idle: list[str] = []
    copy = edited(campaign, tmp_path, "plan/assignment.json", idle)
    text = summary_html(build_report(copy).read_text(encoding="utf-8"))
    assert f"<li>{self_idle[0]}: battery below its reserve</li>" in text
    # Its files are still in the folder: the summary names them apart rather than hide them.
    assert 'id="other-missions"' in text and f"{self_idle[0]}.plan" in text


def test_synthetic_logs_are_a_warning_and_a_real_log_is_not(
    campaign: Path, real_logs: Path, tmp_path: Path
) -> None:
    from uwmarl_cli.report import read_summary

    alerts = read_summary(campaign).alerts
    # The sample site's 2 m cells are also finer than a GPS fix supports: the grid's warning.
    assert [a.kind for a in alerts] == ["synthetic", "grid"]
    assert "finer than the positions support" in alerts[1].text
    assert "synthetic data: 2 of 2 log(s) were made by a simulator" in summary_html(
        (campaign / "report" / "index.html").read_text(encoding="utf-8")
    )
    real = real_campaign(real_logs, tmp_path)
    assert "synthetic" not in [a.kind for a in read_summary(real).alerts]


def real_campaign(real_logs: Path, tmp_path: Path) -> Path:
    """A real ArduSub log ingested and gridded: most cells of its default grid are unobserved."""
    out = tmp_path / "real"
    ingest([real_logs / "ardusub-small.tlog"], out)
    grid_campaign(out, GridOptions())
    return out


def test_a_mostly_unobserved_map_is_a_warning_on_the_page_and_the_terminal(
    cli: CliRunner, real_logs: Path, tmp_path: Path
) -> None:
    real = real_campaign(real_logs, tmp_path)
    result = cli.invoke(app, ["report", str(real)])
    assert result.exit_code == 0, result.output
    warning = "warning: mostly unobserved: 12 of 16 cells (75 %) have fewer than 5 samples"
    assert result.stderr.startswith(warning)
    assert "no plan yet: `uwmarl plan CAMPAIGN --fleet FLEET` writes the missions" in result.stdout
    page = (real / "report" / "index.html").read_text(encoding="utf-8")
    assert warning.removeprefix("warning: ") in summary_html(page) and 'id="plan-missing"' in page


def test_a_flat_reward_map_is_one_whose_cells_differ_by_sampling_noise_alone() -> None:
    from uwmarl_cli.report.checks import reward_map_is_flat

    rng = np.random.default_rng(0)
    count = np.full(16, 200)
    noise = rng.chisquare(count - 1) / (count - 1) * 0.01  # one true variance, 200 readings a cell
    assert reward_map_is_flat(noise, count)
    patch = noise.copy()
    patch[5] *= 1.8
    assert not reward_map_is_flat(patch, count)
    assert not reward_map_is_flat(
        np.array([0.01, np.nan]), np.array([200, 2])
    )  # one cell: nothing to compare


def test_a_flat_map_and_cells_finer_than_the_vehicles_locate_are_warnings(
    campaign: Path, tmp_path: Path
) -> None:
    import pandas as pd

    copy = edited(campaign, tmp_path, "plan/assignment.json",
                  lambda doc: [v.update(position_accuracy_m=3.0) for v in doc["vehicles"]])  # fmt: skip
    cells = pd.read_parquet(copy / "grid" / "cells.parquet")
    cells["var"] = 0.0012
    cells.to_parquet(copy / "grid" / "cells.parquet")
    text = summary_html(build_report(copy).read_text(encoding="utf-8"))
    assert "flat reward map: no cell's variance stands out" in text
    assert "cells below positioning accuracy: cells of 2.00 m × 2.00 m are finer than the vehicles can locate " \
           "themselves (sys1 ±3.00 m, sys2 ±3.00 m); the data support cells of about 3.00 m" in text  # fmt: skip
    assert "grid is out of date" not in text  # the grid's own inputs did not change


def test_warnings_a_stage_records_reach_the_summary(campaign: Path, tmp_path: Path) -> None:
    copy = edited(campaign, tmp_path, "grid/grid.json", set_key("warnings", value=["cells finer than GPS"]))
    assert '<li class="warn">cells finer than GPS</li>' in summary_html(build_report(copy).read_text("utf-8"))


def test_an_evaluation_in_the_campaign_is_shown_and_its_verdicts_summarised(
    cli: CliRunner, campaign: Path, tmp_path: Path
) -> None:
    copy = tmp_path / "evaluated"
    shutil.copytree(campaign, copy)
    (copy / "evaluate").mkdir()
    verdict = "uwmarl vs lawnmower at 1× budget: variability RMSE ratio 0.83 [0.74–0.95] — better"
    (copy / "evaluate" / "summary.md").write_text(
        f"# Evaluation\n\nSame mission time for every method.\n\n## river-200m\n\n| method | ratio |\n|---|---|\n"
        f"| uwmarl | 0.83 |\n\n- {verdict}\n- <b>not markup</b>\n",
        encoding="utf-8",
    )
    shutil.copy(campaign / "grid" / "var.png", copy / "evaluate" / "rmse_vs_budget.png")
    result = cli.invoke(app, ["report", str(copy)])
    assert result.exit_code == 0, result.output
    assert f"  evaluation: {verdict}" in result.stdout
    page = (copy / "report" / "index.html").read_text(encoding="utf-8")
    assert f"<li>{verdict}</li>" in summary_html(page)
    start = page.index('<section id="evaluation">')
    section = page[start : page.index("</section>", start)]
    assert "<h3>Evaluation</h3>" in section and "<td>uwmarl</td><td>0.83</td>" in section
    assert (
        "&lt;b&gt;not markup&lt;/b&gt;" in section
        and "<figcaption><b>rmse vs budget</b>. Error of the reconstructed map" in section
    )
    assert 'id="evaluation"' not in (campaign / "report" / "index.html").read_text(encoding="utf-8")


def test_quality_flag_counts_ingest_records_are_tabled(campaign: Path, tmp_path: Path) -> None:
    copy = edited(
        campaign,
        tmp_path,
        "ingest.json",
        set_key("qc", value={"temperature_c": {"good": 3000, "suspect": 68}}),
    )
    page = parse(build_report(copy))
    assert body(page, "qc") == [
        ["all samples temperature_c", "good", "3000"],
        ["all samples temperature_c", "suspect", "68"],
    ]
    # As ingest recorded it: every sample of the sample site passed QC.
    samples = json.loads((campaign / "ingest.json").read_text())["samples"]
    assert body(parse(campaign / "report" / "index.html"), "qc") == [["all samples temperature_c", "good", str(samples)]]


def test_the_index_shows_each_sites_dates_vehicles_warnings_and_a_thumbnail_and_links_both_ways(
    season: Path,
) -> None:
    index = parse(season / "index.html")
    rows = body(index, "sites")
    assert [r[0] for r in rows] == ["raritan", "carnegie"]
    for row, site in zip(rows, ("raritan", "carnegie"), strict=True):
        ingest_doc = json.loads((season / site / "ingest.json").read_text())
        assert row[1].startswith("2019-07-") and row[1].endswith(" UTC")
        assert row[2] == "sys1, sys2" and {v.split("@")[0] for v in ingest_doc["vehicles"]} == {
            "sys1",
            "sys2",
        }
        assert int(row[3]) == ingest_doc["samples"]
        assert int(row[8]) == 2  # synthetic data, and cells finer than a GPS fix supports
        assert "../../index.html" in parse(season / site / "report" / "index.html").links
    text = (season / "index.html").read_text(encoding="utf-8")
    assert text.count("<img ") == 2 and text.count("synthetic data:") == 2
    assert sorted(index.links) == ["carnegie/report/index.html", "raritan/report/index.html"]


def test_a_single_campaign_has_no_link_to_an_index(tmp_path: Path) -> None:
    out = tmp_path / "only-ingest"
    ingest([SAMPLE_CAMPAIGN_DIR / "carnegie"], out)
    assert 'href="../../index.html"' not in build_report(out).read_text(encoding="utf-8")
