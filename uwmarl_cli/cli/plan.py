"""`uwmarl plan`: regions of interest, vehicle assignment, routes and mission files."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from uwmarl_cli.cli._common import CommsOption, SurfaceEveryOption


def plan(
    campaign: Annotated[Path, typer.Argument(help="Campaign folder holding samples.parquet and grid/.")],
    fleet: Annotated[Path, typer.Option(help="Fleet file (TOML): the vehicles, their starts and energy.")],
    planner: Annotated[
        str | None,
        typer.Option(
            help="paper (the paper's Phase 1 + Phase 2 on regions of interest) or a survey planner of the "
            "whole grid: informative, greedy, lawnmower, random. Default: informative, the evaluation's "
            "best (README, plan section)."
        ),
    ] = None,
    roi: Annotated[
        str,
        typer.Option(
            help="Region criterion: significant (variance significantly above the noise floor), "
            "variance>p75, variance>X, mean>X or mean<X."
        ),
    ] = "significant",
    roi_level: Annotated[
        float, typer.Option(help="--roi significant: false-discovery rate allowed across cells.")
    ] = 0.05,
    noise_std: Annotated[
        float | None,
        typer.Option(
            help="--roi significant: the sensor's stated noise (std, variable's unit); default: from the data."
        ),
    ] = None,
    mu: Annotated[float, typer.Option(help="Weight μ of the scaled area in the priority Λ.")] = 0.5,
    beta: Annotated[float, typer.Option(help="Weight β of the scaled Phase-1 variation index Γ in Λ.")] = 0.5,
    psi: Annotated[
        float, typer.Option(help="Energy weight Ψ in cost d + Ψ·e; < 0 prefers more energy.")
    ] = -0.5,
    refine: Annotated[
        int,
        typer.Option(
            help="Split each region cell into k x k sub-cells (refused below the fleet's position accuracy)."
        ),
    ] = 2,
    assign: Annotated[
        str, typer.Option(help="paper (the paper's sorting) or optimal (assignment problem).")
    ] = "paper",
    seed: Annotated[
        int,
        typer.Option(
            help="Seed of the learning: whole grid (when train/ is not used) and region i (seed + i)."
        ),
    ] = 0,
    connectivity: Annotated[
        int, typer.Option(help="Cells joined into regions by 4 (edges) or 8 (corners too).")
    ] = 4,
    reward: Annotated[
        str, typer.Option(help="Reward for Phase 1 and thresholds: expanded or raw.")
    ] = "expanded",
    steps: Annotated[int, typer.Option(help="Phase-1 learning steps per run.")] = 3000,
    layer: Annotated[int, typer.Option(help="Depth layer of the grid to plan on.")] = 0,
    comms: CommsOption = "ideal",
    surface_every: SurfaceEveryOption = None,
) -> None:
    """Pick regions of interest, assign vehicles, plan routes and write mission files."""
    from uwmarl_cli.errors import check_choice
    from uwmarl_cli.marl.options import COMMS_MODES
    from uwmarl_cli.marl.params import REWARD_KINDS
    from uwmarl_cli.plan.options import ASSIGN_MODES, DEFAULT_PLANNER, PLANNER_NAMES, PlanOptions
    from uwmarl_cli.plan.stage import plan_campaign

    options = PlanOptions(
        planner=DEFAULT_PLANNER if planner is None else check_choice("planner", planner, PLANNER_NAMES),
        roi=roi,
        roi_level=roi_level,
        noise_std=noise_std,
        mu=mu,
        beta=beta,
        psi=psi,
        refine=refine,
        assign=check_choice("assign", assign, ASSIGN_MODES),
        seed=seed,
        connectivity=connectivity,  # type: ignore[arg-type]
        reward=check_choice("reward", reward, REWARD_KINDS),
        steps=steps,
        layer=layer,
        comms=check_choice("comms", comms, COMMS_MODES),
        surface_every_s=surface_every,
    )
    result = plan_campaign(campaign, fleet, options)
    for warning in result.warnings:
        typer.echo(f"warning: {warning}", err=True)
    if result.assignment is None:
        typer.echo(f"plan: the {options.planner} planner over the whole grid")
    else:
        typer.echo(
            f"plan: {len(result.rois)} region(s) of interest ({result.document.criterion.text}), "
            f"assignment {result.mode}, {comms} comms; Phase 1 from {result.document.phase1_visits_from}"
        )
        for decision in result.assignment.chosen(result.mode).decisions:
            where = f"RoI {decision.roi}" if decision.roi is not None else "left out"
            typer.echo(f"  {decision.vehicle}: {where} ({decision.reason})")
    for sortie in result.sorties:
        route, time = sortie.route, sortie.time
        comms_s = time.parts_s["surfacing"] + time.parts_s["channel"]
        cost = f" ({comms_s / 60:.1f} of them surfacing and on the radio)" if comms_s else ""
        file = f"{sortie.stem}.plan, " if sortie.mission is not None else ""
        where = "the whole grid" if result.assignment is None else f"RoI {route.roi}"
        typer.echo(
            f"  {sortie.vehicle}: {file}{where}, {len(route.cells)} waypoints, {time.total_s / 60:.1f} min{cost}, "
            f"{time.energy_wh:.1f} Wh; {route.end}"
        )
    for roi_id, reason in result.unassigned:
        typer.echo(f"  RoI {roi_id}: no vehicle ({reason})")
    typer.echo(f"wrote {result.folder}")
