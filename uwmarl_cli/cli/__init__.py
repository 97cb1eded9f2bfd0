"""The `uwmarl` command: each subcommand parses, validates, calls one library function, reports.

Heavy libraries (pandas, numpy, matplotlib, scipy, pyproj) are imported inside the commands,
never at module level, so `uwmarl --help` starts instantly. Every command is wrapped by
`reports_errors`, which turns a `UwmarlError` into one `error: …` line and exit code 1.
"""

from __future__ import annotations

from collections.abc import Callable

import typer

from uwmarl_cli import __version__
from uwmarl_cli.cli import evaluate as _evaluate
from uwmarl_cli.cli import grid as _grid
from uwmarl_cli.cli import ingest as _ingest
from uwmarl_cli.cli import plan as _plan
from uwmarl_cli.cli import run as _run
from uwmarl_cli.cli import train as _train
from uwmarl_cli.cli import upload as _upload
from uwmarl_cli.cli._common import reports_errors
from uwmarl_cli.cli._help import Command

app = typer.Typer(
    name="uwmarl",
    help="From a folder of underwater-vehicle logs to variance maps, learned policies and missions.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)

# In pipeline order: `uwmarl --help` lists them so.
_COMMANDS: dict[str, Callable[..., None]] = {
    "ingest": _ingest.ingest,
    "inspect": _ingest.inspect,
    "grid": _grid.grid,
    "train": _train.train,
    "sweep": _train.sweep,
    "plan": _plan.plan,
    "upload": _upload.upload,
    "run": _run.run,
    "report": _run.report,
    "evaluate": _evaluate.evaluate,
}
for _name, _func in _COMMANDS.items():
    # Click cuts a summary drawn from the docstring at 45 characters: give it the whole first line.
    _summary = (_func.__doc__ or "").strip().splitlines()[0]
    app.command(_name, short_help=_summary, cls=Command)(reports_errors(_func))


def _version(value: bool) -> None:
    if value:
        typer.echo(f"uwmarl {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """From a folder of underwater-vehicle logs to variance maps, learned policies and missions."""


def main() -> None:
    """Entry point of the `uwmarl` console script."""
    app()
