"""`uwmarl plan`: regions of interest, vehicle assignment, routes and mission files."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from uwmarl_cli.cli._common import CommsOption, SurfaceEveryOption


def plan(
    campaign: Annotated[Path, typer.Argument(help="Campaign folder holding samples.parquet and grid/.")],
    fleet: Annotated[Path, typer.Option(help="Fleet file (TOML): the vehicles, their starts and energy.")],
    roi: Annotated[
        str, typer.Option(help="Region criterion: variance>p75, variance>X, mean>X or mean<X.")
    ] = "variance>p75",
    mu: Annotated[float, typer.Option(help="Weight μ of the scaled area in the priority Λ.")] = 0.5,
    beta: Annotated[float, typer.Option(help="Weight β of the scaled mean reward in Λ.")] = 0.5,
    psi: Annotated[
        float, typer.Option(help="Energy weight Ψ in cost d + Ψ·e; < 0 prefers more energy.")
    ] = -0.5,
    refine: Annotated[int, typer.Option(help="Split each region cell into k x k sub-cells.")] = 2,
    assign: Annotated[
        str, typer.Option(help="paper (the paper's sorting) or optimal (assignment problem).")
    ] = "paper",
    seed: Annotated[int, typer.Option(help="Seed of Phase-1 learning (region i uses seed + i).")] = 0,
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
    from uwmarl_cli.plan.stage import PlanOptions, plan_campaign

    options = PlanOptions(
        roi=roi,
        mu=mu,
        beta=beta,
        psi=psi,
        refine=refine,
        assign=assign,  # type: ignore[arg-type]  # PlanOptions checks the value
        seed=seed,
        connectivity=connectivity,  # type: ignore[arg-type]
        reward=reward,
        steps=steps,
        layer=layer,
        comms=comms,
        surface_every_s=surface_every,
    )
    result = plan_campaign(campaign, fleet, options)
    chosen = result.assignment.chosen(result.mode)
    typer.echo(f"plan: {len(result.rois)} region(s) of interest, assignment {result.mode}, {comms} comms")
    for decision in chosen.decisions:
        where = f"RoI {decision.roi}" if decision.roi is not None else "left out"
        typer.echo(f"  {decision.vehicle}: {where} ({decision.reason})")
    for route, time in zip(result.routes, result.times, strict=True):
        comms_s = time.parts_s["surfacing"] + time.parts_s["channel"]
        cost = f" ({comms_s / 60:.1f} of them surfacing and on the radio)" if comms_s else ""
        typer.echo(
            f"  {route.vehicle}: {len(route.cells)} waypoints, {time.total_s / 60:.1f} min{cost}, "
            f"{time.energy_wh:.1f} Wh; {route.end}"
        )
    typer.echo(f"wrote {result.folder}")
