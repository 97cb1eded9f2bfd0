"""Every input problem is said, on the terminal and in ingest.json; nothing blocks, nothing is silent."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from uwmarl_cli.cli import app
from uwmarl_cli.errors import InputError, UwmarlError
from uwmarl_cli.ingest import IngestOptions, ingest

T0_S = 1_563_285_600  # 2019-07-16 14:00 UTC


def _survey_csv(path: Path, rows: int = 30, lat0: float = 40.52, temp0: float = 12.0) -> Path:
    """A small survey CSV: a vehicle moving north-east, the water warming a little."""
    lines = ["time,lat,lon,depth_m,temperature_c"]
    for k in range(rows):
        lines.append(f"{T0_S + k},{lat0 + k * 1e-5:.6f},{-74.53 + k * 1e-5:.6f},1.5,{temp0 + k * 0.01:.2f}")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def _run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    """The real command in its own process, so a blocking open would fail by the time limit, not hang the suite."""
    return subprocess.run(
        [sys.executable, "-m", "uwmarl_cli", *args], capture_output=True, text=True, timeout=timeout
    )


def _one_error_line(stderr: str) -> str:
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    assert "Traceback" not in stderr
    return lines[0]


def test_a_fifo_in_a_folder_is_skipped_by_name_without_blocking(tmp_path: Path) -> None:
    _survey_csv(tmp_path / "day" / "survey.csv")
    os.mkfifo(tmp_path / "day" / "pipe")
    done = _run("ingest", str(tmp_path / "day"), "-o", str(tmp_path / "out"), timeout=60)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith(f"30 samples from 1 of 2 file(s) -> {tmp_path / 'out'}\n")
    assert (
        f"warning: 1 of 2 file(s) skipped: {tmp_path / 'day' / 'pipe'} "
        "(a FIFO, not a regular file: uwmarl opens only regular files)"
    ) in done.stderr.splitlines()
    report = json.loads((tmp_path / "out" / "ingest.json").read_text())
    assert report["skipped_files"] == [
        {
            "path": str(tmp_path / "day" / "pipe"),
            "reason": "a FIFO, not a regular file: uwmarl opens only regular files",
        }
    ]


@pytest.mark.parametrize("command", ["ingest", "inspect"])
def test_a_fifo_or_a_device_named_on_the_command_line_is_refused_at_once(
    tmp_path: Path, command: str
) -> None:
    os.mkfifo(tmp_path / "pipe")
    for target, kind in ((tmp_path / "pipe", "a FIFO"), (Path(os.devnull), "a character device")):
        args = [command, str(target)] + (["-o", str(tmp_path / "out")] if command == "ingest" else [])
        done = _run(*args, timeout=60)
        assert done.returncode == 1
        assert _one_error_line(done.stderr) == (
            f"error: {target}: {kind}, not a regular file: uwmarl opens only regular files"
        )
        assert not (tmp_path / "out").exists()


def test_dangling_links_and_notes_are_counted_and_listed_and_strict_refuses_them(
    tmp_path: Path, cli: CliRunner
) -> None:
    day = tmp_path / "day"
    _survey_csv(day / "survey.csv")
    (day / "notes.txt").write_text("calm water, 2 knots of current\n", encoding="utf-8")
    (day / "old.tlog").symlink_to(tmp_path / "gone.tlog")
    done = cli.invoke(app, ["ingest", str(day), "-o", str(tmp_path / "out")])
    assert done.exit_code == 0, done.stderr
    line = (
        f"warning: 2 of 3 file(s) skipped: {day / 'notes.txt'} (not a log format uwmarl reads); "
        f"{day / 'old.tlog'} (a symbolic link whose target is gone)"
    )
    assert line in done.stderr.splitlines()
    report = json.loads((tmp_path / "out" / "ingest.json").read_text())
    assert report["files_found"] == 3 and report["files_contributing"] == [str(day / "survey.csv")]
    assert report["ignored_files"] == [str(day / "notes.txt")]
    assert line.removeprefix("warning: ") in report["warnings"]

    strict = cli.invoke(app, ["ingest", str(day), "-o", str(tmp_path / "strict"), "--strict"])
    assert strict.exit_code == 1
    assert _one_error_line(strict.stderr) == f"error: --strict: {line.removeprefix('warning: ')}"
    assert not (tmp_path / "strict").exists()


def test_a_file_that_cannot_be_read_is_skipped_with_its_reason_and_the_rest_is_read(tmp_path: Path) -> None:
    day = tmp_path / "day"
    _survey_csv(day / "a.csv")
    bad = _survey_csv(day / "b.csv", lat0=40.53)
    bad.write_text(
        bad.read_text(encoding="utf-8") + f"{T0_S + 99},40.5,-74.5,1.0,12.0,surplus\n", encoding="utf-8"
    )
    result = ingest([day], tmp_path / "out")
    assert len(result.samples) == 30
    assert result.report["skipped_files"] == [
        {"path": str(bad), "reason": "cannot be read: line 32: 6 fields where the header has 5"}
    ]
    assert (
        result.warnings[0]
        == f"1 of 2 file(s) skipped: {bad} (cannot be read: line 32: 6 fields where the header has 5)"
    )
    with pytest.raises(InputError, match=r"b\.csv: line 32: 6 fields where the header has 5"):
        ingest([bad], tmp_path / "alone")  # named alone, its error is the ingest's error


def test_a_folder_without_a_log_says_what_it_found(tmp_path: Path) -> None:
    (tmp_path / "day").mkdir()
    (tmp_path / "day" / "notes.txt").write_text("nothing recorded today\n", encoding="utf-8")
    with pytest.raises(
        InputError,
        match=r"day: no log file uwmarl can read was found \(1 of 1 file\(s\) skipped: .*notes\.txt "
        r"\(not a log format uwmarl reads\)\)",
    ):
        ingest([tmp_path / "day"], tmp_path / "out")


def test_a_file_name_that_is_not_utf8_is_carried_escaped(tmp_path: Path, cli: CliRunner) -> None:
    day = tmp_path / "day"
    _survey_csv(day / "survey.csv")
    odd = os.fsencode(day) + b"/caf\xe9.csv"
    os.rename(day / "survey.csv", odd)
    done = cli.invoke(app, ["ingest", str(day), "-o", str(tmp_path / "out")])
    assert done.exit_code == 0, done.stderr
    table = pq.read_table(tmp_path / "out" / "samples.parquet")
    assert set(table.column("source_file").to_pylist()) == {"caf\\udce9.csv"}
    assert set(table.column("vehicle").to_pylist()) == {"csv@caf\\udce9.csv"}
    assert "csv@caf\\udce9.csv: 30 samples" in done.stdout
    report = json.loads((tmp_path / "out" / "ingest.json").read_text())
    assert list(report["vehicles"]) == ["csv@caf\\udce9.csv"]


def test_strict_names_the_skip_first_and_counts_the_rest(tmp_path: Path) -> None:
    day = tmp_path / "day"
    _survey_csv(day / "survey.csv")
    os.mkfifo(day / "pipe")
    with pytest.raises(UwmarlError, match=r"^--strict: 1 of 2 file\(s\) skipped: .*pipe \(a FIFO"):
        ingest([day], tmp_path / "out", IngestOptions(strict=True))
