"""The project's errors survive a trip through pickle, so a process pool reports them as they are."""

from __future__ import annotations

import ast
import inspect
import pickle
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

import uwmarl_cli
from uwmarl_cli import errors
from uwmarl_cli.cli import app
from uwmarl_cli.cli._common import in_flags
from uwmarl_cli.ingest import ingest
from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR
from uwmarl_cli.mavlink.dataflash import FMT_ID, HEAD

EXAMPLES: list[errors.UwmarlError] = [
    errors.UwmarlError("something went wrong"),
    errors.InputError("dive1.tlog", "empty file"),
    errors.LogFormatError(Path("dive2.BIN"), "not a DataFlash log", offset=12),
    errors.LogFormatError("dive3.mcap", "not an MCAP file"),
    errors.NoDataError("dive4.tlog", "no samples"),
    errors.ConfigError("fleet.toml: no vehicles; add at least one [vehicles.<id>] table"),
    errors.OptionError("water", "'salty'", "expected one of fresh, sea"),
    errors.OutputError("out: folder holds files that uwmarl did not write"),
    errors.ArtifactError("grid/grid.json: not found"),
    errors.MissionError("waypoint 3 is deeper than the vehicle's limit"),
    errors.UploadError("vehicle did not acknowledge the mission"),
]


def test_every_error_class_has_an_example() -> None:
    classes = {c for _, c in inspect.getmembers(errors, inspect.isclass) if issubclass(c, errors.UwmarlError)}
    assert classes == {type(e) for e in EXAMPLES}


@pytest.mark.parametrize("error", EXAMPLES, ids=lambda e: type(e).__name__)
def test_error_round_trips_through_pickle_with_its_message_and_fields(error: errors.UwmarlError) -> None:
    back = pickle.loads(pickle.dumps(error))
    assert type(back) is type(error)
    assert str(back) == str(error)
    assert vars(back) == vars(error)


def test_an_option_error_names_the_field_and_a_front_end_says_its_own_name() -> None:
    error = errors.OptionError("water", "'salty'", "expected one of fresh, sea")
    assert isinstance(error, errors.ConfigError)
    assert str(error) == "water = 'salty': expected one of fresh, sea"
    assert error.named("--water") == "--water 'salty': expected one of fresh, sea"
    back = pickle.loads(pickle.dumps(error))
    assert (back.field, back.value, back.problem) == ("water", "'salty'", "expected one of fresh, sea")
    assert back.named("ingest.water") == "ingest.water 'salty': expected one of fresh, sea"


def test_a_file_diagnostic_names_the_fields_in_the_library_the_flags_on_the_command_line_and_a_campaigns_keys(
    tmp_path: Path,
) -> None:
    survey = tmp_path / "s.csv"
    survey.write_text("GPS Time,Latitude N,Longitude E,t\n1563285600,40.5,-74.5,12\n")
    how = "map them with {} KEY=NAME (time, date, lat, lon, depth, vehicle) and {} COLUMN=NAME"
    with pytest.raises(errors.NoDataError) as raised:
        ingest([survey], tmp_path / "library")
    assert str(raised.value).endswith(how.format("`csv_columns`", "`variables`"))
    result = CliRunner().invoke(app, ["ingest", str(survey), "-o", str(tmp_path / "cli")])
    assert result.exit_code == 1
    assert result.stderr.rstrip("\n").endswith(how.format("--csv-column", "--variable"))
    # A command that does not take the option, or no command at all, leaves the field as it is.
    assert in_flags("give `csv_columns` and `no_such_field`") == "give `csv_columns` and `no_such_field`"
    # Options a campaign file gave are named by its keys, not by flags its user did not type.
    (tmp_path / "campaign.toml").write_text("[ingest]\ntolerance_s = 1.0\n", encoding="utf-8")
    command = ["run", "--campaign", str(tmp_path / "campaign.toml"), "-o", str(tmp_path / "run")]
    result = CliRunner().invoke(app, command)
    assert result.exit_code == 1
    assert result.stderr.rstrip("\n").endswith(how.format("[csv]", "ingest.variables"))


