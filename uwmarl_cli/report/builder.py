"""The campaign report: one self-contained HTML page from the artifacts of every stage.

The page reads only what the stages wrote (JSON summaries, tables, PNG figures and manifests)
and embeds the figures as data URIs, so it can be mailed or archived on its own. Its first
section says what to do next (the missions to upload, regions left without a vehicle, warnings
that change a decision); then come the maps, the plan, the learning, the parameter study, an
evaluation when the campaign holds one, the logs and the provenance. Stages that have not run
get a one-line note instead of a section.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from uwmarl_cli import __version__, layout, manifest
from uwmarl_cli._atomic import MANIFEST_NAME, write_text
from uwmarl_cli._fields import Fields, is_number
from uwmarl_cli.errors import ArtifactError
from uwmarl_cli.ingest.artifact import IngestReport
from uwmarl_cli.layout import REPORT_HTML
from uwmarl_cli.report._html import Markup, esc, figure, kv_table, link, page, section, table
from uwmarl_cli.report.artifacts import Artifacts
from uwmarl_cli.report.captions import caption
from uwmarl_cli.report.checks import stage_manifests, stale_inputs
from uwmarl_cli.report.markdown import markdown_html
from uwmarl_cli.report.summary import (
    EVALUATE_DIR,
    EVALUATE_SUMMARY,
    Summary,
    data_line,
    depth_range,
    energy_share,
    mission_line,
    read_summary,
)
from uwmarl_cli.units import cell_size, duration, metres, number, percent, time_span, watt_hours

if TYPE_CHECKING:
    from uwmarl_cli.grid.artifact import GridFile
    from uwmarl_cli.plan import AssignmentFile

#: How `findings.md` heads its section on the cost of the communication constraint.
COMMS_COST_HEADING = "What the communication constraint"


def report_page(campaign: Path) -> str:
    """The campaign's report as one HTML page, from its artifacts; writes nothing."""
    artifacts = Artifacts.read(campaign)
    summary = read_summary(campaign, artifacts)
    index = _site_index(campaign)
    back = "" if index is None else f"<nav>{link(index, 'all sites')}</nav>"
    sections = [
        back,
        f"<h1>{esc(summary.site)}: campaign report</h1>",
        _summary_section(summary),
        _grid_section(campaign, artifacts.grid),
        _plan_section(campaign, artifacts.assignment),
        _train_section(campaign),
        _sweep_section(campaign),
        _evaluation_section(campaign),
        _ingest_section(artifacts.ingest),
        _provenance_section(campaign),
        f'<p class="note">uwmarl {esc(__version__)}. Every number on this page is read from the campaign\'s '
        "artifacts; the provenance section lists them with their SHA-256.</p>",
    ]
    return page(f"uwmarl report: {summary.site}", [s for s in sections if s])


def _site_index(campaign: Path) -> str | None:
    """The link from a site's report to the index across sites, when a run of several sites made one."""
    try:
        recorded = manifest.read(campaign.parent)
    except ArtifactError:
        return None
    sites = recorded.parameters.get("sites", []) if recorded.stage == "run" else []
    if campaign.resolve().name not in sites:
        return None
    return f"../../{layout.INDEX_HTML}"


