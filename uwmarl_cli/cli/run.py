"""`uwmarl run` (the whole chain, reusing unchanged stages) and `uwmarl report`."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from uwmarl_cli.cli._common import FILE_KEYS, SchedulerOption, in_flags
from uwmarl_cli.cli._memory import return_freed_memory
from uwmarl_cli.cli.ingest import given_flags, ingest_options, takes_ingest_flags
from uwmarl_cli.errors import ConfigError, OptionError, check_choice
from uwmarl_cli.grid.options import GridOptions
from uwmarl_cli.marl.options import COMMS_MODES, SweepOptions, TrainOptions
from uwmarl_cli.marl.params import REWARD_KINDS
from uwmarl_cli.plan.options import ASSIGN_MODES, PLANNER_NAMES, PlanOptions

if TYPE_CHECKING:
    from uwmarl_cli.marl.options import CommsMode
    from uwmarl_cli.run import StageOutcome

#: The defaults the flags below show and fall back to: the library's own (one flag may fill
#: several stages' options: `--steps` is train's and each plan region's, which agree).
_GRID = GridOptions()
_TRAIN = TrainOptions()
_SWEEP = SweepOptions()
_PLAN = PlanOptions()


@takes_ingest_flags
def run(
    ctx: typer.Context,
    output: Annotated[Path, typer.Option("-o", "--output", help="Folder to write the campaign(s) into.")],
    inputs: Annotated[
        list[Path] | None,
        typer.Argument(
            help="Log files or folders of one site; none: the bundled sample campaign (a site per folder)."
        ),
    ] = None,
    campaign: Annotated[
        Path | None, typer.Option(help="Campaign file (TOML) naming the sites and their logs.")
    ] = None,
    fleet: Annotated[
        Path | None, typer.Option(help="Fleet file (TOML) for the plan; without one the plan is skipped.")
    ] = None,
    rows: Annotated[int | None, typer.Option(help="Grid rows (default 4).")] = _GRID.rows,
    cols: Annotated[int | None, typer.Option(help="Grid columns (default 4).")] = _GRID.cols,
    cell_size_m: Annotated[
        float | None, typer.Option(help="Square cells of this size (m) instead.")
    ] = _GRID.cell_size_m,
    min_samples: Annotated[
        int, typer.Option(help="Cells with fewer samples are unobserved.")
    ] = _GRID.min_samples,
    agents: Annotated[int, typer.Option(help="Phase-1 agents sharing one Q-table.")] = _TRAIN.agents,
    steps: Annotated[
        int, typer.Option(help="Phase-1 learning steps of train and of each plan region.")
    ] = _TRAIN.steps,
    reward: Annotated[
        str, typer.Option(help="expanded (100 ** sqrt variance) or raw (variance).")
    ] = _TRAIN.reward,
    seed: Annotated[int, typer.Option(help="Seed of every learning run.")] = _TRAIN.seed,
    sweep: Annotated[bool, typer.Option(help="Also run the parameter study (slower).")] = False,
    sweep_seeds: Annotated[
        int, typer.Option(help="Seeds per parameter setting of the study.")
    ] = _SWEEP.seeds,
    sweep_steps: Annotated[int, typer.Option(help="Steps per run of the study.")] = _SWEEP.steps,
    comms: Annotated[
        str,
        typer.Option(
            help="How vehicles share updates in train, the study and plan: ideal, surface or underwater."
        ),
    ] = _TRAIN.comms,
    surface_every: Annotated[
        float | None,
        typer.Option(
            help="underwater: seconds between surfacings in train and plan (the study compares several)."
        ),
    ] = _TRAIN.surface_every_s,
    planner: Annotated[
        str,
        typer.Option(
            help="Plan with paper (Phase 1 + Phase 2) or informative (the evaluation's best), greedy, "
            "lawnmower, random."
        ),
    ] = _PLAN.planner,
    roi: Annotated[
        str,
        typer.Option(help="Region criterion: significant, variance>p75, variance>X, mean>X or mean<X."),
    ] = _PLAN.roi,
    assign: Annotated[str, typer.Option(help="paper (the paper's sorting) or optimal.")] = _PLAN.assign,
    rebuild: Annotated[
        bool,
        typer.Option(help="Recompute every stage, also in folders whose manifest.json is damaged."),
    ] = False,
    scheduler: SchedulerOption = None,
) -> None:
    """Run ingest, grid, train, (sweep), plan and report, reusing stages whose inputs are unchanged."""
    return_freed_memory()
    from uwmarl_cli.campaign import FIELD_KEYS
    from uwmarl_cli.cluster import parse_scheduler
    from uwmarl_cli.run import RunOptions, Site, campaign_sites, run_pipeline, sample_sites

    # Ingest reads the variables given (the first one is gridded and planned); default the water temperature.
    ingest = ingest_options(ctx.params)
    if campaign is not None:
        if given := given_flags(ctx):
            raise ConfigError(
                f"--campaign {campaign}: give ingest options in the campaign file, not {given[0]}"
            )
        if inputs:
            raise ConfigError(f"--campaign {campaign}: give either a campaign file or logs, not both")
        sites, ingest = campaign_sites(campaign, fleet)
        # A hint about an option the campaign file gave names its key there, not a flag.
        ctx.meta[FILE_KEYS] = {f: k for f, k in FIELD_KEYS.items() if not (f == "scheduler" and scheduler)}
    elif inputs:
        # realpath, not resolve: a link loop at `output` is refused by the run, in one line.
        sites = (Site(Path(os.path.realpath(output)).name, tuple(inputs), fleet),)
    else:
        sites = tuple(Site(s.name, s.inputs, fleet or s.fleet) for s in sample_sites())
    kind = check_choice("reward", reward, REWARD_KINDS)
    sharing = check_choice("comms", comms, COMMS_MODES)
    options = RunOptions(
        ingest=ingest,
        grid=GridOptions(
            rows=rows,
            cols=cols,
            cell_size_m=cell_size_m,
            min_samples=min_samples,
            variable=ingest.variables[0].column,
        ),
        train=TrainOptions(
            agents=agents, steps=steps, seed=seed, reward=kind, comms=sharing, surface_every_s=surface_every
        ),
        sweep=_study(sweep_seeds, sweep_steps, sharing) if sweep else None,
        plan=PlanOptions(
            planner=check_choice("planner", planner, PLANNER_NAMES),
            roi=roi,
            assign=check_choice("assign", assign, ASSIGN_MODES),
            seed=seed,
            reward=kind,
            steps=steps,
            comms=sharing,
            surface_every_s=surface_every,
        ),
        # The command line's scheduler wins over the campaign file's.
        scheduler=parse_scheduler(scheduler) if scheduler else ingest.scheduler,
    )

    def show(outcome: StageOutcome) -> None:
        typer.echo(
            f"{outcome.site}: {outcome.stage:<7} {outcome.status}"
            + (f" ({in_flags(outcome.note)})" if outcome.note else "")
        )

    result = run_pipeline(sites, output, options, on_stage=show, rebuild=rebuild)
    typer.echo(f"report: {result.report}")


def _study(seeds: int, steps: int, comms: CommsMode) -> SweepOptions:
    """The study's configuration, its seeds and steps refused as `--sweep-seeds` and `--sweep-steps`
    (`--steps` is train's and plan's)."""
    try:
        return SweepOptions(seeds=seeds, steps=steps, comms=comms)
    except OptionError as exc:
        field = {"seeds": "sweep_seeds", "steps": "sweep_steps"}.get(exc.field, exc.field)
        raise OptionError(field, exc.value, exc.problem) from None


def report(
    campaign: Annotated[
        Path, typer.Argument(help="Campaign folder (holding ingest.json and the stage folders).")
    ],
) -> None:
    """Write CAMPAIGN/report/index.html: one self-contained page with every figure and table."""
    from uwmarl_cli.report import build_report, read_summary, summary_text

    page = build_report(campaign)
    summary = read_summary(campaign)
    typer.echo(summary_text(summary))
    for alert in summary.alerts:
        typer.echo(f"warning: {alert.text}", err=True)
    typer.echo(f"wrote {page}")