def test_an_error_in_a_worker_process_is_one_error_line_under_jobs_2(tmp_path: Path) -> None:
    # Sniffed as DataFlash (it starts with the FMT header), refused when a worker reads it.
    bad = tmp_path / "bad.BIN"
    bad.write_bytes(HEAD + bytes([FMT_ID]) + bytes(64))
    good = SAMPLE_CAMPAIGN_DIR / "raritan" / "raritan-sys1-surface.tlog"
    out = tmp_path / "campaign"
    result = CliRunner().invoke(app, ["ingest", str(good), str(bad), "-o", str(out), "--jobs", "2"])
    assert result.exit_code == 1
    assert result.stderr == f"error: {bad}: not a DataFlash log: no record found (at byte 0)\n"
    assert not out.exists()


def _leading_text(node: ast.expr) -> str:
    """The text a message argument starts with, as far as the source says it ("" when it starts with a value)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr) and node.values:
        return _leading_text(node.values[0])
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        return _leading_text(node.left)
    return ""


def test_no_library_config_error_starts_with_a_flag_and_every_option_error_names_a_field() -> None:
    # The command line (uwmarl_cli/cli) names its flags; the library names the fields its callers gave.
    package = Path(uwmarl_cli.__file__).parent
    trees = {p: ast.parse(p.read_text(encoding="utf-8")) for p in sorted(package.rglob("*.py"))}
    bases = {
        node.name: {b.id for b in node.bases if isinstance(b, ast.Name)}
        for tree in trees.values()
        for node in ast.walk(tree)
        if isinstance(node, ast.ClassDef)
    }
    raisers = {"ConfigError"}  # and every class defined on it, wherever it is
    while grown := {name for name, on in bases.items() if on & raisers} - raisers:
        raisers |= grown
    assert {"OptionError", "ForeignSource"} <= raisers
    flagged, unnamed = [], []
    for path, tree in trees.items():
        if package / "cli" in path.parents:
            continue
        for call in ast.walk(tree):
            if not isinstance(call, ast.Call) or not isinstance(call.func, ast.Name):
                continue
            if call.func.id not in raisers:
                continue
            where = f"{path.relative_to(package)}:{call.lineno}"
            if any(_leading_text(arg).startswith("--") for arg in call.args):
                flagged.append(where)
            field = call.args[0] if call.func.id != "ConfigError" and call.args else None
            if isinstance(field, ast.Constant) and not str(field.value).isidentifier():
                unnamed.append(where)
    assert not flagged, f"library errors that start with a flag: {flagged}"
    assert not unnamed, f"option errors whose field is not a name: {unnamed}"


#: A flag as a command line writes it: `--time-offset`, not a range `3--5` or a rule `---`.
_FLAG = re.compile(r"(?<![\w-])--[a-z][a-z-]*")
#: A command a message tells the user to run (`uwmarl run --rebuild`) may show its flags.
_COMMAND = re.compile(r"uwmarl [a-z]+[^`<)]*")


def test_no_library_message_names_a_flag_outside_a_command_it_shows() -> None:
    # A notebook user gave `time_offset_s`, a campaign file its key: the library writes the
    # field in backquotes, and the command line (`cli._common.in_flags`) says it as its flag.
    package = Path(uwmarl_cli.__file__).parent
    found = []
    for path in sorted(package.rglob("*.py")):
        if package / "cli" in path.parents:
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        docstrings = {
            id(node.body[0].value)
            for node in ast.walk(tree)
            if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
            and node.body
            and isinstance(node.body[0], ast.Expr)
        }
        for node in ast.walk(tree):
            text = node.value if isinstance(node, ast.Constant) and id(node) not in docstrings else None
            if isinstance(text, str) and _FLAG.search(_COMMAND.sub("", text)):
                found.append(f"{path.relative_to(package)}:{node.lineno}: {text[:60]!r}")
    assert not found, f"library messages that name a flag: {found}"
