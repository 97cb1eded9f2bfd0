"""Each command's option defaults are its library options' defaults: the help page shows what a
notebook user of the same dataclass gets, and a changed default cannot drift between the two.

The commands read them from the dataclasses (`_TRAIN.agents`, `listed(_SWEEP.a_half)`); the
tests check what the help page then shows, and that no default is written out by hand again.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
from pathlib import Path
from typing import Any

import pytest
import typer

from uwmarl_cli.cli import app
from uwmarl_cli.evaluate import EvaluateOptions
from uwmarl_cli.grid import GridOptions
from uwmarl_cli.ingest import IngestOptions
from uwmarl_cli.marl.options import SweepOptions, TrainOptions
from uwmarl_cli.plan.options import PlanOptions

#: The command's options: each the library options its flags fill, and flags named otherwise there
#: (`run`'s sweep flags are only those two: its other flags fill the single runs' options).
COMMANDS: dict[str, tuple[tuple[Any, dict[str, str]], ...]] = {
    "ingest": ((IngestOptions(), {"time_offset": "time_offset_s"}),),
    "grid": ((GridOptions(), {}),),
    "train": ((TrainOptions(), {"surface_every": "surface_every_s"}),),
    "sweep": ((SweepOptions(), {}),),
    "plan": ((PlanOptions(), {"surface_every": "surface_every_s"}),),
    "evaluate": ((EvaluateOptions(), {}),),
    "run": (
        (IngestOptions(), {"time_offset": "time_offset_s"}),
        (GridOptions(), {}),
        (TrainOptions(), {"surface_every": "surface_every_s"}),
        (SweepOptions(), {"sweep_seeds": "seeds", "sweep_steps": "steps"}),
        (PlanOptions(), {"surface_every": "surface_every_s"}),
    ),
}


def _as_field(cli_default: object, field_default: object) -> object:
    """The command-line default read as the field's type: a comma-separated list as a tuple."""
    if isinstance(cli_default, str) and isinstance(field_default, tuple):
        kind = type(field_default[0]) if field_default else str
        return tuple(kind(part) for part in cli_default.split(",") if part)
    return cli_default


def _pairs(command: str) -> list[tuple[str, object, object]]:
    params = typer.main.get_command(app).commands[command].params  # type: ignore[attr-defined]
    pairs = []
    for options, renamed in COMMANDS[command]:
        fields = {f.name for f in dataclasses.fields(options)}
        for param in params:
            name = renamed.get(param.name, param.name)
            if command == "run" and isinstance(options, SweepOptions) and param.name not in renamed:
                continue
            if param.param_type_name == "option" and name in fields and param.default is not None:
                field_default = getattr(options, name)
                flag = max(param.opts, key=len)
                pairs.append((f"{flag} ({type(options).__name__}.{name})", param.default, field_default))
    return pairs


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_every_option_default_is_the_library_default(command: str) -> None:
    pairs = _pairs(command)
    assert len(pairs) >= 3, f"{command}: too few options matched a library field to check"
    for flag, cli_default, field_default in pairs:
        assert _as_field(cli_default, field_default) == field_default, flag


def _literal_defaults(function: ast.FunctionDef) -> list[str]:
    """The parameters of `function` whose default is written out (a constant other than None)."""
    args = [*function.args.args, *function.args.kwonlyargs]
    defaults = [*([None] * (len(function.args.args) - len(function.args.defaults))), *function.args.defaults]
    defaults += function.args.kw_defaults
    return [
        arg.arg
        for arg, default in zip(args, defaults, strict=True)
        if isinstance(default, ast.Constant) and default.value is not None
    ]


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_no_option_that_a_library_field_holds_has_its_default_written_out(command: str) -> None:
    callback = typer.main.get_command(app).commands[command].callback  # type: ignore[attr-defined]
    source = Path(inspect.getsourcefile(inspect.unwrap(callback)) or "")
    tree = ast.parse(source.read_text(encoding="utf-8"))
    function = next(n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name == command)
    fields = {f.name for options, _ in COMMANDS[command] for f in dataclasses.fields(options)}
    renamed = {cli: lib for _, names in COMMANDS[command] for cli, lib in names.items()}
    written = [name for name in _literal_defaults(function) if renamed.get(name, name) in fields]
    assert written == []


def test_the_ingest_flags_defaults_are_the_library_defaults_not_written_out() -> None:
    from uwmarl_cli.cli import ingest as cli_ingest

    tree = ast.parse(Path(cli_ingest.__file__).read_text(encoding="utf-8"))
    table = next(
        n.value
        for n in ast.walk(tree)
        if isinstance(n, ast.Assign) and any(getattr(t, "id", "") == "_FLAG_PARAMETERS" for t in n.targets)
    )
    rows = next(n for n in ast.walk(table) if isinstance(n, ast.Tuple) and len(n.elts) > 3)
    written = [
        row.elts[0].value  # type: ignore[attr-defined]
        for row in rows.elts
        if isinstance(row, ast.Tuple) and isinstance(row.elts[2], ast.Constant) and row.elts[2].value is not None
    ]
    assert written == []