def _summary_section(s: Summary) -> str:
    """The first screen: each vehicle's missions, regions and vehicles left out, warnings."""
    parts = []
    if not s.planned:
        parts.append(
            '<p id="plan-missing">No plan yet: <code>uwmarl plan CAMPAIGN --fleet FLEET</code> writes the missions '
            "to upload.</p>"
        )
    elif not s.missions:
        parts.append('<p id="plan-missing">The plan sends no vehicle out (see below why).</p>')
    else:
        longest = max(s.missions, key=lambda m: m.time_s)
        parts.append(
            f"<p>Upload the missions of {len(s.missions)} vehicle(s) (QGroundControl opens the <code>.plan</code>, "
            f"MAVProxy the <code>.waypoints</code>). The longest takes {esc(duration(longest.time_s))} "
            f"({esc(longest.vehicle)}); together they use "
            f"{esc(watt_hours(sum(m.energy_wh for m in s.missions)))}.</p>"
        )
        rows = []
        for m in s.missions:
            files = (
                Markup(" ".join(link(f"../{layout.PLAN_DIR}/{f}", f) for f in m.files)) if m.files else "none"
            )
            rows.append((m.vehicle, files, ", ".join(str(r) for r in m.regions), m.items,
                         duration(m.time_s), energy_share(m), depth_range(m)))  # fmt: skip
        parts.append(table("missions", ("vehicle", "upload", "region", "items", "time (h:mm:ss)", "energy",
                                        "depth"), rows))  # fmt: skip
    if s.other_files:
        others = Markup(" ".join(link(f"../{layout.PLAN_DIR}/{f}", f) for f in s.other_files))
        parts.append(f'<p id="other-missions">Other mission files in the plan folder: {others}</p>')
    if s.unserved:
        items = "".join(
            f"<li>region {u.roi} (priority {esc(number(u.priority))}): {esc(u.reason)}</li>"
            for u in s.unserved
        )
        parts.append(f'<h3>Regions left without a vehicle</h3><ul id="unserved">{items}</ul>')
    if s.idle:
        items = "".join(f"<li>{esc(i.vehicle)}: {esc(i.reason)}</li>" for i in s.idle)
        parts.append(f'<h3>Vehicles without a mission</h3><ul id="idle">{items}</ul>')
    if s.alerts:
        items = "".join(f'<li class="warn">{esc(a.text)}</li>' for a in s.alerts)
        parts.append(f'<h3>Warnings</h3><ul id="alerts">{items}</ul>')
    else:
        parts.append('<p id="alerts">No warning changes this plan.</p>')
    if s.verdicts:
        items = "".join(f"<li>{esc(v)}</li>" for v in s.verdicts)
        parts.append(f'<h3>Evaluation</h3><ul id="verdicts">{items}</ul>')
    notes = f"; {s.ingest_warnings} note(s) on damaged log data under Logs" if s.ingest_warnings else ""
    parts.append(f'<p class="note">{esc(data_line(s) + notes)}.</p>')
    return section("summary", "What to do next", parts)


def _missing(section_id: str, title: str, command: str) -> str:
    return section(
        section_id, title, [f'<p class="note">Not run: <code>{esc(command)}</code> writes it.</p>']
    )


def _figures(pngs: Iterable[Path], first: Sequence[str] = ()) -> str:
    """The PNGs, those named in `first` in its order and then by file name, each with its caption."""
    ordered = sorted(pngs, key=lambda p: (first.index(p.name) if p.name in first else len(first), p.name))
    return "".join(figure(p, *caption(p)) for p in ordered)


def _is_comms_figure(png: Path) -> bool:
    """Whether a stage figure is about communications and the mission clock, not learning."""
    return png.name.startswith("comms_") or png.name == "time_breakdown.png"


def _ingest_section(ingest: IngestReport) -> str:
    files = [
        (Path(f.path).name, f.format, f.report.get("bytes_skipped"), f.report.get("bad_crc"),
         sum(v.get("samples", 0) for v in f.vehicles.values()))
        for f in ingest.files
    ]  # fmt: skip
    vehicles = [
        (
            name,
            v.samples,
            ", ".join(f"{k} {number(n)}" for k, n in v.position_sources.items()),
            time_span(v.first_time_ns, v.last_time_ns),
            "–" if v.depth_m_range is None else f"{metres(v.depth_m_range[0])} to {metres(v.depth_m_range[1])}",
            percent(v.battery_remaining_pct),
        )
        for name, v in ingest.vehicles.items()
    ]
    parts = [
        f'<p><span id="samples-total">{ingest.samples}</span> samples of '
        f"{esc(', '.join(ingest.variables))} from {len(files)} file(s).</p>",
        table("ingest-files", ("file", "format", "bytes skipped", "bad CRC frames", "samples"), files),
        table("vehicles", ("vehicle", "samples", "position sources", "time", "depth", "battery"), vehicles),
    ]
    qc = list(_leaves("all samples", ingest.qc))
    if qc:
        parts.append(table("qc", ("quality flags of", "flag", "samples"), qc))
    if ingest.warnings:
        items = "".join(f'<li class="warn">{esc(w)}</li>' for w in ingest.warnings)
        parts.append(f'<h3>Notes on the logs</h3><ul id="warnings">{items}</ul>')
    else:
        parts.append('<p id="warnings">No notes on the logs.</p>')
    if ingest.ignored_files:
        names = ", ".join(Path(p).name for p in ingest.ignored_files)
        parts.append(f'<p class="note">Not logs, set aside: {esc(names)}</p>')
    return section("logs", "Logs", parts)


