"""The whole chain in one call: ingest → grid → train → (sweep) → plan → report, per site.

On a Dask cluster (`RunOptions.scheduler`) the sites still run one after another here; each
site's ingest reads its files and its sweep learns its chunks of runs on the cluster, through
one connection held for the whole run. Every artifact is written here, as in a local run, so
the bytes are the same.

A stage is reused when the manifest in its folder records exactly what the stage's own
`expected_manifest` gives (tool version, stage, parameters, and the SHA-256 of every input
file) and each output file the manifest vouches for still has its recorded hash; otherwise it
is recomputed. Asking the stage, never re-deriving its manifest here, keeps the two from
drifting apart. Because each stage's inputs include the artifacts of the stages before it, a
changed parameter recomputes its stage and, through the changed hashes, the stages after it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from uwmarl_cli import layout, manifest
from uwmarl_cli._atomic import (
    MANIFEST_NAME,
    changed_files,
    check_replaceable_dir,
    locked,
    manifest_damage,
)
from uwmarl_cli.errors import ArtifactError, ConfigError, InputError

if TYPE_CHECKING:
    from uwmarl_cli.cluster import Scheduler
    from uwmarl_cli.grid import GridOptions
    from uwmarl_cli.ingest import IngestOptions
    from uwmarl_cli.marl.options import SweepOptions, TrainOptions
    from uwmarl_cli.plan.options import PlanOptions

#: The example fleet of the two BlueROV2s that recorded the bundled sample campaign.
SAMPLE_FLEET = layout.DATASETS_DIR / "fleet.toml"

Status = Literal["reused", "computed", "skipped"]


@dataclass(frozen=True)
class Site:
    """One place surveyed: its logs, the fleet file that plans its next survey (None: no plan), and
    the vehicle a campaign file names for some of the files."""

    name: str
    inputs: tuple[Path, ...]
    fleet: Path | None = None
    vehicle_names: Mapping[Path, str] = field(default_factory=dict)


def _default_ingest() -> IngestOptions:
    from uwmarl_cli.ingest import IngestOptions

    return IngestOptions()


def _default_grid() -> GridOptions:
    from uwmarl_cli.grid import GridOptions

    return GridOptions()


def _default_train() -> TrainOptions:
    from uwmarl_cli.marl.options import TrainOptions

    return TrainOptions()


def _default_plan() -> PlanOptions:
    from uwmarl_cli.plan.options import PlanOptions

    return PlanOptions()


@dataclass(frozen=True)
class RunOptions:
    """Every stage's parameters; `sweep` None leaves the (slow) parameter study out.

    `scheduler` is where ingest reads files and the sweep runs its chunks (it replaces their
    options' own); None: here.
    """

    ingest: IngestOptions = field(default_factory=_default_ingest)
    grid: GridOptions = field(default_factory=_default_grid)
    train: TrainOptions = field(default_factory=_default_train)
    sweep: SweepOptions | None = None
    plan: PlanOptions = field(default_factory=_default_plan)
    scheduler: Scheduler | None = None


@dataclass(frozen=True)
class StageOutcome:
    """What the run did with one stage of one site."""

    site: str
    stage: str
    status: Status
    folder: Path
    note: str = ""


@dataclass(frozen=True)
class RunResult:
    """Every site's campaign folder and stage outcomes, and the page to open."""

    output: Path
    campaigns: dict[str, Path]  # site name → campaign folder
    outcomes: tuple[StageOutcome, ...]
    report: Path  # the site's report, or the index across sites


def sample_sites() -> tuple[Site, ...]:
    """The bundled sample campaign: one site per sub-folder, planned with the example fleet."""
    folder = layout.SAMPLE_CAMPAIGN_DIR
    if not folder.is_dir():
        raise InputError(folder, "the bundled sample campaign is not here (it ships with a source checkout)")
    sites = tuple(
        Site(p.name, (p,), SAMPLE_FLEET) for p in sorted(folder.iterdir()) if p.is_dir() and p.name[0] != "."
    )
    if not sites:
        raise InputError(folder, "the sample campaign holds no site folder")
    return sites


def campaign_sites(path: Path, fleet: Path | None) -> tuple[tuple[Site, ...], IngestOptions]:
    """The sites of a campaign file (one site when it names none) and its ingest options.

    A site's inputs are its folder and the files of the vehicles that name it.
    """
    from uwmarl_cli.campaign import load_campaign

    campaign = load_campaign(path)
    source = campaign.source or path
    if not campaign.sites:
        name = campaign.name or source.parent.resolve().name
        return (Site(name, campaign.inputs, fleet, campaign.vehicle_names),), campaign.options
    sites = []
    for site in campaign.sites:
        vehicles = [v for v in campaign.vehicles if v.site == site.name]
        files = [f for v in vehicles for f in v.files]
        inputs = ([site.folder] if site.folder is not None else []) + files
        if not inputs:
            raise ConfigError(f"{source}: site {site.name!r} has no folder and no vehicle's files")
        names = {f: v.name for v in vehicles for f in v.files}
        sites.append(Site(site.name, tuple(inputs), fleet, names))
    homeless = [v.name for v in campaign.vehicles if v.site is None]
    if homeless:
        raise ConfigError(f'{source}: vehicle(s) {", ".join(homeless)} name no site; add site = "..."')
    return tuple(sites), campaign.options


def run_pipeline(
    sites: Sequence[Site],
    output: Path,
    options: RunOptions | None = None,
    on_stage: Callable[[StageOutcome], None] | None = None,
    rebuild: bool = False,
) -> RunResult:
    """Run every stage for every site, reusing unchanged artifacts; return where everything went.

    One site is written to `output` itself; several go to `output/<site>/`, with an index page
    `output/index.html` across them and a manifest at the top that marks the folder as uwmarl's.
    `rebuild` recomputes every stage, and first turns each damaged `manifest.json` into one that
    vouches for nothing, so the folder counts as uwmarl's again. The output folders are locked
    while the run writes them. Raises `OutputError`, before anything is written, when `output`
    holds files uwmarl did not write or another process is writing it, `ConfigError` or
    `InputError` when a fleet file is not a valid one, and `ClusterError`, before any stage
    runs, when `options.scheduler` cannot be used.
    """
    from uwmarl_cli.cluster import connect
    from uwmarl_cli.plan.fleet import load_fleet
    from uwmarl_cli.report import REPORT_HTML, build_index

    options = options or RunOptions()
    names = [s.name for s in sites]
    if not sites:
        raise ConfigError("run: no site to process")
    if len(set(names)) != len(names):
        raise ConfigError(f"run: site names must be unique, got {', '.join(names)}")
    for fleet in sorted({s.fleet for s in sites if s.fleet is not None}):
        load_fleet(fleet)  # a plan's fleet file is refused now, not after the stages before it ran
    campaigns = {s.name: output if len(sites) == 1 else output / s.name for s in sites}
    if rebuild:
        _repair_manifests(output, [(s, campaigns[s.name]) for s in sites], options)
    check_replaceable_dir(output)
    outcomes: list[StageOutcome] = []
    # The stages' own `connect` takes this connection: one for the run, checked before any stage.
    with connect(options.scheduler), locked(output):
        if len(sites) > 1:
            # Written first, so a rerun after an interruption still finds the folder is uwmarl's.
            manifest.write(output, manifest.build("run", {"sites": names}, []))
        for site in sites:
            with locked(campaigns[site.name]):
                for outcome in _run_site(site, campaigns[site.name], options, rebuild):
                    outcomes.append(outcome)
                    if on_stage is not None:
                        on_stage(outcome)
        if len(sites) == 1:
            report = campaigns[sites[0].name] / layout.REPORT_DIR / REPORT_HTML
        else:
            report = build_index(output / layout.INDEX_HTML, campaigns)
    return RunResult(output=output, campaigns=campaigns, outcomes=tuple(outcomes), report=report)


def _repair_manifests(output: Path, sites: Sequence[tuple[Site, Path]], options: RunOptions) -> None:
    """Replace each damaged manifest of a folder the run writes by one that vouches for no output.

    Such a manifest says "uwmarl's, nothing trusted": the stage is recomputed and its folder
    replaced as a whole. A skipped stage's folder is not the run's to touch.
    """
    folders = [(output, "run" if len(sites) > 1 else "ingest")]
    for site, campaign in sites:
        folders += [(step.folder, step.name) for step in _steps(site, campaign, options) if not step.skipped]
    for folder, stage in folders:
        if folder.is_dir() and manifest_damage(folder) is not None:
            manifest.write(folder, manifest.Manifest(stage, outputs={}))


@dataclass(frozen=True)
class _Step:
    """A stage as the pipeline sees it: its folder, what it would record, and how to compute it."""

    name: str
    folder: Path
    expected: Callable[[], manifest.Manifest]
    compute: Callable[[], object]
    skipped: str = ""  # why the options leave this stage out; empty when it runs


def _run_site(site: Site, campaign: Path, options: RunOptions, rebuild: bool) -> Iterator[StageOutcome]:
    """Run the site's stages in order (each, with `rebuild`), yielding each outcome as soon as it is known."""
    for step in _steps(site, campaign, options):
        if step.skipped:
            # An earlier run's folder stays: the report marks it if its inputs have changed since.
            kept = "; the folder of an earlier run is kept" if (step.folder / MANIFEST_NAME).is_file() else ""
            yield StageOutcome(site.name, step.name, "skipped", step.folder, step.skipped + kept)
        elif not rebuild and is_current(step.folder, step.expected()):
            yield StageOutcome(site.name, step.name, "reused", step.folder)
        else:
            step.compute()
            yield StageOutcome(site.name, step.name, "computed", step.folder)


def _never() -> Any:
    raise AssertionError("a skipped stage was asked for its manifest or to compute")


def _steps(site: Site, campaign: Path, options: RunOptions) -> list[_Step]:
    """The site's stages in order, those the options leave out marked as skipped."""
    from uwmarl_cli import grid, ingest, report
    from uwmarl_cli.marl import stage as train
    from uwmarl_cli.marl import sweep
    from uwmarl_cli.plan import stage as plan

    fleet, names = site.fleet, site.vehicle_names
    ingest_options = replace(options.ingest, scheduler=options.scheduler)
    sweep_config = None if options.sweep is None else replace(options.sweep, scheduler=options.scheduler)
    return [
        _Step("ingest", campaign, lambda: ingest.expected_manifest(site.inputs, ingest_options, vehicle_names=names),
              lambda: ingest.ingest(site.inputs, campaign, ingest_options, vehicle_names=names)),
        _Step("grid", campaign / layout.GRID_DIR, lambda: grid.expected_manifest(campaign, options.grid),
              lambda: grid.grid_campaign(campaign, options.grid)),
        _Step("train", campaign / layout.TRAIN_DIR, lambda: train.expected_manifest(campaign, options.train),
              lambda: train.train(campaign, options.train)),
        _Step("sweep", campaign / layout.SWEEP_DIR, _never, _never, "no `sweep`") if sweep_config is None
        else _Step("sweep", campaign / layout.SWEEP_DIR, lambda: sweep.expected_manifest(campaign, sweep_config),
                   lambda: sweep.sweep(campaign, sweep_config)),
        _Step("plan", campaign / layout.PLAN_DIR, _never, _never, "no fleet file") if fleet is None
        else _Step("plan", campaign / layout.PLAN_DIR, lambda: plan.expected_manifest(campaign, fleet, options.plan),
                   lambda: plan.plan_campaign(campaign, fleet, options.plan)),
        _Step("report", campaign / layout.REPORT_DIR, lambda: report.expected_manifest(campaign),
              lambda: report.build_report(campaign)),
    ]  # fmt: skip


def is_current(folder: Path, expected: manifest.Manifest) -> bool:
    """True when `folder`'s manifest records exactly the version, stage, parameters and inputs of
    `expected`, and every output file it vouches for (its `outputs`, name → SHA-256) is unchanged."""
    try:
        recorded = manifest.read(folder)
    except ArtifactError:
        return False
    if recorded.unsealed() != expected.as_read():
        return False
    return recorded.outputs is None or _outputs_intact(folder, recorded.outputs)


def _outputs_intact(folder: Path, outputs: dict[str, str]) -> bool:
    """Whether each file a manifest vouches for still has its recorded SHA-256.

    A manifest that vouches for nothing was left by an interrupted write: its outputs may be
    half old, half new, so nothing in the folder is trusted.
    """
    return bool(outputs) and not changed_files(folder, outputs.items())
