"""Warnings that change a decision: stale stages, synthetic logs, and maps too thin or too flat to plan on."""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from uwmarl_cli import layout, manifest
from uwmarl_cli._atomic import MANIFEST_NAME, changed_files
from uwmarl_cli.errors import ArtifactError
from uwmarl_cli.ingest.artifact import IngestReport
from uwmarl_cli.manifest import Manifest
from uwmarl_cli.units import cell_size, metres, percent

if TYPE_CHECKING:
    from uwmarl_cli.plan.artifact import AssignmentFile
    from uwmarl_cli.report.artifacts import Artifacts

#: Stage folders whose manifests the report checks against their inputs, in pipeline order.
STAGE_DIRS = (layout.GRID_DIR, layout.TRAIN_DIR, layout.SWEEP_DIR, layout.PLAN_DIR)
#: A map with more of its cells unobserved than this rests on too little of the site.
UNOBSERVED_SHARE = 0.5
#: The family-wise level at which one cell's variance must stand out for the map not to be flat.
FLAT_LEVEL = 0.05


@dataclass(frozen=True)
class Alert:
    """One warning that changes what a team should do; `kind` groups them (stale, synthetic, ...)."""

    kind: str
    text: str


def stage_manifests(campaign: Path) -> list[tuple[str, Path, Manifest]]:
    """Each stage that has run, as (name, folder, its manifest), ingest first."""
    found = []
    for name, folder in (("ingest", campaign), *((n, campaign / n) for n in STAGE_DIRS)):
        try:
            recorded = manifest.read(folder)
        except ArtifactError:
            continue
        found.append((name, folder, recorded))
    return found


def stale_inputs(campaign: Path, name: str, stage: Manifest) -> list[str]:
    """The inputs of stage `name` that changed since it ran (relative to the campaign)."""
    if name == "ingest":
        # Ingest records its logs relative to their own folder, which the report cannot see.
        return []
    return changed_files(campaign, ((i.path, i.sha256) for i in stage.inputs))


def stale_alerts(campaign: Path) -> list[Alert]:
    """One alert per stage whose inputs changed since it ran."""
    alerts = []
    for name, _, stage in stage_manifests(campaign):
        changed = stale_inputs(campaign, name, stage)
        if changed:
            alerts.append(
                Alert("stale", f"{name} is out of date: {', '.join(changed)} changed since it ran; rerun it "
                               "(or `uwmarl run`) before using its results")
            )  # fmt: skip
    return alerts


def synthetic_alert(ingest: IngestReport) -> Alert | None:
    """An alert when logs read by ingest are simulator output, as a `truth.json` beside them (or the
    bundled sample campaign's, for copies of its logs) records by their SHA-256."""
    hashes = {i.sha256 for i in ingest.inputs}
    folders = {Path(f.path).parent for f in ingest.files}
    synthetic: set[str] = set()
    description = ""
    for folder in [layout.SAMPLE_CAMPAIGN_DIR, *sorted(folders | {f.parent for f in folders})]:
        truth = _synthetic_truth(folder / "truth.json")
        if truth is not None:
            files, text = truth
            synthetic |= hashes & files
            description = description or text
    if not synthetic:
        return None
    return Alert(
        "synthetic",
        f"synthetic data: {len(synthetic)} of {len(hashes)} log(s) were made by a simulator, not recorded on "
        f"the water ({description.split(';')[0].rstrip('.')}); do not plan a real survey on them",
    )


def _synthetic_truth(path: Path) -> tuple[set[str], str] | None:
    """The SHA-256 of each file a simulator's `truth.json` describes, and its description; None if not one."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not (isinstance(doc, dict) and doc.get("synthetic") is True and isinstance(doc.get("files"), dict)):
        return None
    files = {
        f["sha256"] for f in doc["files"].values() if isinstance(f, dict) and isinstance(f.get("sha256"), str)
    }
    return files, str(doc.get("description", "simulated telemetry"))


def reward_map_is_flat(var: np.ndarray, count: np.ndarray, level: float = FLAT_LEVEL) -> bool:
    """Whether no observed cell's variance stands out from the median cell's beyond sampling noise.

    A sample variance from n readings of water with variance σ² scatters as σ²·χ²(n−1)/(n−1); the
    map is flat when even its highest cell is within that scatter of the median, Bonferroni-corrected
    over the cells.
    """
    # The survival function of χ², without the import time of scipy.stats.
    from scipy.special import chdtrc

    ok = np.isfinite(var) & (count > 1)
    if ok.sum() < 2:
        return False
    values, dof = var[ok], count[ok] - 1.0
    floor = float(np.median(values))
    if floor <= 0:
        return not bool((values > 0).any())
    p = chdtrc(dof, dof * values / floor)
    return bool(p.min() * ok.sum() > level)


def map_alerts(campaign: Path, artifacts: Artifacts) -> list[Alert]:
    """Alerts on the grid: mostly unobserved, flat, or finer than the vehicles can locate themselves."""
    from uwmarl_cli.grid import load_grid

    if artifacts.grid is None or not (campaign / layout.GRID_DIR / MANIFEST_NAME).is_file():
        return []
    maps = load_grid(campaign)
    spec = maps.spec
    in_region = spec.rows * spec.cols - len(artifacts.grid.excluded_cells)
    observed = int(maps.observed.sum())
    alerts = []
    if in_region and (in_region - observed) / in_region > UNOBSERVED_SHARE:
        alerts.append(Alert(
            "unobserved",
            f"mostly unobserved: {in_region - observed} of {in_region} cells "
            f"({percent(100 * (in_region - observed) / in_region)}) have fewer than {maps.min_samples} samples, "
            f"so the maps and regions rest on the other {observed}: survey the gaps or choose larger cells",
        ))  # fmt: skip
    if reward_map_is_flat(maps.var, maps.count):
        alerts.append(Alert(
            "flat",
            "flat reward map: no cell's variance stands out from the median cell's beyond sampling noise, so "
            "the regions of interest and the learned policy follow noise, not the water",
        ))  # fmt: skip
    if artifacts.assignment is not None:
        alerts += _accuracy_alerts(artifacts.assignment, spec.cell_width_m, spec.cell_height_m)
    return alerts


def _accuracy_alerts(plan: AssignmentFile, width_m: float, height_m: float) -> list[Alert]:
    """An alert when the plan records vehicles' position accuracy coarser than the grid's cells."""
    coarse = {v.id: v.position_accuracy_m for v in plan.vehicles if v.position_accuracy_m > min(width_m, height_m)}
    if not coarse:
        return []
    worst = max(coarse.values())
    names = ", ".join(f"{n} ±{metres(a)}" for n, a in sorted(coarse.items()))
    return [Alert(
        "accuracy",
        f"cells below positioning accuracy: cells of {cell_size(width_m, height_m)} are finer than the "
        f"vehicles can locate themselves ({names}); the data support cells of about {metres(worst)}",
    )]  # fmt: skip


def recorded_warnings(docs: Iterable[tuple[str, Sequence[str]]]) -> list[Alert]:
    """The `warnings` each stage recorded in its description (as later stages add them), one alert each."""
    return [Alert(name, w) for name, warnings in docs for w in warnings]
