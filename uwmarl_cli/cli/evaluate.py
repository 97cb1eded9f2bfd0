"""`uwmarl evaluate`: every method against the lawnmower at equal mission time, on simulated water."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from uwmarl_cli.cli._common import SchedulerOption, numbers


def evaluate(
    output: Annotated[Path, typer.Option("--output", "-o", help="Folder to write evaluate/ into.")],
    scenarios: Annotated[
        list[str] | None,
        typer.Argument(help="Bundled scenario names (paper-8m, river-200m, lake-500m) or scenario.toml files; default all three."),
    ] = None,
    seeds: Annotated[int, typer.Option(help="Seeds (truth worlds) per scenario.")] = 20,
    seed: Annotated[int, typer.Option(help="The first seed.")] = 0,
    budgets: Annotated[
        str, typer.Option(help="Mission time per vehicle as multiples of the Phase-0 survey's, comma-separated.")
    ] = "0.25,0.5,1,2",
    methods: Annotated[
        str, typer.Option(help="Comma-separated: lawnmower, random, greedy, informative, uwmarl, oracle.")
    ] = "lawnmower,random,greedy,informative,uwmarl,oracle",
    jobs: Annotated[int, typer.Option(help="Worker processes (one scenario and seed each).")] = 1,
    scheduler: SchedulerOption = None,
) -> None:
    """Simulate truth worlds, fly every method's missions at equal mission time, and compare the maps."""
    from uwmarl_cli.cluster import parse_scheduler
    from uwmarl_cli.evaluate import DEFAULT_SCENARIOS, EvaluateOptions
    from uwmarl_cli.evaluate import evaluate as run

    options = EvaluateOptions(
        scenarios=tuple(scenarios or DEFAULT_SCENARIOS),
        methods=tuple(m.strip() for m in methods.split(",") if m.strip()),
        budgets=numbers(budgets, "--budgets"),
        seeds=seeds,
        seed=seed,
        jobs=jobs,
        scheduler=parse_scheduler(scheduler),
    )
    result = run(output, options, progress=lambda line: typer.echo(f"  {line}", err=True))
    typer.echo(f"evaluate: {result.rows} runs ({len(options.scenarios)} scenario(s) x {len(options.methods)} methods x {len(options.budgets)} budgets x {seeds} seeds)")
    for line in result.summary.splitlines():
        if line.startswith("- ") or line.startswith("Best planner"):
            typer.echo(f"  {line.removeprefix('- ')}")
    typer.echo(f"wrote {result.folder}")
