"""What a team does tomorrow, read from a campaign's artifacts: missions to upload, gaps, warnings."""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from uwmarl_cli import layout
from uwmarl_cli.errors import UwmarlError
from uwmarl_cli.report.artifacts import Artifacts
from uwmarl_cli.report.checks import (
    Alert,
    map_alerts,
    recorded_warnings,
    stale_alerts,
    synthetic_alert,
)
from uwmarl_cli.units import duration, metres, number, percent, time_span, watt_hours

if TYPE_CHECKING:
    from uwmarl_cli.plan import AssignmentFile
    from uwmarl_cli.plan.artifact import RoiEntry, RouteEntry

#: Mission file suffixes the plan writes, the one QGroundControl opens first.
MISSION_SUFFIXES = (".plan", ".waypoints")
#: The evaluation's folder and its written summary, when the campaign holds one.
EVALUATE_DIR = "evaluate"
EVALUATE_SUMMARY = "summary.md"
#: A verdict line of the evaluation's summary: "... vs lawnmower ...: ... — better".
_VERDICT = re.compile(r"\bvs\b.*[—-]\s*\**(better|no better|worse)\**\.?\s*$")


@dataclass(frozen=True)
class VehicleMission:
    """One vehicle's day: its mission files, region(s), and what the plan says the missions cost."""

    vehicle: str
    files: tuple[str, ...]  # names in the plan folder
    regions: tuple[int, ...]
    items: int | None  # mission items the vehicle receives (None: no readable mission file)
    time_s: float
    energy_wh: float
    usable_energy_wh: float | None
    depth_m: tuple[float, float] | None  # shallowest and deepest item


@dataclass(frozen=True)
class Unserved:
    """A region of interest no vehicle goes to, and why."""

    roi: int
    priority: float
    reason: str


@dataclass(frozen=True)
class Idle:
    """A vehicle the plan gives no mission, and why."""

    vehicle: str
    reason: str


@dataclass(frozen=True)
class Summary:
    """The first screen of the report and what `uwmarl report` prints."""

    site: str
    samples: int
    variables: tuple[str, ...]
    vehicles_logged: tuple[str, ...]
    span_ns: tuple[int, int] | None  # first and last sample time
    planned: bool
    missions: tuple[VehicleMission, ...]
    other_files: tuple[str, ...]  # mission files no route of the plan claims
    unserved: tuple[Unserved, ...]
    idle: tuple[Idle, ...]
    alerts: tuple[Alert, ...]
    ingest_warnings: int
    verdicts: tuple[str, ...]  # the evaluation's verdict lines

    @property
    def mission_files(self) -> tuple[str, ...]:
        """Every mission file in the plan folder, by vehicle and then the others."""
        return tuple(f for m in self.missions for f in m.files) + self.other_files


def read_summary(campaign: Path, artifacts: Artifacts | None = None) -> Summary:
    """The summary of `campaign` (from its `artifacts`, when already read); raises `ArtifactError`
    naming the file and key of a damaged artifact."""
    artifacts = Artifacts.read(campaign) if artifacts is None else artifacts
    ingest = artifacts.ingest
    times = [(v.first_time_ns, v.last_time_ns) for v in ingest.vehicles.values()]
    missions, other, unserved, idle = _plan(campaign, artifacts.assignment)
    alerts = stale_alerts(campaign)
    synthetic = synthetic_alert(ingest)
    alerts += [synthetic] if synthetic is not None else []
    alerts += map_alerts(campaign, artifacts)
    alerts += recorded_warnings(_recorded(artifacts))
    return Summary(
        site=campaign.resolve().name,
        samples=ingest.samples,
        variables=tuple(ingest.variables),
        vehicles_logged=tuple(ingest.vehicles),
        span_ns=(min(t for t, _ in times), max(t for _, t in times)) if times else None,
        planned=(campaign / layout.PLAN_DIR).is_dir(),
        missions=missions,
        other_files=other,
        unserved=unserved,
        idle=idle,
        alerts=tuple(alerts),
        ingest_warnings=len(ingest.warnings),
        verdicts=evaluation_verdicts(campaign),
    )


def _plan(
    campaign: Path, doc: AssignmentFile | None
) -> tuple[tuple[VehicleMission, ...], tuple[str, ...], tuple[Unserved, ...], tuple[Idle, ...]]:
    """The plan's missions by vehicle, unclaimed mission files, regions without a vehicle and idle vehicles."""
    if doc is None:
        return (), (), (), ()
    folder = campaign / layout.PLAN_DIR
    files = sorted(p.name for p in folder.iterdir() if p.suffix in MISSION_SUFFIXES and p.is_file())
    usable = {v.id: v.usable_energy_wh for v in doc.vehicles}
    routes: dict[str, list[RouteEntry]] = {}
    for r in doc.routes:
        routes.setdefault(r.vehicle, []).append(r)
    missions = []
    for vehicle, own in sorted(routes.items()):
        mine = tuple(f for f in files if _belongs(f, vehicle))
        items, depth = _mission_items(folder, mine)
        missions.append(VehicleMission(
            vehicle=vehicle, files=mine, regions=tuple(r.roi for r in own), items=items,
            time_s=sum(r.time_s for r in own), energy_wh=sum(r.energy_wh for r in own),
            usable_energy_wh=usable.get(vehicle), depth_m=depth,
        ))  # fmt: skip
    claimed = {f for m in missions for f in m.files}
    served = {d.roi for d in doc.decisions if d.roi is not None} | {r.roi for r in doc.routes}
    reasons = {r.id: r.unassigned_reason for r in doc.rois if r.unassigned_reason}
    reasons.update((u.roi, u.reason) for u in doc.unassigned)
    unserved = tuple(
        Unserved(r.id, r.Lambda_priority, reasons.get(r.id) or _why_unserved(doc, r))
        for r in doc.rois
        if r.id not in served
    )
    idle = tuple(Idle(d.vehicle, d.reason) for d in doc.decisions if d.roi is None and d.vehicle not in routes)
    return tuple(missions), tuple(f for f in files if f not in claimed), unserved, idle


