"""Bad input, bad places to write and interrupted runs: one `error:` line, exit 1, nothing written or trusted."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
from collections.abc import Iterator, Sequence
from pathlib import Path

import pandas as pd
import pytest
from click.testing import Result
from typer.testing import CliRunner

from uwmarl_cli import layout, manifest
from uwmarl_cli._atomic import locked
from uwmarl_cli.cli import app
from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR

ROOT = Path(__file__).resolve().parent.parent
LOG = SAMPLE_CAMPAIGN_DIR / "raritan" / "raritan-sys1-surface.tlog"
TRAIN = ["--steps", "200", "--agents", "2"]


def one_error_line(result: Result | subprocess.CompletedProcess[str]) -> str:
    """The single `error:` line of a failed command (exit 1, no traceback); fails the test otherwise."""
    code = result.returncode if isinstance(result, subprocess.CompletedProcess) else result.exit_code
    stderr = result.stderr
    assert code == 1, stderr
    assert "Traceback" not in stderr
    (line,) = stderr.strip().splitlines()
    assert line.startswith("error: ")
    return line


def files_under(folder: Path) -> dict[str, bytes]:
    """Every file under `folder` (hidden ones too) with its bytes, to show nothing changed."""
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def uwmarl(*args: str, prefix: Sequence[str] = ()) -> subprocess.CompletedProcess[str]:
    """Run the `uwmarl` command in its own process (another process than the test's, as on a terminal)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [*prefix, sys.executable, "-m", "uwmarl_cli", *args], capture_output=True, text=True, env=env,
        timeout=600, check=False,
    )  # fmt: skip


