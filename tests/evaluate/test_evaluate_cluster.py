"""`uwmarl evaluate --scheduler`: (scenario, seed) pairs on Dask workers write the local evaluation's bytes."""

from __future__ import annotations

import socket
from pathlib import Path

from typer.testing import CliRunner

from uwmarl_cli.cli import app

from .tiny import tiny_scenario

OPTIONS = ["--seeds", "2", "--budgets", "1", "--methods", "lawnmower,random"]


def _written(folder: Path) -> dict[str, bytes]:
    """Every file under `folder`, by path relative to it."""
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_an_evaluation_on_two_workers_writes_the_bytes_of_the_local_one(tmp_path: Path) -> None:
    scenario = str(tiny_scenario(tmp_path))
    cli = CliRunner()
    here = cli.invoke(app, ["evaluate", scenario, "-o", str(tmp_path / "here"), *OPTIONS])
    there = cli.invoke(app, ["evaluate", scenario, "-o", str(tmp_path / "there"), *OPTIONS, "--scheduler", "local:2"])
    assert here.exit_code == there.exit_code == 0, there.output
    expected, got = _written(tmp_path / "here" / "evaluate"), _written(tmp_path / "there" / "evaluate")
    assert {"results.parquet", "summary.md", "manifest.json", "missions/tiny/lawnmower-1x/sys1.plan"} <= set(got)
    assert list(got) == list(expected)
    assert [name for name in got if got[name] != expected[name]] == []


def test_an_unreachable_scheduler_is_a_one_line_error_before_any_work(tmp_path: Path) -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"  # nothing listens there once closed
    scenario = str(tiny_scenario(tmp_path))
    result = CliRunner().invoke(app, ["evaluate", scenario, "-o", str(tmp_path / "out"), "--scheduler", address])
    assert result.exit_code == 1
    assert result.stderr.startswith(f"error: --scheduler {address}: no Dask scheduler answered within 5 s (")
    assert result.stderr.count("\n") == 1 and "Traceback" not in result.stderr
    assert not (tmp_path / "out" / "evaluate").exists()
