"""Every input problem is said, on the terminal and in ingest.json; nothing blocks, nothing is silent."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from common import assert_refuses_field
from typer.testing import CliRunner

from uwmarl_cli.cli import app
from uwmarl_cli.errors import InputError, OptionError
from uwmarl_cli.ingest import IngestOptions, ingest, parse_variable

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
    with pytest.raises(OptionError, match=r"^strict = True: 1 of 2 file\(s\) skipped: .*pipe \(a FIFO"):
        ingest([day], tmp_path / "out", IngestOptions(strict=True))


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--tolerance-s", "inf"], "--tolerance-s inf: must be more than 0 and at most 3600 s"),
        (["--tolerance-s", "nan"], "--tolerance-s nan: must be more than 0 and at most 3600 s"),
        (["--time-offset", "inf"], "--time-offset inf: expected seconds since the Unix epoch, up to 2100"),
        (["--surface-pressure-hpa", "nan"], "--surface-pressure-hpa nan: expected 500–1100 hPa"),
        (["--surface-pressure-hpa", "1e9"], "--surface-pressure-hpa 1000000000.0: expected 500–1100 hPa"),
        (["--jobs", "99999999999999999999"], "--jobs 99999999999999999999: expected 1 to 256"),
        (["--jobs", "0"], "--jobs 0: expected 1 to 256"),
        (["--water", "brackish"], "--water 'brackish': expected one of fresh, sea"),
        (["--csv-timezone", "Mars/Olympus"], "--csv-timezone 'Mars/Olympus': not a time zone"),
        (
            ["--variable", "time_ns=temperature_c"],
            "--variable 'time_ns=temperature_c': time_ns is a column of the samples table itself",
        ),
        (
            ["--variable", "lat_deg=temperature_c"],
            "--variable 'lat_deg=temperature_c': lat_deg is a column of the samples table itself",
        ),
    ],
)
def test_options_out_of_bounds_are_one_error_line_and_nothing_written(
    tmp_path: Path, cli: CliRunner, flags: list[str], message: str
) -> None:
    survey = _survey_csv(tmp_path / "survey.csv")
    done = cli.invoke(app, ["ingest", str(survey), "-o", str(tmp_path / "out"), *flags])
    assert done.exit_code == 1, done.output
    assert isinstance(done.exception, SystemExit)
    assert _one_error_line(done.stderr).startswith(f"error: {message}")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"water": "brackish"}, "water = 'brackish': expected one of fresh, sea"),
        ({"tolerance_s": float("inf")}, "tolerance_s = inf: must be more than 0 and at most 3600 s"),
        ({"time_offset_s": float("inf")}, "time_offset_s = inf: expected seconds since the Unix epoch"),
        ({"surface_pressure_hpa": 1e9}, "surface_pressure_hpa = 1000000000.0: expected 500–1100 hPa"),
        ({"jobs": 0}, "jobs = 0: expected 1 to 256"),
        ({"csv_delimiter": ";;"}, "csv_delimiter = ';;': expected one character (, ; or tab)"),
        ({"variables": ()}, "variables = (): at least one variable is needed"),
    ],
)
def test_options_out_of_bounds_name_the_field_a_library_caller_gave(
    options: dict[str, object], message: str
) -> None:
    assert_refuses_field(IngestOptions, options, message)


def test_a_variable_text_is_refused_naming_the_variable_not_a_flag() -> None:
    with pytest.raises(OptionError) as refused:
        parse_variable("time_ns=temperature_c")
    assert str(refused.value) == (
        "variable = 'time_ns=temperature_c': time_ns is a column of the samples table itself; "
        "name the variable otherwise"
    )


def _rows(path: Path, *extra: str) -> Path:
    """The small survey with `extra` rows appended (time,lat,lon,depth_m,temperature_c)."""
    _survey_csv(path)
    path.write_text(path.read_text(encoding="utf-8") + "".join(f"{row}\n" for row in extra), encoding="utf-8")
    return path


@pytest.mark.parametrize(
    ("row", "message"),
    [
        ("10413792000,40.52,-74.53,1.5,12.0", "line 32: time '10413792000' lies outside 1970–2100 UTC"),
        (
            "2300-01-01T00:00:00Z,40.52,-74.53,1.5,12.0",
            "line 32: time '2300-01-01T00:00:00Z' is not a number since the Unix epoch as the others are",
        ),
    ],
)
def test_a_csv_time_past_2100_is_refused_naming_the_line(
    tmp_path: Path, cli: CliRunner, row: str, message: str
) -> None:
    survey = _rows(tmp_path / "s.csv", row)
    done = cli.invoke(app, ["ingest", str(survey), "-o", str(tmp_path / "out")])
    assert done.exit_code == 1 and isinstance(done.exception, SystemExit)
    assert _one_error_line(done.stderr).startswith(f"error: {survey}: {message}")
    assert not (tmp_path / "out").exists()


def test_an_iso_time_in_2300_is_refused_naming_the_line(tmp_path: Path) -> None:
    survey = tmp_path / "iso.csv"
    rows = [f"2019-07-16T14:00:{k:02d}Z,{40.52 + k * 1e-5:.6f},-74.53,1.5,12.0" for k in range(30)]
    survey.write_text(
        "\n".join(["time,lat,lon,depth_m,temperature_c", *rows, "2300-01-01T00:00:00Z,40.52,-74.53,1.5,12.0"])
        + "\n"
    )
    with pytest.raises(
        InputError, match=r"iso\.csv: line 32: time '2300-01-01T00:00:00Z' lies outside 1970–2100 UTC"
    ):
        ingest([survey], tmp_path / "out")


def test_a_glitch_reading_is_dropped_and_counted_and_fahrenheit_is_refused(tmp_path: Path) -> None:
    glitch = _rows(tmp_path / "glitch.csv", f"{T0_S + 40},40.5203,-74.5297,1.5,1e300")
    result = ingest([glitch], tmp_path / "a")
    assert len(result.samples) == 30 and result.samples["temperature_c"].max() < 13
    assert f"{glitch}: csv@glitch.csv: samples dropped: 1 with an impossible temperature_c" in result.warnings
    assert result.report["files"][0]["implausible_dropped"] == {"csv@glitch.csv": {"temperature_c": 1}}

    fahrenheit = _survey_csv(tmp_path / "f.csv", temp0=57.0)
    with pytest.raises(
        InputError,
        match=r"f\.csv: 30 of 30 temperature_c readings lie outside -5…45 °C \(median 57\.1.*°F",
    ):
        ingest([fahrenheit], tmp_path / "b")


def test_water_quality_readings_outside_their_unit_s_range_are_dropped_or_refused(tmp_path: Path) -> None:
    def survey(name: str, do: list[float]) -> Path:
        path = _survey_csv(tmp_path / name)
        lines = path.read_text(encoding="utf-8").splitlines()
        path.write_text(
            "\n".join([f"{lines[0]},do_mg_l", *(f"{row},{v}" for row, v in zip(lines[1:], do, strict=True))]) + "\n"
        )
        return path

    options = IngestOptions(variables=(parse_variable("temperature_c"), parse_variable("do_mg_l")))
    one_bad = survey("one.csv", [8.0 + k * 0.01 for k in range(29)] + [-3.0])  # a negative concentration
    result = ingest([one_bad], tmp_path / "a", options)
    assert len(result.samples) == 29 and result.samples["do_mg_l"].min() >= 8.0
    assert result.report["files"][0]["implausible_dropped"] == {"csv@one.csv": {"do_mg_l": 1}}
    # Percent saturation logged into a mg/L column: most readings outside 0…50 mg/L.
    wrong_unit = survey("pct.csv", [95.0 + k * 0.1 for k in range(30)])
    with pytest.raises(
        InputError, match=r"pct\.csv: 30 of 30 do_mg_l readings lie outside 0…50 mg/L .*check the unit"
    ):
        ingest([wrong_unit], tmp_path / "b", options)


def test_positions_off_the_globe_or_far_from_the_survey_are_dropped_with_where(tmp_path: Path) -> None:
    survey = _rows(
        tmp_path / "s.csv",
        f"{T0_S + 40},95.0,-74.53,1.5,12.5",
        f"{T0_S + 41},40.52,200.0,1.5,12.5",
        *(f"{T0_S + 50 + k},40.0,10.0,1.5,12.5" for k in range(3)),
    )
    result = ingest([survey], tmp_path / "out")
    assert len(result.samples) == 30
    assert result.samples["lat_deg"].between(40.5, 40.6).all()
    far = result.report["far_positions_dropped"]
    assert far["dropped"] == 3 and far["total"] == 33 and far["around"] == [40.0, 10.0]  # as ingest.json holds it
    (line,) = [w for w in result.warnings if "from the survey's centre" in w]
    assert (
        line.startswith("3 of 33 samples dropped: their positions lie 6,8")
        and "around (40.00000, 10.00000); from s.csv" in line
    )
    assert (
        f"{survey}: csv@s.csv: 2 position fixes dropped: latitude beyond ±90° or longitude beyond ±180°"
        in result.warnings
    )


def test_the_same_dive_in_two_folders_and_a_backup_copy_appear_once(tmp_path: Path) -> None:
    from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR

    site = SAMPLE_CAMPAIGN_DIR
    once = ingest([site / "carnegie"], tmp_path / "once").samples
    both = ingest([site / "carnegie", site / "carnegie-blueos"], tmp_path / "both")
    assert len(both.samples) == len(once) == 3554
    assert list(both.samples["vehicle"].unique()) == list(once["vehicle"].unique())
    timelines = both.report["timelines"]
    assert timelines["sys1@carnegie-sys1-surface.mcap"]["duplicates_of"] == {
        "sys1@carnegie-sys1-surface.tlog": 1702
    }
    assert (
        "sys1@carnegie-sys1-surface.mcap: 1702 samples dropped: the same vehicle, time and values were read as sys1@carnegie-sys1-surface.tlog"
        in both.notes
    )

    day = tmp_path / "day"
    (day / "backup").mkdir(parents=True)
    data = (site / "raritan" / "raritan-sys1-surface.tlog").read_bytes()
    (day / "dive.tlog").write_bytes(data)
    (day / "backup" / "dive-copy.tlog").write_bytes(data)
    copied = ingest([day], tmp_path / "copied").samples
    alone = ingest([day / "dive.tlog"], tmp_path / "alone").samples
    assert len(copied) == len(alone)


def test_a_csv_row_written_twice_is_one_reading(tmp_path: Path) -> None:
    survey = _survey_csv(tmp_path / "s.csv")
    lines = survey.read_text(encoding="utf-8").splitlines()
    survey.write_text("\n".join([*lines, *lines[5:9]]) + "\n", encoding="utf-8")
    result = ingest([survey], tmp_path / "out")
    assert len(result.samples) == 30
    assert result.report["files"][0]["report"]["rows_repeated"] == 4
    assert f"{survey}: damaged: rows dropped: 4 repeating an earlier row exactly" in result.warnings


def test_run_takes_variable_and_checks_it_before_any_stage(tmp_path: Path, cli: CliRunner) -> None:
    survey = _survey_csv(tmp_path / "survey.csv")
    done = cli.invoke(
        app, ["run", str(survey), "-o", str(tmp_path / "out"), "--variable", "time_ns=temperature_c"]
    )
    assert done.exit_code == 1
    assert _one_error_line(done.stderr).startswith(
        "error: --variable 'time_ns=temperature_c': time_ns is a column"
    )
    assert not (tmp_path / "out").exists()


def test_an_mcap_whose_magic_lost_its_cr_is_named_for_what_happened(
    real_logs: Path, tmp_path: Path, cli: CliRunner
) -> None:
    converted = tmp_path / "talker.mcap"
    converted.write_bytes((real_logs / "mcap" / "talker.mcap").read_bytes().replace(b"\r\n", b"\n"))
    done = cli.invoke(app, ["inspect", str(converted)])
    assert done.exit_code == 1
    assert _one_error_line(done.stderr) == (
        f"error: {converted}: an MCAP whose magic lost its \\r: a text-mode copy or line-ending conversion "
        "changed the file (every CR LF became LF); copy it again in binary mode"
    )


def test_inspect_says_the_dvl_vehicle_has_all_zero_global_fixes(cli: CliRunner) -> None:
    from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR

    done = cli.invoke(app, ["inspect", str(SAMPLE_CAMPAIGN_DIR / "raritan" / "raritan-sys2-dvl.tlog")])
    assert done.exit_code == 0, done.stderr
    assert "    missing: GLOBAL_POSITION_INT is all zeros (no fix)" in done.stdout.splitlines()
