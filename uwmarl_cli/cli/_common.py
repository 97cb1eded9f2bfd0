"""What every subcommand shares: turning the project's errors into one line and exit code 1."""

from __future__ import annotations

import functools
import re
from collections.abc import Callable
from typing import Annotated, ParamSpec, TypeVar

import typer
from typer._click.globals import get_current_context
from typer.core import TyperOption

from uwmarl_cli._atomic import os_reason
from uwmarl_cli.errors import ConfigError, OptionError, UwmarlError

P = ParamSpec("P")
R = TypeVar("R")


def fail(message: str) -> typer.Exit:
    """Print `error: message` on stderr and return the exit to raise."""
    typer.echo(f"error: {message}", err=True)
    return typer.Exit(code=1)


def reports_errors(func: Callable[P, R]) -> Callable[P, R]:
    """Wrap a command so a `UwmarlError`, an operating-system error or running out of memory prints as
    `error: …` and exits 1, with no traceback; a refused option is named by the command's flag."""

    @functools.wraps(func)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return func(*args, **kwargs)
        except OptionError as exc:
            raise fail(option_line(exc)) from None
        except UwmarlError as exc:
            raise fail(in_flags(str(exc))) from None
        except MemoryError as exc:
            raise fail(f"out of memory ({exc}); ask for fewer steps, runs, agents or cells") from None
        except OSError as exc:
            # The library names the file where it knows what it was doing; this catches the
            # rest (a full disk or a permission met deep in a library), which still names the file.
            raise fail(os_error_line(exc)) from None

    return wrapper


#: Library fields whose command-line parameter has another name (`IngestOptions.variables` is `--variable`).
PARAMETERS = {
    "variables": "variable",
    "csv_columns": "csv_column",
    "time_offset_s": "time_offset",
    "timeout_s": "timeout",
    "max_time_s": "max_time",
    "surface_every_s": "surface_every",
    "region_file": "region",
}


#: The library field each renamed command-line parameter fills (`time_offset` fills `time_offset_s`).
FIELDS = {parameter: field for field, parameter in PARAMETERS.items()}

#: `ctx.meta` key: the library fields the running command took from a file, not from its flags,
#: each with that file's key (`run --campaign`'s ingest options: `variables` is `ingest.variables`).
FILE_KEYS = "uwmarl.file_keys"


def _option(field: str) -> TyperOption | None:
    """The running command's option that fills the library field `field`, if it has one and the
    field's value came from it."""
    ctx = get_current_context(silent=True)
    if ctx is None or field in ctx.meta.get(FILE_KEYS, {}):
        return None
    name = PARAMETERS.get(field, field)
    return next((p for p in ctx.command.params if isinstance(p, TyperOption) and p.name in (field, name)), None)


def flag_of(field: str) -> str | None:
    """The running command's flag for the library field `field` (`variables`: `--variable`), if it has one."""
    param = _option(field)
    flags = [opt for opt in param.opts if opt.startswith("--")] if param is not None else []
    return max(flags, key=len) if flags else None


def option_line(exc: OptionError) -> str:
    """A refused option as the running command's user gave it: by its flag (`--water 'salty': …`;
    a switch, which takes no value, `--strict: …`), or as the library says it when the command has none."""
    param, flag = _option(exc.field), flag_of(exc.field)
    if param is None or flag is None:
        return in_flags(str(exc))
    return in_flags(f"{flag}: {exc.problem}" if param.is_flag else exc.named(flag))


#: A library message names an option by its field in backquotes: "map them with `csv_columns` KEY=NAME".
_FIELD = re.compile(r"`([a-z][a-z0-9_]*)`")


def in_flags(text: str) -> str:
    """A library message as the running command's user says it: each `field` it names that the
    command takes, as its flag (`csv_columns`: --csv-column), or as the key of the file the command
    took it from; the others as the library wrote them."""
    ctx = get_current_context(silent=True)
    keys = ctx.meta.get(FILE_KEYS, {}) if ctx is not None else {}
    return _FIELD.sub(lambda m: keys.get(m.group(1)) or flag_of(m.group(1)) or m.group(0), text)


def os_error_line(exc: OSError) -> str:
    """One line for an OS error: the file it concerns (both, for a rename) and the reason."""
    where = ": ".join(str(name) for name in (exc.filename, exc.filename2) if name is not None)
    return f"{where}: {os_reason(exc)}" if where else os_reason(exc)


#: `--comms` and `--surface-every`, as train, plan and run take them.
CommsOption = Annotated[
    str,
    typer.Option("--comms", help="How vehicles share updates: ideal, surface (slotted radio) or underwater."),
]
SurfaceEveryOption = Annotated[
    float | None,
    typer.Option(
        "--surface-every", help="underwater: seconds between surfacings (default: the longest time per cell)."
    ),
]


def numbers(text: str, option: str) -> tuple[float, ...]:
    """Parse a comma-separated list of numbers given to `option`."""
    try:
        return tuple(float(part) for part in text.split(","))
    except ValueError:
        raise ConfigError(f"{option} {text!r}: expected comma-separated numbers") from None


def listed(values: tuple[float | str, ...]) -> str:
    """A library default list as its comma-separated flag reads it (`50,100`, not `50.0,100.0`)."""
    return ",".join(f"{v:g}" if isinstance(v, float) else str(v) for v in values)


#: `--scheduler`, as every command that cuts its work into tasks takes it (`uwmarl_cli.cluster`).
SchedulerOption = Annotated[
    str | None,
    typer.Option(
        "--scheduler",
        help="Run the work in chunks on a Dask cluster: a running `dask scheduler`'s address, or "
        "local:N worker processes on this machine (--jobs is then unused).",
        metavar="tcp://HOST:PORT|local:N",
    ),
]