def _leaves(owner: str, value: object) -> Iterator[tuple[str, str, int | float]]:
    """(owner, flag, count) for each number in a nested mapping of flag counts; deeper keys join the owner."""
    if not isinstance(value, dict):
        return
    for key, inner in value.items():
        if is_number(inner):
            yield owner, str(key), inner
        else:
            yield from _leaves(f"{owner} {key}", inner)


def _grid_section(campaign: Path, doc: GridFile | None) -> str:
    if doc is None:
        return _missing("maps", "Maps", "uwmarl grid CAMPAIGN")
    from uwmarl_cli.grid.figures import variance_unit
    from uwmarl_cli.grid.stage import GRID_JSON

    folder = campaign / layout.GRID_DIR
    spec, counts, variable = doc.grid_spec(folder / GRID_JSON), doc.samples, doc.variable
    rows: list[tuple[str, Any]] = [
        ("grid", f"{spec.rows} × {spec.cols} cells of {cell_size(spec.cell_width_m, spec.cell_height_m)} "
                 "(row 0 north, column 0 west)"),
        ("CRS", spec.crs),
        ("variable", f"{variable} (variance with ddof {doc.ddof}; unobserved below {doc.min_samples} samples)"),
        ("samples", f"{counts.inside} inside, {counts.outside_region} outside the region, "
                    f"{counts.no_position} without position, {counts.no_value} without a value"),
    ]  # fmt: skip
    rows += [
        (f"highest variance (layer {h.layer})",
         f"{number(h.var)} {variance_unit(variable)} at row {h.row}, col {h.col}")
        for h in doc.highest_variance
    ]  # fmt: skip
    # In the order the grid drew them (mean, variance, expanded reward, count), not by file name.
    drawn = [f.file for f in doc.figures]
    return section("maps", "Maps", [kv_table("grid", rows), _figures(folder.glob("*.png"), drawn)])


def _train_section(campaign: Path) -> str:
    folder = campaign / layout.TRAIN_DIR
    if not folder.is_dir():
        return _missing("learning", "Phase 1 learning", "uwmarl train CAMPAIGN")
    from uwmarl_cli.marl.stage import CONVERGENCE, HINT, Convergence

    path = folder / CONVERGENCE
    record = Convergence.read(path)
    params = Fields(record.manifest.parameters, path, HINT, "manifest.parameters")
    steps_keys = ("policy_converged_at_step", "value_converged_at_step", "policy_last_changed_at_step")
    value_keys = ("visit_reward_correlation", "visit_reward_rank_correlation", "final_temperature",
                  "final_learning_rate")  # fmt: skip
    rows: list[tuple[str, Any]] = [
        ("agents, steps", f"{params.whole('agents')} agents, {record.steps} steps, seed {params.whole('seed')}"),
        ("half-lives", f"tHalf {number(params.number('t_half'))}, aHalf {number(params.number('a_half'))}, "
                       f"γ {number(params.number('gamma'))}"),
        ("reward", params.text("reward")),
    ]  # fmt: skip
    rows += [(k.replace("_", " "), "never" if (v := getattr(record, k)) is None else v) for k in steps_keys]
    rows += [(k.replace("_", " "), getattr(record, k)) for k in value_keys]
    parts = [kv_table("train", rows)]
    if record.mission_clock:
        parts.append(_mission_clock(Fields(record.mission_clock, path, HINT, "mission_clock")))
    parts.append(_figures(folder.glob("*.png")))
    return section("learning", "Phase 1 learning", parts)


