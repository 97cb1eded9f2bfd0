"""Help pages show placeholders a person reads (`LOG...`, `CAMPAIGN`, `N`), never type names."""

from __future__ import annotations

import re

import pytest
from typer.testing import CliRunner

from uwmarl_cli.cli import _COMMANDS, app

# Typer's own forms: `<list[Path]>`, `<float range>`, `{logs}`.
TYPE_NAME = re.compile(r"<[a-z][a-z\[\]|, ]*>|\{[a-z_]+\}")


@pytest.mark.parametrize("command", sorted(_COMMANDS))
def test_help_shows_no_type_names(command: str) -> None:
    shown = CliRunner().invoke(app, [command, "--help"], terminal_width=100)
    assert shown.exit_code == 0, shown.output
    assert not TYPE_NAME.findall(shown.output), shown.output


@pytest.mark.parametrize(
    ("command", "usage"),
    [
        ("ingest", "uwmarl ingest [OPTIONS] LOG..."),
        ("plan", "uwmarl plan [OPTIONS] CAMPAIGN"),
        ("run", "uwmarl run [OPTIONS] [INPUT...]"),
        ("evaluate", "uwmarl evaluate [OPTIONS] [SCENARIO...]"),
    ],
)
def test_the_usage_line_names_the_arguments(command: str, usage: str) -> None:
    shown = CliRunner().invoke(app, [command, "--help"], terminal_width=100).output
    assert f"Usage: {usage}\n" in shown


def test_option_values_are_named_by_what_they_are() -> None:
    shown = CliRunner().invoke(app, ["plan", "--help"], terminal_width=100).output
    assert re.search(r"--fleet FILE\s", shown)
    assert re.search(r"--seed N\s", shown)
    assert re.search(r"--mu X\s", shown)
    shown = CliRunner().invoke(app, ["train", "--help"], terminal_width=100).output
    assert re.search(r"--decay-per step\|update\s", shown)  # a fixed choice: its choices
    assert re.search(r"--reward raw\|expanded\s", shown)
    assert re.search(r"--comms ideal\|surface\|underwater\s", shown)
    shown = CliRunner().invoke(app, ["sweep", "--help"], terminal_width=100).output
    assert re.search(r"--gamma G,G…\s", shown)  # an explicit placeholder wins


def test_top_level_summaries_are_whole() -> None:
    shown = CliRunner().invoke(app, ["--help"], terminal_width=200).output
    for func in _COMMANDS.values():
        summary = (func.__doc__ or "").strip().splitlines()[0]
        assert summary in shown