@pytest.fixture(scope="module")
def gridded(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A campaign of one small log, ingested and gridded."""
    out = tmp_path_factory.mktemp("gridded") / "campaign"
    runner = CliRunner()
    assert runner.invoke(app, ["ingest", str(LOG), "-o", str(out)]).exit_code == 0
    assert runner.invoke(app, ["grid", str(out)]).exit_code == 0
    return out


@pytest.fixture
def campaign(gridded: Path, tmp_path: Path) -> Path:
    """A fresh copy of the gridded campaign to damage."""
    copy = tmp_path / "campaign"
    shutil.copytree(gridded, copy)
    return copy


def mount_tmpfs(folder: Path, options: str) -> Iterator[Path]:
    """Mount a small tmpfs at `folder` for the test; skip, with the reason, where that is not allowed."""
    folder.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({done.stderr.decode().strip() or 'mount failed'})")
    try:
        yield folder
    finally:
        subprocess.run(["umount", "-l", str(folder)], check=False)


@pytest.fixture
def small_disk(tmp_path: Path) -> Iterator[Path]:
    """An 8 KiB file system: room for a manifest, not for a samples table."""
    yield from mount_tmpfs(tmp_path / "disk", "size=8k")


@pytest.fixture
def read_only_disk(tmp_path: Path) -> Iterator[Path]:
    """A file system mounted read-only."""
    yield from mount_tmpfs(tmp_path / "ro", "ro,size=64k")


# --- where the output goes ---------------------------------------------------------------------


def test_an_output_under_a_file_is_one_line_naming_the_file(cli: CliRunner, tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    result = cli.invoke(app, ["ingest", str(LOG), "-o", str(tmp_path / "notes.txt" / "campaign")])
    assert (
        one_error_line(result)
        == f"error: {tmp_path / 'notes.txt'}: is a file, not a folder; choose another output"
    )
    assert files_under(tmp_path) == {"notes.txt": b"mine"}


def test_an_output_that_is_a_link_to_itself_is_one_line(cli: CliRunner, tmp_path: Path) -> None:
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    for command in (["ingest", str(LOG)], ["run", str(LOG)]):
        result = cli.invoke(app, [*command, "-o", str(tmp_path / "loop")])
        assert one_error_line(result) == (
            f"error: {tmp_path / 'loop'}: a symbolic link to nothing (or to itself); choose another output"
        )
    assert [p.name for p in tmp_path.iterdir()] == ["loop"]


def test_an_output_on_a_read_only_disk_is_one_line(cli: CliRunner, read_only_disk: Path) -> None:
    result = cli.invoke(app, ["run", str(LOG), "-o", str(read_only_disk / "campaign")])
    line = one_error_line(result)
    assert line.startswith(f"error: {read_only_disk / 'campaign'}") and "read-only" in line
    assert list(read_only_disk.iterdir()) == []


def test_an_output_in_a_folder_without_write_permission_is_one_line(gridded: Path, tmp_path: Path) -> None:
    out = tmp_path / "campaign"
    shutil.copytree(gridded, out)
    for folder in (out, *out.iterdir()):
        if folder.is_dir():
            folder.chmod(0o555)
    before = files_under(tmp_path)
    # Root may write anywhere: it runs the command without that privilege, as a field laptop's user would.
    unprivileged = (
        ["setpriv", "--bounding-set=-dac_override,-dac_read_search", "--"] if os.geteuid() == 0 else []
    )
    line = one_error_line(uwmarl("grid", str(out), "--rows", "2", "--cols", "2", prefix=unprivileged))
    assert line.startswith(f"error: {out}") and "permission denied" in line.lower()
    assert files_under(tmp_path) == before
    for folder in (out, *out.iterdir()):
        if folder.is_dir():
            folder.chmod(0o755)


def test_a_full_disk_is_one_line_and_leaves_nothing_half_written(cli: CliRunner, small_disk: Path) -> None:
    out = small_disk / "campaign"
    result = cli.invoke(app, ["ingest", str(LOG), "-o", str(out)])
    line = one_error_line(result)
    assert (
        line
        == f"error: {out / layout.SAMPLES}: cannot write (the disk is full; free some space or write elsewhere)"
    )
    # No temporary file is left, and what is there vouches for no output: nothing is trusted.
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json"]
    assert manifest.read(out).outputs == {}
    assert cli.invoke(app, ["grid", str(out)]).exit_code == 1


# --- the run's own inputs ----------------------------------------------------------------------


def test_a_missing_fleet_file_is_refused_before_any_stage_runs(cli: CliRunner, tmp_path: Path) -> None:
    out = tmp_path / "campaign"
    result = cli.invoke(app, ["run", str(LOG), "-o", str(out), "--fleet", str(tmp_path / "nonexistent.toml")])
    assert one_error_line(result) == f"error: {tmp_path / 'nonexistent.toml'}: no such fleet file"
    assert result.stdout == ""  # not one stage ran
    assert not out.exists()


def test_an_invalid_fleet_file_is_refused_before_any_stage_runs(cli: CliRunner, tmp_path: Path) -> None:
    fleet = tmp_path / "fleet.toml"
    fleet.write_text("[vehicles.sys1]\nsysid = 1\nspeed = 'fast'\n")
    result = cli.invoke(app, ["run", str(LOG), "-o", str(tmp_path / "campaign"), "--fleet", str(fleet)])
    assert one_error_line(result).startswith(f"error: {fleet}: ")
    assert result.stdout == ""
    assert not (tmp_path / "campaign").exists()


# --- artifacts that are not what their manifest vouches for -----------------------------------


@pytest.mark.parametrize(
    ("column", "value", "shown"),
    [("var", -0.5, "var -0.5"), ("reward_expanded", float("nan"), "reward_expanded nan")],
    ids=["negative-variance", "nan-reward"],
)
def test_train_refuses_a_hand_edited_cells_table(
    cli: CliRunner, campaign: Path, column: str, value: float, shown: str
) -> None:
    path = campaign / layout.GRID_DIR / "cells.parquet"
    cells = pd.read_parquet(path)
    first = cells.index[cells["observed"]][0]
    cells.loc[first, column] = value
    cells.to_parquet(path)
    row, col = int(cells.loc[first, "row"]), int(cells.loc[first, "col"])
    result = cli.invoke(app, ["train", str(campaign), *TRAIN])
    assert one_error_line(result) == (
        f"error: {path}: observed cell ({row}, {col}) has {shown}, which the grid stage never writes; "
        "rerun `uwmarl grid`"
    )
    assert not (campaign / layout.TRAIN_DIR).exists()


def test_a_damaged_manifest_names_the_way_out_and_rebuild_takes_it(cli: CliRunner, tmp_path: Path) -> None:
    out = tmp_path / "campaign"
    args = ["run", str(LOG), "-o", str(out), *TRAIN]
    assert cli.invoke(app, args).exit_code == 0
    samples = (out / layout.SAMPLES).read_bytes()
    text = (out / "manifest.json").read_text()
    (out / "manifest.json").write_text(text[: len(text) // 2])  # cut short, as by a failing disk
    line = one_error_line(cli.invoke(app, args))
    assert line.startswith(f"error: {out / 'manifest.json'}: damaged (not JSON (")
    assert line.endswith("`uwmarl run --rebuild` recomputes the campaign and writes a new one")
    rebuilt = cli.invoke(app, [*args, "--rebuild"])
    assert rebuilt.exit_code == 0, rebuilt.output
    computed = [line.split()[1] for line in rebuilt.stdout.splitlines() if line.endswith(" computed")]
    assert computed == ["ingest", "grid", "train", "report"]
    assert (out / layout.SAMPLES).read_bytes() == samples
    assert (manifest.read(out).outputs or {})[layout.SAMPLES] == manifest.sha256_file(out / layout.SAMPLES)
    assert "reused" in cli.invoke(app, args).stdout


def test_a_damaged_stage_manifest_is_refused_by_a_standalone_stage(cli: CliRunner, campaign: Path) -> None:
    grid_manifest = campaign / layout.GRID_DIR / "manifest.json"
    grid_manifest.write_text("{")
    before = files_under(campaign)
    line = one_error_line(cli.invoke(app, ["grid", str(campaign)]))
    assert line.startswith(f"error: {grid_manifest}: damaged (not JSON (") and "--rebuild" in line
    assert files_under(campaign) == before


# --- interrupted writes -------------------------------------------------------------------------


def killed(script: str) -> None:
    """Run `script` in a Python process that SIGKILLs itself where the script says `die()`."""
    prelude = "import os, signal\ndef die():\n    os.kill(os.getpid(), signal.SIGKILL)\n"
    done = subprocess.run(
        [sys.executable, "-c", prelude + textwrap.dedent(script)],
        env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, timeout=600, check=False,
    )  # fmt: skip
    assert done.returncode == -signal.SIGKILL, done.stderr.decode()


def test_a_reingest_killed_between_the_samples_and_the_report_is_refused_by_every_later_stage(
    cli: CliRunner, campaign: Path
) -> None:
    old_report = (campaign / layout.INGEST_REPORT).read_bytes()
    # A second log changes the samples table; the process dies right after writing it.
    other = SAMPLE_CAMPAIGN_DIR / "raritan" / "raritan-sys2-dvl.tlog"
    killed(f"""
        from pathlib import Path
        import uwmarl_cli.ingest.stage as stage
        write = stage.write_with
        def write_then_die(path, content):
            write(path, content)
            if path.name == "samples.parquet":
                die()
        stage.write_with = write_then_die
        stage.ingest([Path({str(LOG)!r}), Path({str(other)!r})], Path({str(campaign)!r}))
    """)
    assert (
        campaign / layout.INGEST_REPORT
    ).read_bytes() == old_report  # half-updated: new samples, old report
    before = files_under(campaign)
    for command in (["grid", str(campaign)], ["train", str(campaign), *TRAIN], ["report", str(campaign)]):
        line = one_error_line(cli.invoke(app, command))
        assert line.startswith(f"error: {campaign / layout.SAMPLES}: ") or line.startswith(
            f"error: {campaign / layout.INGEST_REPORT}: "
        )
        assert line.endswith(
            f"the last `uwmarl ingest` into {campaign} did not finish (its manifest.json vouches for no "
            "output yet); run `uwmarl ingest` or `uwmarl run` again"
        )
    assert files_under(campaign) == before
    # A run recomputes the ingest and goes on.
    assert cli.invoke(app, ["run", str(LOG), str(other), "-o", str(campaign), *TRAIN]).exit_code == 0
    assert manifest.read(campaign).outputs


@pytest.mark.parametrize("stage", ["grid", "plan"])
def test_temporary_folders_of_a_killed_stage_are_removed_by_the_next_stage(
    cli: CliRunner, campaign: Path, stage: str
) -> None:
    killed(f"""
        from pathlib import Path
        from uwmarl_cli._atomic import replace_dir, write_text
        with replace_dir(Path({str(campaign / stage)!r})) as tmp:
            write_text(tmp / "half.txt", "half")
            die()
    """)
    (leftover,) = campaign.glob(f".{stage}.*.tmp")
    assert (leftover / "half.txt").read_text() == "half"
    notes = campaign / ".backup.20240101.old"  # the user's, merely shaped like a leftover
    notes.write_text("mine")
    assert cli.invoke(app, ["grid", str(campaign), "--rows", "2", "--cols", "2"]).exit_code == 0
    assert not list(campaign.glob(".*.tmp")) and not list(campaign.glob(".grid.*.old"))
    assert notes.read_text() == "mine"


# --- two writers --------------------------------------------------------------------------------


def test_a_second_run_on_a_folder_being_written_is_told_it_is_busy(campaign: Path) -> None:
    before = files_under(campaign)
    with locked(campaign):  # a run of this process holds the campaign
        for command in (
            ["run", str(LOG), "-o", str(campaign)],
            ["ingest", str(LOG), "-o", str(campaign)],
            ["grid", str(campaign)],
        ):
            line = one_error_line(uwmarl(*command))
            assert line == (
                f"error: {campaign}: busy: another uwmarl process is writing this folder; wait for it to finish"
            )
    assert files_under(campaign) == before
    assert uwmarl("grid", str(campaign), "--rows", "2", "--cols", "2").returncode == 0


def test_a_damaged_manifest_is_not_mistaken_for_a_foreign_one(cli: CliRunner, tmp_path: Path) -> None:
    out = tmp_path / "theirs"
    out.mkdir()
    (out / "manifest.json").write_text(json.dumps({"name": "my web app"}))
    (out / "index.html").write_text("<p>mine</p>")
    line = one_error_line(cli.invoke(app, ["run", str(LOG), "-o", str(out), "--rebuild"]))
    assert (
        line == f"error: {out}: folder holds files that uwmarl did not write; choose an empty or new folder"
    )
    assert (out / "manifest.json").read_text() == json.dumps({"name": "my web app"})