def _mission_clock(clock: Fields) -> str:
    """The run's mission clock: how the team shared updates, and each vehicle's time by part."""
    from uwmarl_cli.marl.comms import PARTS
    from uwmarl_cli.marl.options import CommsMode

    sharing = mode = clock.text("comms")
    if mode == CommsMode.SURFACE:
        sharing += f" (slotted radio, {number(clock.number('slot_s'))} s slots)"
    elif mode == CommsMode.UNDERWATER:
        every = clock.maybe_number("surface_every_s")
        sharing += (
            f" (surfacing every {clock.whole('cells_between_surfacings')} cell(s)"
            + ("" if every is None else f", asked for every {duration(every)}")
            + ")"
        )
    converged = clock.maybe_number("policy_converged_at_s")
    vehicles = [
        (name, *(duration(v.number(f"{part}_s")) for part in PARTS), duration(v.number("total_s")))
        for name, v in clock.named("vehicles")
    ]
    return "\n".join([
        "<h3>Mission clock</h3>",
        f"<p>Comms {esc(sharing)}: the mission takes <span id=\"train-mission-s\">"
        f"{duration(clock.number('mission_s'))}</span>; the team's policy "
        + ("never converged" if converged is None else f"converged at {duration(converged)}")
        + f"; {clock.whole('surfacings')} surfacing(s), "
        f"{clock.whole('collisions')} collision(s).</p>",
        table("train-clock", ("vehicle", *PARTS, "total"), vehicles),
    ])  # fmt: skip


def _sweep_section(campaign: Path) -> str:
    folder = campaign / layout.SWEEP_DIR
    if not folder.is_dir():
        return _missing("study", "Parameter study", "uwmarl sweep CAMPAIGN (or uwmarl run --sweep)")
    import pandas as pd

    from uwmarl_cli.marl.findings import findings
    from uwmarl_cli.marl.options import SweepOptions
    from uwmarl_cli.marl.sweep import FINDINGS, TABLE

    parameters = manifest.read(folder).parameters
    try:
        config = SweepOptions.from_parameters(parameters)
    except ArtifactError as exc:
        raise ArtifactError(f"{folder / MANIFEST_NAME}: {exc}") from None
    path = folder / f"{TABLE}.parquet"
    try:
        runs = pd.read_parquet(path)
    except (OSError, ValueError) as exc:
        raise ArtifactError(f"{path}: unreadable ({exc}); rerun `uwmarl sweep`") from None
    if "policy_steps" not in runs.columns:
        raise ArtifactError(f"{path}: no column policy_steps; rerun `uwmarl sweep`")
    never = int(runs["policy_steps"].isna().sum())
    rows = [(f.claim, f.ours, f.verdict) for f in findings(runs, config)]
    pngs = sorted(folder.glob("*.png"))
    parts = [
        f"<p>{len(runs)} runs of {config.steps} steps, {config.seeds} seed(s) per setting; "
        f"{never} never converged.</p>",
        table("findings", ("the paper reports", "on this campaign", "verdict"), rows),
        _figures(p for p in pngs if not _is_comms_figure(p)),
    ]
    cost = _markdown_section(folder / FINDINGS, COMMS_COST_HEADING)
    comms_pngs = [p for p in pngs if _is_comms_figure(p)]
    if cost is not None or comms_pngs:
        parts.append(f"<h3>What the communication constraint ({esc(config.comms)}) costs</h3>")
        if cost is not None:
            paragraphs, header, cost_rows = cost
            parts += [f"<p>{esc(text)}</p>" for text in paragraphs]
            parts.append(table("comms-cost", header, cost_rows))
        parts.append(_figures(comms_pngs))
    return section("study", "Parameter study", parts)


