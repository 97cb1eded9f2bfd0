"""The campaign report: one self-contained HTML page from the artifacts of every stage.

The page reads only what the stages wrote (JSON summaries, tables, PNG figures and manifests)
and embeds the figures as data URIs, so it can be mailed or archived on its own. Stages that
have not run get a one-line note instead of a section.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from uwmarl_cli import __version__, layout, manifest
from uwmarl_cli._atomic import MANIFEST_NAME, replace_dir, write_text
from uwmarl_cli.errors import ArtifactError
from uwmarl_cli.report._html import Markup, esc, figure, link, num, page, table

REPORT_HTML = "index.html"
#: The report has no parameters of its own; its manifest still records its inputs' hashes.
REPORT_PARAMETERS: dict[str, Any] = {}
#: Stage folders the report reads, in the order of the page.
_STAGE_DIRS = (layout.GRID_DIR, layout.TRAIN_DIR, layout.SWEEP_DIR, layout.PLAN_DIR)


def report_inputs(campaign: Path) -> list[Path]:
    """Every file the report of `campaign` reads: the ingest report and each stage folder's files."""
    files = [campaign / name for name in (layout.INGEST_REPORT, MANIFEST_NAME) if (campaign / name).is_file()]
    for name in _STAGE_DIRS:
        folder = campaign / name
        if folder.is_dir():
            files.extend(sorted(p for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")))
    return files


def build_report(campaign: Path) -> Path:
    """Write `CAMPAIGN/report/index.html` (and its manifest); return the page's path."""
    ingest = _json(campaign / layout.INGEST_REPORT, "run `uwmarl ingest` first")
    sections = [
        f"<h1>uwmarl campaign report: {esc(campaign.resolve().name)}</h1>",
        f'<p class="note">uwmarl {esc(__version__)}. Every number below is read from the campaign\'s '
        "artifacts; the provenance section lists them with their SHA-256.</p>",
        _ingest_section(ingest),
        _grid_section(campaign),
        _train_section(campaign),
        _sweep_section(campaign),
        _plan_section(campaign),
        _provenance_section(campaign),
    ]
    stage = manifest.build("report", REPORT_PARAMETERS, report_inputs(campaign), base=campaign)
    with replace_dir(campaign / layout.REPORT_DIR) as out:
        write_text(out / REPORT_HTML, page(f"uwmarl report: {campaign.resolve().name}", sections))
        manifest.write(out, stage)
    return campaign / layout.REPORT_DIR / REPORT_HTML


def _json(path: Path, hint: str) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ArtifactError(f"{path}: not found; {hint}") from None
    except (OSError, ValueError) as exc:
        raise ArtifactError(f"{path}: unreadable ({exc})") from None
    if not isinstance(data, dict):
        raise ArtifactError(f"{path}: expected a JSON object")
    return data


def _missing(title: str, command: str) -> str:
    return f'<h2>{esc(title)}</h2><p class="note">Not run: <code>{esc(command)}</code> writes it.</p>'


def _figures(folder: Path) -> str:
    """Every PNG of a stage folder, captioned by its file name."""
    pngs = sorted(folder.glob("*.png"))
    return "".join(figure(p, p.stem.replace("_", " ")) for p in pngs)


def _ingest_section(ingest: Mapping[str, Any]) -> str:
    files = [
        (Path(f["path"]).name, f["format"], f["report"].get("bytes_skipped"), f["report"].get("bad_crc"),
         sum(v.get("samples", 0) for v in f.get("vehicles", {}).values()))
        for f in ingest.get("files", [])
    ]  # fmt: skip
    vehicles = []
    for name, info in ingest.get("vehicles", {}).items():
        depth = info.get("depth_m_range")
        vehicles.append((
            name,
            info["samples"],
            ", ".join(f"{k} {v}" for k, v in info.get("position_sources", {}).items()),
            "–" if not depth else f"{num(depth[0])} – {num(depth[1])}",
            info.get("battery_remaining_pct"),
        ))
    warnings = ingest.get("warnings", [])
    parts = [
        "<h2>Ingest</h2>",
        f"<p><span id=\"samples-total\">{num(ingest['samples'])}</span> samples of "
        f"{esc(', '.join(ingest.get('variables', [])))} from {len(files)} file(s).</p>",
        table("ingest-files", ("file", "format", "bytes skipped", "bad CRC frames", "samples"), files),
        table("vehicles", ("vehicle", "samples", "position sources", "depth (m)", "battery (%)"), vehicles),
    ]
    if warnings:
        items = "".join(f'<li class="warn">{esc(w)}</li>' for w in warnings)
        parts.append(f'<h3>Warnings</h3><ul id="warnings">{items}</ul>')
    else:
        parts.append('<p id="warnings">No warnings.</p>')
    ignored = ingest.get("ignored_files", [])
    if ignored:
        parts.append(f"<p class=\"note\">Not logs, set aside: {esc(', '.join(Path(p).name for p in ignored))}</p>")
    return "\n".join(parts)


def _grid_section(campaign: Path) -> str:
    folder = campaign / layout.GRID_DIR
    if not folder.is_dir():
        return _missing("Maps", "uwmarl grid CAMPAIGN")
    from uwmarl_cli.grid.artifact import GRID_JSON

    doc = _json(folder / GRID_JSON, "rerun `uwmarl grid`")
    spec, counts = doc["spec"], doc["samples"]
    rows = [
        ("grid", f"{spec['rows']} × {spec['cols']} cells of {num(spec['cell_width_m'])} m × "
                 f"{num(spec['cell_height_m'])} m (row 0 north, column 0 west)"),
        ("CRS", spec["crs"]),
        ("variable", f"{doc['variable']} (variance with ddof {doc['ddof']}; unobserved below "
                     f"{doc['min_samples']} samples)"),
        ("samples", f"{counts['inside']} inside, {counts['outside_region']} outside the region, "
                    f"{counts['no_position']} without position, {counts['no_value']} without a value"),
    ]  # fmt: skip
    rows += [
        (f"highest variance (layer {h['layer']})", f"{num(h['var'])} at row {h['row']}, col {h['col']}")
        for h in doc.get("highest_variance", [])
    ]
    return "\n".join(["<h2>Maps</h2>", table("grid", ("", ""), rows), _figures(folder)])


def _train_section(campaign: Path) -> str:
    folder = campaign / layout.TRAIN_DIR
    if not folder.is_dir():
        return _missing("Phase 1 learning", "uwmarl train CAMPAIGN")
    from uwmarl_cli.marl.train import CONVERGENCE

    doc = _json(folder / CONVERGENCE, "rerun `uwmarl train`")
    params = doc["manifest"]["parameters"]
    keys = ("policy_converged_at_step", "value_converged_at_step", "policy_last_changed_at_step",
            "visit_reward_correlation", "visit_reward_rank_correlation", "final_temperature",
            "final_learning_rate")  # fmt: skip
    rows: list[tuple[str, Any]] = [
        ("agents, steps", f"{params['agents']} agents, {doc['steps']} steps, seed {params['seed']}"),
        ("half-lives", f"tHalf {num(params['t_half'])}, aHalf {num(params['a_half'])}, γ {num(params['gamma'])}"),
        ("reward", params["reward"]),
    ]
    rows += [(k.replace("_", " "), "never" if doc[k] is None and "step" in k else doc[k]) for k in keys]
    return "\n".join(["<h2>Phase 1 learning</h2>", table("train", ("", ""), rows), _figures(folder)])


def _sweep_section(campaign: Path) -> str:
    folder = campaign / layout.SWEEP_DIR
    if not folder.is_dir():
        return _missing("Parameter study", "uwmarl sweep CAMPAIGN (or uwmarl run --sweep)")
    import pandas as pd

    from uwmarl_cli.marl.findings import findings
    from uwmarl_cli.marl.sweep import TABLE, SweepConfig

    # The manifest holds the config's tuples as JSON lists.
    params: dict[str, Any] = {
        k: tuple(v) if isinstance(v, list) else v for k, v in manifest.read(folder)["parameters"].items()
    }
    config = SweepConfig(**params)
    runs = pd.read_parquet(folder / f"{TABLE}.parquet")
    never = int(runs["policy_steps"].isna().sum())
    rows = [(f.claim, f.ours, f.verdict) for f in findings(runs, config)]
    return "\n".join([
        "<h2>Parameter study</h2>",
        f"<p>{len(runs)} runs of {config.steps} steps, {config.seeds} seed(s) per setting; "
        f"{never} never converged.</p>",
        table("findings", ("the paper reports", "on this campaign", "verdict"), rows),
        _figures(folder),
    ])  # fmt: skip


def _plan_section(campaign: Path) -> str:
    folder = campaign / layout.PLAN_DIR
    if not folder.is_dir():
        return _missing("Regions of interest and plan", "uwmarl plan CAMPAIGN --fleet FLEET")
    from uwmarl_cli.plan.stage import ASSIGNMENT

    doc = _json(folder / ASSIGNMENT, "rerun `uwmarl plan`")
    mode = doc["mode"]
    chosen = doc["assignments"][mode]
    by_roi: dict[int, list[str]] = {}
    for d in chosen["decisions"]:
        if d["roi"] is not None:
            by_roi.setdefault(d["roi"], []).append(d["vehicle"])
    rois = [
        (r["id"], " ".join(f"({a},{b})" for a, b in r["cells"]), r["D_area_m2"], r["Gamma_mean_reward"],
         r["Lambda_priority"], r["slots"], ", ".join(by_roi.get(r["id"], [])) or "none")
        for r in doc["rois"]
    ]  # fmt: skip
    decisions = [(d["vehicle"], "–" if d["roi"] is None else d["roi"], d["decision"], d["reason"])
                 for d in chosen["decisions"]]  # fmt: skip
    routes = []
    for r in doc["routes"]:
        missions = Markup(" ".join(
            link(f"../{layout.PLAN_DIR}/{r['vehicle']}{suffix}", f"{r['vehicle']}{suffix}")
            for suffix in (".plan", ".waypoints") if (folder / f"{r['vehicle']}{suffix}").is_file()
        ))  # fmt: skip
        routes.append((r["vehicle"], r["roi"], r["waypoints"], r["travel_m"], r["time_s"], r["energy_wh"],
                       r["end"], missions))  # fmt: skip
    criterion = doc["criterion"]
    weights = doc["weights"]
    return "\n".join([
        "<h2>Regions of interest and plan</h2>",
        f"<p>Regions: cells with {esc(criterion['text'])} (threshold {num(criterion['threshold'])}), "
        f"{criterion['connectivity']}-connected; priority Λ = μ·D + β·Γ with μ {num(weights['mu'])}, "
        f"β {num(weights['beta'])}; vehicle cost d + Ψ·e with Ψ {num(weights['psi'])}. "
        f"Assignment: {esc(mode)} (total cost {num(chosen['total_cost'])}).</p>",
        table("rois", ("RoI", "cells (row,col)", "area D (m²)", "Γ mean reward", "priority Λ", "vehicles wanted",
                       "assigned"), rois),
        table("assignment", ("vehicle", "RoI", "decision", "reason"), decisions),
        table("routes", ("vehicle", "RoI", "waypoints", "travel (m)", "time (s)", "energy (Wh)", "ends",
                         "mission files"), routes),
        _figures(folder),
    ])  # fmt: skip


def changed_inputs(campaign: Path, stage: Mapping[str, Any]) -> list[str]:
    """The inputs recorded in a stage folder's manifest that are gone or differ now (paths relative to `campaign`)."""
    changed = []
    for record in stage.get("inputs", []):
        path = campaign / record["path"]  # an absolute recorded path stays absolute
        if not path.is_file() or manifest.sha256_file(path) != record["sha256"]:
            changed.append(str(record["path"]))
    return changed


def _provenance_section(campaign: Path) -> str:
    parts = ["<h2>Provenance</h2>"]
    for name, folder in (("ingest", campaign), *((n, campaign / n) for n in _STAGE_DIRS)):
        try:
            stage = manifest.read(folder)
        except ArtifactError:
            continue
        params = manifest.dumps(stage.get("parameters", {}))
        inputs = [(i["path"], i["bytes"], i["sha256"]) for i in stage.get("inputs", [])]
        parts += [
            f"<h3>{esc(name)} <span class=\"note\">(uwmarl {esc(stage.get('version', '?'))})</span></h3>",
            table(f"inputs-{name}", ("input", "bytes", "SHA-256"), inputs),
            f"<details><summary>parameters</summary><pre>{esc(params)}</pre></details>",
        ]
        # Ingest records its logs relative to their own folder, which the report cannot see.
        changed = changed_inputs(campaign, stage) if folder != campaign else []
        if changed:
            parts.append(
                f'<p class="warn" id="stale-{esc(name)}">Out of date: {esc(", ".join(changed))} changed since '
                f"this stage ran; rerun it.</p>"
            )
    return "\n".join(parts)


def build_index(path: Path, campaigns: Mapping[str, Path]) -> Path:
    """Write a page across several campaigns (one per site) at `path`, linking each site's report."""
    from uwmarl_cli.plan.stage import ASSIGNMENT

    rows = []
    plans = []
    for site, campaign in campaigns.items():
        ingest = _json(campaign / layout.INGEST_REPORT, "run `uwmarl ingest` first")
        assignment = campaign / layout.PLAN_DIR / ASSIGNMENT
        doc = _json(assignment, "") if assignment.is_file() else {"rois": [], "routes": []}
        report = campaign / layout.REPORT_DIR / REPORT_HTML
        href = Path(os.path.relpath(report, path.parent)).as_posix()
        rows.append((
            link(href, site), ingest["samples"], len(ingest.get("vehicles", {})), len(doc["rois"]),
            len(doc["routes"]), sum(r["time_s"] for r in doc["routes"]),
            sum(r["energy_wh"] for r in doc["routes"]),
        ))  # fmt: skip
        png = campaign / layout.PLAN_DIR / "plan.png"
        if png.is_file():
            plans.append(figure(png, f"{site}: regions and routes"))
    body = [
        "<h1>uwmarl campaigns</h1>",
        f'<p class="note">uwmarl {esc(__version__)}; one report per site.</p>',
        table("sites", ("site", "samples", "vehicles logged", "RoIs", "routes", "planned time (s)",
                        "planned energy (Wh)"), rows),
        "".join(plans),
    ]  # fmt: skip
    write_text(path, page("uwmarl campaigns", body))
    return path
