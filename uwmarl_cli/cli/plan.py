"""`uwmarl plan`: regions of interest, vehicle assignment, routes and mission files."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from uwmarl_cli.cli._common import CommsOption, SurfaceEveryOption
from uwmarl_cli.errors import check_choice
from uwmarl_cli.marl.options import COMMS_MODES
from uwmarl_cli.marl.params import REWARD_KINDS
from uwmarl_cli.plan.options import ASSIGN_MODES, PLANNER_NAMES, PlanOptions

#: The defaults the flags below show and fall back to: the library's own.
_PLAN = PlanOptions()


def plan(
    campaign: Annotated[Path, typer.Argument(help="Campaign folder holding samples.parquet and grid/.")],
    fleet: Annotated[Path, typer.Option(help="Fleet file (TOML): the vehicles, their starts and energy.")],
    planner: Annotated[
        str,
        typer.Option(
            help="paper (the paper's Phase 1 + Phase 2 on regions of interest) or a survey planner of the "
            "whole grid: informative (the evaluation's best: README, plan section), greedy, lawnmower, random."
        ),
    ] = _PLAN.planner,
    roi: Annotated[
        str,
        typer.Option(
            help="Region criterion: significant (variance significantly above the noise floor), "
            "variance>p75, variance>X, mean>X or mean<X."
        ),
    ] = _PLAN.roi,
    roi_level: Annotated[
        float, typer.Option(help="--roi significant: false-discovery rate allowed across cells.")
    ] = _PLAN.roi_level,
    noise_std: Annotated[
        float | None,
        typer.Option(
            help="--roi significant: the sensor's stated noise (std, variable's unit); default: from the data."
        ),
    ] = _PLAN.noise_std,
    mu: Annotated[float, typer.Option(help="Weight μ of the scaled area in the priority Λ.")] = _PLAN.mu,
    beta: Annotated[
        float, typer.Option(help="Weight β of the scaled Phase-1 variation index Γ in Λ.")
    ] = _PLAN.beta,
    psi: Annotated[
        float, typer.Option(help="Energy weight Ψ in cost d + Ψ·e; < 0 prefers more energy.")
    ] = _PLAN.psi,
    refine: Annotated[
        int,
        typer.Option(
            help="Split each region cell into k x k sub-cells (refused below the fleet's position accuracy)."
        ),
    ] = _PLAN.refine,
    assign: Annotated[
        str, typer.Option(help="paper (the paper's sorting) or optimal (assignment problem).")
    ] = _PLAN.assign,
    seed: Annotated[
        int,
        typer.Option(
            help="Seed of the learning: whole grid (when train/ is not used) and region i (seed + i)."
        ),
    ] = _PLAN.seed,
    connectivity: Annotated[
        int, typer.Option(help="Cells joined into regions by 4 (edges) or 8 (corners too).")
    ] = _PLAN.connectivity,
    reward: Annotated[
        str, typer.Option(help="Reward for Phase 1 and thresholds: expanded or raw.")
    ] = _PLAN.reward,
    steps: Annotated[int, typer.Option(help="Phase-1 learning steps per run.")] = _PLAN.steps,
    layer: Annotated[int, typer.Option(help="Depth layer of the grid to plan on.")] = _PLAN.layer,
    comms: CommsOption = _PLAN.comms,
    surface_every: SurfaceEveryOption = _PLAN.surface_every_s,
) -> None:
    """Pick regions of interest, assign vehicles, plan routes and write mission files."""
    from uwmarl_cli.plan.stage import plan_campaign

    options = PlanOptions(
        planner=check_choice("planner", planner, PLANNER_NAMES),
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
