"""`--scheduler` on `uwmarl ingest` and in campaign.toml: files read on Dask workers give the local bytes."""

from __future__ import annotations

import socket
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from uwmarl_cli import synth
from uwmarl_cli.campaign import load_campaign
from uwmarl_cli.cli import app
from uwmarl_cli.cluster import Cluster
from uwmarl_cli.errors import ConfigError


@pytest.fixture
def day(tmp_path: Path) -> Path:
    """A day's folder: three tlogs (the last damaged), deck notes and a CSV that cannot be read."""
    folder = tmp_path / "day"
    folder.mkdir()
    for seed in range(3):
        encoded = synth.write_benchmark_tlog(
            folder / f"dive{seed}.tlog", duration_s=30.0 + 10 * seed, seed=seed
        )
    data, _ = synth.damage_tlog(encoded, np.random.default_rng(2))
    (folder / "dive2.tlog").write_bytes(data)
    (folder / "notes.txt").write_text("deck notes, not a log\n")
    (folder / "bad.csv").write_text(
        "time,lat,lon,depth_m,temperature_c\n1563285000,40.5,-74.5,1.0,12.0,surplus\n"
    )
    return folder


def _written(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _free_address() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp://127.0.0.1:{s.getsockname()[1]}"  # nothing listens there once closed


def test_a_folder_ingested_on_two_workers_writes_and_reports_what_the_local_ingest_does(
    local2: Cluster, day: Path, tmp_path: Path
) -> None:
    cli = CliRunner()
    here = cli.invoke(app, ["ingest", str(day), "-o", str(tmp_path / "here")])
    there = cli.invoke(app, ["ingest", str(day), "-o", str(tmp_path / "there"), "--scheduler", "local:2"])
    assert here.exit_code == there.exit_code == 0, there.output
    # The damaged log, the notes and the unreadable CSV are reported as they are locally.
    assert "2 of 5 file(s) skipped:" in there.stderr and "bad.csv (cannot be read: line 2:" in there.stderr
    assert f"{day / 'dive2.tlog'}: damaged:" in there.stderr
    assert (there.stdout, there.stderr) == (
        here.stdout.replace(str(tmp_path / "here"), str(tmp_path / "there")),
        here.stderr,
    )
    expected, got = _written(tmp_path / "here"), _written(tmp_path / "there")
    assert list(got) == ["ingest.json", "manifest.json", "samples.parquet"]
    assert [name for name in got if got[name] != expected[name]] == []


def test_the_campaign_files_scheduler_is_used_and_the_command_line_wins(
    local2: Cluster, day: Path, tmp_path: Path
) -> None:
    address = _free_address()
    toml = tmp_path / "campaign.toml"
    toml.write_text(f'[campaign]\nscheduler = "{address}"\n\n[[sites]]\nname = "day"\nfolder = "day"\n')
    cli = CliRunner()
    for args in (
        ["ingest", str(toml), "-o", str(tmp_path / "out")],
        ["run", "--campaign", str(toml), "-o", str(tmp_path / "out")],
    ):
        failed = cli.invoke(app, args)
        assert failed.exit_code == 1
        assert failed.stderr.startswith(
            f"error: {toml}: campaign.scheduler {address}: no Dask scheduler answered within 5 s ("
        )
        assert failed.stderr.count("\n") == 1 and "Traceback" not in failed.stderr
        assert not (tmp_path / "out").exists()  # refused before any work
    done = cli.invoke(app, ["ingest", str(toml), "-o", str(tmp_path / "out"), "--scheduler", "local:2"])
    assert done.exit_code == 0, done.output
    assert (tmp_path / "out" / "samples.parquet").is_file()


@pytest.mark.parametrize(
    ("value", "problem"),
    [
        (
            '"10.0.0.5:8786"',
            "campaign.scheduler '10.0.0.5:8786': give tcp://HOST:PORT (a running `dask scheduler`)",
        ),
        ('"local:0"', "campaign.scheduler 'local:0': local:N needs N >= 1 worker processes"),
        ("8786", "campaign.scheduler: expected str, got int 8786"),
    ],
)
def test_a_bad_campaign_scheduler_is_refused_naming_the_file_and_the_key(
    tmp_path: Path, value: str, problem: str
) -> None:
    toml = tmp_path / "campaign.toml"
    toml.write_text(f"[campaign]\nscheduler = {value}\n")
    with pytest.raises(ConfigError) as raised:
        load_campaign(toml)
    message = str(raised.value)
    assert message.startswith(f"{toml}: {problem}")
    assert "\n" not in message


def _tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_a_run_on_two_workers_writes_the_bytes_of_the_local_run(
    local2: Cluster, day: Path, tmp_path: Path
) -> None:
    cli = CliRunner()
    # One folder name for both: the report is titled by it.
    here, there = tmp_path / "here" / "site", tmp_path / "there" / "site"
    local = cli.invoke(app, ["run", str(day), "-o", str(here), "--steps", "200"])
    remote = cli.invoke(app, ["run", str(day), "-o", str(there), "--steps", "200", "--scheduler", "local:2"])
    assert local.exit_code == remote.exit_code == 0, remote.output
    expected, got = _tree(here), _tree(there)
    assert "report/index.html" in got and "train/q_table.npy" in got
    assert list(got) == list(expected)
    assert [name for name in got if got[name] != expected[name]] == []