def _recorded(artifacts: Artifacts) -> Iterator[tuple[str, tuple[str, ...]]]:
    """The warnings the grid and the plan recorded, by stage, of those that ran."""
    if artifacts.grid is not None:
        yield "grid", tuple(artifacts.grid.warnings)
    if artifacts.assignment is not None:
        yield "plan", artifacts.assignment.warnings


def _belongs(file: str, vehicle: str) -> bool:
    """Whether a mission file is `vehicle`'s: named after it, alone or followed by a separator."""
    stem = Path(file).stem
    return stem == vehicle or (stem.startswith(vehicle) and stem[len(vehicle)] in "-_.")


def _mission_items(folder: Path, files: tuple[str, ...]) -> tuple[int | None, tuple[float, float] | None]:
    """The items a vehicle receives (its .plan files, else its .waypoints) and their depth range."""
    from uwmarl_cli.mission import read_mission

    chosen = [f for f in files if f.endswith(MISSION_SUFFIXES[0])] or list(files)
    if not chosen:
        return None, None
    try:
        missions = [read_mission(folder / f) for f in chosen]
    except UwmarlError:
        return None, None
    depths = [-i.alt_m for m in missions for i in m.items if i.positional]
    return sum(len(m.items) for m in missions), ((min(depths), max(depths)) if depths else None)


def _why_unserved(doc: AssignmentFile, roi: RoiEntry) -> str:
    """What the plan's numbers say about a region left without a vehicle, when it recorded no reason."""
    pairs = [p for p in doc.pairs if p.roi == roi.id]
    if pairs and not any(p.feasible for p in pairs):
        return "no vehicle can reach and survey it within its usable energy"
    if roi.slots == 0:
        return f"no vehicle left for it: {len(doc.vehicles)} vehicle(s) went to regions of higher priority"
    return f"it wanted {roi.slots} vehicle(s); none was free and able"


def evaluation_verdicts(campaign: Path) -> tuple[str, ...]:
    """The verdict lines of the campaign's evaluation summary (none without an evaluation)."""
    try:
        text = (campaign / EVALUATE_DIR / EVALUATE_SUMMARY).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return ()
    lines = (line.strip().lstrip("-*> ").strip() for line in text.splitlines())
    return tuple(line.replace("**", "") for line in lines if _VERDICT.search(line))


def depth_range(m: VehicleMission) -> str:
    """The depths a vehicle's missions go to: one depth, or shallowest to deepest."""
    if m.depth_m is None:
        return "–"
    top, bottom = (metres(d) for d in m.depth_m)
    return top if top == bottom else f"{top} to {bottom}"


def energy_share(m: VehicleMission) -> str:
    """A vehicle's planned energy, and its share of the vehicle's usable energy when the plan records it."""
    if not m.usable_energy_wh:
        return watt_hours(m.energy_wh)
    return f"{watt_hours(m.energy_wh)} ({percent(100 * m.energy_wh / m.usable_energy_wh)} of usable)"


def mission_line(m: VehicleMission) -> str:
    """One vehicle's missions in a line: files, regions, items, time, energy and depth."""
    regions = ", ".join(str(r) for r in m.regions)
    return (
        f"{m.vehicle}: upload {', '.join(m.files) or 'no mission file'} — region {regions}, "
        f"{number(m.items)} items, {duration(m.time_s)}, {energy_share(m)}, depth {depth_range(m)}"
    )


def data_line(summary: Summary) -> str:
    """What the campaign's logs hold: samples, variables, vehicle logs and when."""
    data = f"{summary.samples} samples of {', '.join(summary.variables)} from {len(summary.vehicles_logged)} vehicle log(s)"
    return data if summary.span_ns is None else f"{data}, {time_span(*summary.span_ns)}"


def summary_text(summary: Summary) -> str:
    """The summary as the terminal prints it (the warnings apart: the caller prints them as warnings)."""
    lines = [f"{summary.site}: {data_line(summary)}"]
    if not summary.planned:
        lines.append("no plan yet: `uwmarl plan CAMPAIGN --fleet FLEET` writes the missions")
    lines += [f"  {mission_line(m)}" for m in summary.missions]
    if summary.planned and not summary.missions:
        lines.append("  no mission: the plan sends no vehicle out")
    lines += [f"  other mission file: {f}" for f in summary.other_files]
    lines += [f"  region {u.roi} has no vehicle: {u.reason}" for u in summary.unserved]
    lines += [f"  {i.vehicle} has no mission: {i.reason}" for i in summary.idle]
    lines += [f"  evaluation: {v}" for v in summary.verdicts]
    return "\n".join(lines)
