"""Help pages a person reads: placeholders that say what to type (`LOG...`, `CAMPAIGN`, `N`, `DIR`).

Typer shows an argument by its type (`logs... <list[Path]>`, usage `{logs}...`) and an
option by its type name (`--seed <int>`). `Command` derives every placeholder once, from
the parameter itself, so no declaration has to spell one out; an explicit `metavar=` on a
parameter still wins.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, get_args, get_origin

from typer.core import TyperArgument, TyperCommand, TyperOption

from uwmarl_cli.grid.options import PROJECTIONS
from uwmarl_cli.ingest.options import Water
from uwmarl_cli.marl.options import COMMS_MODES
from uwmarl_cli.marl.params import DECAY_UNITS, REWARD_KINDS, UNOBSERVED_FILLS
from uwmarl_cli.plan.options import ASSIGN_MODES, PLANNER_NAMES

#: Options that take one of fixed choices, as text the library checks: their placeholder is the choices.
_CHOICES: dict[str, tuple[str, ...]] = {
    "reward": REWARD_KINDS,
    "comms": COMMS_MODES,
    "decay_per": DECAY_UNITS,
    "unobserved": UNOBSERVED_FILLS,
    "planner": PLANNER_NAMES,
    "assign": ASSIGN_MODES,
    "water": tuple(Water),
    "projection": PROJECTIONS,
}
#: Placeholders of value types.
_TYPE_PLACEHOLDERS: dict[Any, str] = {int: "N", float: "X", str: "TEXT"}
#: Options whose value is better named by what it is than by its type.
_NAMED_PLACEHOLDERS = {"output": "DIR", "fleet": "FILE", "campaign": "FILE", "signing_key": "FILE"}


def argument_placeholder(param: TyperArgument) -> str:
    """`logs` taking several values → `LOG...`; `campaign` → `CAMPAIGN`."""
    name = (param.name or "value").upper().replace("_", "-")
    if param.nargs == -1:
        return f"{name.removesuffix('S')}..."
    return name


def option_placeholder(param: TyperOption) -> str:
    """The value of `--seed` → `N`, of `--output` → `DIR`, of a choice → `a|b` (`--reward raw|expanded`)."""
    if param.name in _NAMED_PLACEHOLDERS:
        return _NAMED_PLACEHOLDERS[param.name]
    described = param.type_descriptor
    choices = described.choices if described.choices is not None else _CHOICES.get(param.name or "")
    if choices is not None:
        return "|".join(str(getattr(choice, "value", choice)) for choice in choices)
    kind = described.annotation
    if get_origin(kind) is list:  # a repeated option: the placeholder of one value
        (kind,) = get_args(kind)
    if described.is_path or kind is Path:
        return described.path_type.upper()
    return _TYPE_PLACEHOLDERS.get(kind, "VALUE")


class Command(TyperCommand):
    """A subcommand whose usage line and help show readable placeholders instead of type names."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        for param in self.params:
            if param.metavar is not None:
                continue
            if isinstance(param, TyperArgument):
                param.metavar = argument_placeholder(param)
            elif isinstance(param, TyperOption) and not param.is_flag:
                param.metavar = option_placeholder(param)

    def collect_usage_pieces(self, ctx: Any) -> list[str]:
        """`[OPTIONS] CAMPAIGN` and `[OPTIONS] [INPUT...]`, as Unix manuals write them."""
        pieces = [self.options_metavar] if self.options_metavar else []
        for param in self.get_params(ctx):
            if isinstance(param, TyperArgument):
                placeholder = str(param.metavar)
                pieces.append(placeholder if param.required else f"[{placeholder}]")
        return pieces

    def format_options(self, ctx: Any, formatter: Any) -> None:
        """Arguments by their placeholder (no type name after it), then the options."""
        arguments, options = [], []
        for param in self.get_params(ctx):
            record = param.get_help_record(ctx)
            if record is None:
                continue
            if isinstance(param, TyperArgument):
                arguments.append((str(param.metavar), record[1]))
            else:
                options.append(record)
        for title, records in (("Arguments", arguments), ("Options", options)):
            if records:
                with formatter.section(title):
                    formatter.write_dl(records)
