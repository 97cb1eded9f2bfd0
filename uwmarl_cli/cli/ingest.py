"""`uwmarl ingest` and `uwmarl inspect`."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer


def ingest(
    logs: Annotated[list[Path], typer.Argument(help="Log files or folders to read.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Campaign folder to write.")],
) -> None:
    """Read logs into one table of samples (time, vehicle, position, depth, value)."""
    raise NotImplementedError


def inspect(log: Annotated[Path, typer.Argument(help="One log file.")]) -> None:
    """Print what a log holds: time span, message counts, position sources and variables."""
    raise NotImplementedError