def _markdown_section(path: Path, heading: str) -> tuple[list[str], list[str], list[list[str]]] | None:
    """The paragraphs, table header and table rows of the `## heading…` section of a markdown file.

    None when the file or the section is absent (a study without a communication constraint).
    """
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        raise ArtifactError(f"{path}: unreadable ({exc}); rerun `uwmarl sweep`") from None
    start = next((i for i, line in enumerate(lines) if line.startswith(f"## {heading}")), None)
    if start is None:
        return None
    end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
    section = lines[start + 1 : end]
    rows = [
        [cell.strip() for cell in line.strip().strip("|").split("|")]
        for line in section
        if line.startswith("|")
    ]
    # The second table line only separates the header from the body (|---|---|).
    body = [r for r in rows[1:] if not all(set(c) <= set("-: ") for c in r)]
    if not rows or any(len(r) != len(rows[0]) for r in body):
        raise ArtifactError(f"{path}: section {heading!r} has no table of equal rows; rerun `uwmarl sweep`")
    paragraphs = [line for line in section if line.strip() and not line.startswith("|")]
    return paragraphs, rows[0], body


def _evaluation_section(campaign: Path) -> str:
    """The evaluation's written summary and figures, when the campaign holds one (else nothing)."""
    folder = campaign / EVALUATE_DIR
    if not folder.is_dir():
        return ""
    try:
        text = (folder / EVALUATE_SUMMARY).read_text(encoding="utf-8")
    except FileNotFoundError:
        body = f'<p class="note">The evaluation wrote no {esc(EVALUATE_SUMMARY)}; rerun it.</p>'
    except (OSError, UnicodeDecodeError) as exc:
        raise ArtifactError(
            f"{folder / EVALUATE_SUMMARY}: unreadable ({exc}); rerun the evaluation"
        ) from None
    else:
        body = markdown_html(text)
    return section("evaluation", "Evaluation against other planners", [body, _figures(folder.glob("*.png"))])


def _plan_section(campaign: Path, doc: AssignmentFile | None) -> str:
    if doc is None:
        return _missing("plan", "Regions of interest and plan", "uwmarl plan CAMPAIGN --fleet FLEET")
    folder = campaign / layout.PLAN_DIR
    by_roi: dict[int, list[str]] = {}
    for d in doc.decisions:
        if d.roi is not None:
            by_roi.setdefault(d.roi, []).append(d.vehicle)
    rois = [
        (r.id, " ".join(f"({a},{b})" for a, b in r.cells), r.D_area_m2, r.Gamma_mean_reward, r.Lambda_priority,
         r.slots, ", ".join(by_roi.get(r.id, [])) or "none")
        for r in doc.rois
    ]  # fmt: skip
    rows = [(d.vehicle, "–" if d.roi is None else d.roi, d.decision, d.reason) for d in doc.decisions]
    routes = []
    for r in doc.routes:
        missions = Markup(" ".join(
            link(f"../{layout.PLAN_DIR}/{r.vehicle}{suffix}", f"{r.vehicle}{suffix}")
            for suffix in (".plan", ".waypoints") if (folder / f"{r.vehicle}{suffix}").is_file()
        ))  # fmt: skip
        routes.append((r.vehicle, r.roi, r.waypoints, r.travel_m, r.time_s, r.energy_wh, r.end, missions))
    criterion, weights = doc.criterion, doc.weights
    return section("plan", "Regions of interest and plan", [
        _figures(folder.glob("*.png")),
        f"<p>Regions: cells with {esc(criterion.text)} (threshold {number(criterion.threshold)}), "
        f"{criterion.connectivity}-connected; priority Λ = μ·D + β·Γ with μ {number(weights.mu)}, "
        f"β {number(weights.beta)}; vehicle cost d + Ψ·e with Ψ {number(weights.psi)}. "
        f"Assignment: {esc(doc.mode)} (total cost {number(doc.assignments[doc.mode].total_cost)}).</p>",
        table("rois", ("RoI", "cells (row,col)", "area D (m²)", "Γ mean reward", "priority Λ", "vehicles wanted",
                       "assigned"), rois),
        table("assignment", ("vehicle", "RoI", "decision", "reason"), rows),
        table("routes", ("vehicle", "RoI", "waypoints", "travel (m)", "time (s)", "energy (Wh)", "ends",
                         "mission files"), routes),
        _route_clocks(doc),
    ])  # fmt: skip


