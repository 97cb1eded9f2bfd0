"""`uwmarl evaluate`: every method against the lawnmower at equal mission time, on simulated water."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from uwmarl_cli.cli._common import SchedulerOption, listed, numbers
from uwmarl_cli.evaluate.options import EvaluateOptions

#: The defaults the flags below show and fall back to: the library's own.
_EVALUATE = EvaluateOptions()


def evaluate(
    output: Annotated[Path, typer.Option("--output", "-o", help="Folder to write evaluate/ into.")],
    scenarios: Annotated[
        list[str] | None,
        typer.Argument(
            help="Bundled scenario names (paper-8m, river-200m, lake-500m) or scenario.toml files; default all three."
        ),
    ] = None,
    seeds: Annotated[int, typer.Option(help="Seeds (truth worlds) per scenario.")] = _EVALUATE.seeds,
    seed: Annotated[int, typer.Option(help="The first seed.")] = _EVALUATE.seed,
    budgets: Annotated[
        str,
        typer.Option(help="Mission time per vehicle as multiples of the Phase-0 survey's, comma-separated."),
    ] = listed(_EVALUATE.budgets),
    methods: Annotated[
        str, typer.Option(help="Comma-separated: lawnmower, random, greedy, informative, uwmarl, oracle.")
    ] = listed(_EVALUATE.methods),
    jobs: Annotated[
        int, typer.Option(help="Worker processes (one scenario and seed each).")
    ] = _EVALUATE.jobs,
    scheduler: SchedulerOption = None,
) -> None:
    """Simulate truth worlds, fly every method's missions at equal mission time, and compare the maps."""
    from uwmarl_cli.cluster import parse_scheduler
    from uwmarl_cli.evaluate import evaluate as run

    options = EvaluateOptions(
        scenarios=tuple(scenarios or _EVALUATE.scenarios),
        methods=tuple(m.strip() for m in methods.split(",") if m.strip()),
        budgets=numbers(budgets, "--budgets"),
        seeds=seeds,
        seed=seed,
        jobs=jobs,
        scheduler=parse_scheduler(scheduler),
    )
    result = run(output, options, progress=lambda line: typer.echo(f"  {line}", err=True))
    typer.echo(
        f"evaluate: {result.rows} runs ({len(options.scenarios)} scenario(s) x {len(options.methods)} methods x {len(options.budgets)} budgets x {seeds} seeds)"
    )
    for line in result.summary.splitlines():
        if line.startswith("- ") or line.startswith("Best planner"):
            typer.echo(f"  {line.removeprefix('- ')}")
    typer.echo(f"wrote {result.folder}")
