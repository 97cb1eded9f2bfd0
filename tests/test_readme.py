"""The README's walk-through works: every `uwmarl …` line of its ```sh blocks runs, in order, and succeeds.

Convention: inside a fenced block opened with ```sh, each line that starts with `uwmarl `
(a trailing backslash continues it on the next line; `#` starts a comment) is run from a
fresh folder holding a copy of the sample campaign at `./sample-campaign` and its example
fleet at `./fleet.toml`. Install steps (`pip`, `make`, …) and blocks of any other language
(```text, ```console) are not run: that is how the README shows a command, such as an
upload to a vehicle, that needs hardware.
"""

from __future__ import annotations

import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR
from uwmarl_cli.run import SAMPLE_FLEET

README = Path(__file__).resolve().parent.parent / "README.md"


def sh_commands(markdown: str) -> list[list[str]]:
    """The `uwmarl` command lines of the ```sh blocks of `markdown`, split into arguments."""
    commands: list[list[str]] = []
    in_sh = False
    pending = ""
    for line in markdown.splitlines():
        stripped = line.strip()
        if stripped.startswith("```"):
            in_sh = not in_sh and stripped[3:].strip() == "sh"
            pending = ""
            continue
        if not in_sh:
            continue
        text = pending + stripped
        if text.endswith("\\"):
            pending = text[:-1] + " "
            continue
        pending = ""
        if text.startswith("uwmarl "):
            commands.append(shlex.split(text, comments=True))
    return commands


def test_commands_are_read_from_sh_blocks_only_with_continuations_and_comments() -> None:
    text = "\n".join([
        "```sh", "pip install -e .", "uwmarl ingest sample-campaign/raritan \\", "    -o raritan  # one site",
        "uwmarl grid raritan", "```", "```text", "uwmarl upload raritan/plan/sys1.plan --connect udp:1", "```",
        "uwmarl train raritan", "```sh", "  uwmarl report 'my campaign'", "```",
    ])  # fmt: skip
    assert sh_commands(text) == [
        ["uwmarl", "ingest", "sample-campaign/raritan", "-o", "raritan"],
        ["uwmarl", "grid", "raritan"],
        ["uwmarl", "report", "my campaign"],
    ]


@pytest.mark.slow
def test_every_readme_command_succeeds(tmp_path: Path) -> None:
    commands = sh_commands(README.read_text(encoding="utf-8"))
    assert commands, f"{README}: no `uwmarl ...` line in a ```sh block; the walk-through is missing"
    shutil.copytree(SAMPLE_CAMPAIGN_DIR, tmp_path / "sample-campaign")
    shutil.copy(SAMPLE_FLEET, tmp_path / "fleet.toml")
    for argv in commands:
        done = subprocess.run(
            [sys.executable, "-m", "uwmarl_cli", *argv[1:]],
            cwd=tmp_path,
            capture_output=True,
            text=True,
            timeout=600,
        )
        if done.returncode != 0:
            pytest.fail(
                f"README command failed ({done.returncode}): {shlex.join(argv)}\n{done.stderr[-3000:]}"
            )