def _route_clocks(doc: AssignmentFile) -> str:
    """Each route's estimate on the mission clock, by part, when the plan timed it (else nothing)."""
    from uwmarl_cli.marl.comms import PARTS

    timed = [r for r in doc.routes if r.mission_clock]
    if not timed:
        return ""
    rows = [
        (r.vehicle, r.roi, *(duration(r.mission_clock.get(f"{part}_s")) for part in PARTS),
         duration(r.mission_clock.get("total_s")), watt_hours(r.energy_wh), "yes" if r.within_usable_energy else "no")
        for r in timed
    ]  # fmt: skip
    teams = ", ".join(
        f"RoI {t.roi}: {t.surfacings} surfacing(s), {t.collisions} collision(s)" for t in doc.comms.teams
    )
    intro = (
        "Each route's time on the mission clock, the vehicles of one region as one team"
        f" (comms {doc.comms.comms}" + (f"; {teams}" if teams else "") + ")"
    )
    return "\n".join([
        "<h3>Mission clock of the plan</h3>",
        f"<p>{esc(intro)}.</p>",
        table("plan-clock", ("vehicle", "RoI", *PARTS, "total", "energy", "within usable energy"), rows),
    ])  # fmt: skip


def _provenance_section(campaign: Path) -> str:
    parts = []
    for name, _, stage in stage_manifests(campaign):
        inputs = [(i.path, i.bytes, i.sha256) for i in stage.inputs]
        params = manifest.dumps(stage.parameters)
        parts += [
            f'<h3>{esc(name)} <span class="note">(uwmarl {esc(stage.version)})</span></h3>',
            table(f"inputs-{name}", ("input", "bytes", "SHA-256"), inputs),
            f"<details><summary>parameters</summary><pre>{esc(params)}</pre></details>",
        ]
        changed = stale_inputs(campaign, name, stage)
        if changed:
            parts.append(
                f'<p class="warn" id="stale-{esc(name)}">Out of date: {esc(", ".join(changed))} changed since '
                f"this stage ran; rerun it.</p>"
            )
    return section("provenance", "Provenance", parts)


def build_index(path: Path, campaigns: Mapping[str, Path]) -> Path:
    """Write a page across several campaigns (one per site) at `path`, linking each site's report."""
    rows = []
    cards = []
    for site, campaign in campaigns.items():
        s = read_summary(campaign)
        report = campaign / layout.REPORT_DIR / REPORT_HTML
        href = Path(os.path.relpath(report, path.parent)).as_posix()
        rows.append((
            link(href, site), "–" if s.span_ns is None else time_span(*s.span_ns),
            ", ".join(dict.fromkeys(v.split("@")[0] for v in s.vehicles_logged)), s.samples, len(s.missions),
            duration(max(m.time_s for m in s.missions)) if s.missions else "–",
            watt_hours(sum(m.energy_wh for m in s.missions)) if s.missions else "–",
            len(s.unserved), len(s.alerts),
        ))  # fmt: skip
        thumb = next((p for p in (campaign / layout.PLAN_DIR / "plan.png", campaign / layout.GRID_DIR / "var.png")
                      if p.is_file()), None)  # fmt: skip
        alerts = "".join(f'<li class="warn">{esc(a.text)}</li>' for a in s.alerts)
        cards.append(
            f'<div class="site" id="site-{esc(site)}"><h2>{esc(site)}</h2>'
            + (figure(thumb, f"{site}: {caption(thumb)[0].lower()}") if thumb is not None else "")
            + "".join(f"<p>{esc(mission_line(m))}</p>" for m in s.missions)
            + (f"<ul>{alerts}</ul>" if alerts else '<p class="note">No warnings.</p>')
            + "</div>"
        )
    body = [
        "<h1>uwmarl campaigns</h1>",
        f'<p class="note">uwmarl {esc(__version__)}; one report per site: open a site\'s name.</p>',
        '<section id="summary">',
        table("sites", ("site", "logged", "vehicles", "samples", "missions", "longest", "energy",
                        "regions left", "warnings"), rows),
        "</section>",
        *cards,
    ]  # fmt: skip
    write_text(path, page("uwmarl campaigns", body))
    return path
