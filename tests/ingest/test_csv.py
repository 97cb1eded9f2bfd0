"""CSV ingest: survey tables with named columns round-trip exactly; unmapped columns are named back."""

from __future__ import annotations

from pathlib import Path

import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from uwmarl_cli.cli import app
from uwmarl_cli.errors import ConfigError, InputError, NoDataError, OptionError
from uwmarl_cli.ingest import IngestOptions, ingest, parse_variable
from uwmarl_cli.ingest.csv_adapter import write_survey_csv
from uwmarl_cli.mavlink.writer import Message, write_tlog

T0_US = 1_563_285_600_000_000


def _tlog(path: Path, n: int = 30) -> None:
    records = []
    for k in range(n):
        t = T0_US + k * 200_000
        records.append(
            (t, Message("GLOBAL_POSITION_INT", {"lat": 405_200_000 + 11 * k, "lon": -745_300_000 + 3 * k}))
        )
        records.append(
            (t + 50, Message("SCALED_PRESSURE2", {"press_abs": 1013.0 + k, "temperature": 1250 + 3 * k}))
        )
    write_tlog(path, records)


def test_samples_written_as_csv_read_back_identically(tmp_path: Path) -> None:
    _tlog(tmp_path / "dive.tlog")
    original = ingest([tmp_path / "dive.tlog"], tmp_path / "a").samples
    write_survey_csv(tmp_path / "survey.csv", original, ["temperature_c"])
    again = ingest([tmp_path / "survey.csv"], tmp_path / "b").samples
    columns = ["time_ns", "lat_deg", "lon_deg", "depth_m", "temperature_c"]
    pd.testing.assert_frame_equal(again[columns], original[columns])
    assert set(again["position_source"]) == {"csv"}
    assert set(again["vehicle"]) == {"csv@survey.csv"}


def test_columns_are_mapped_by_name_with_iso_times_and_a_vehicle_column(tmp_path: Path) -> None:
    (tmp_path / "s.csv").write_text(
        "GPS Time;Boat;Latitude N;Longitude E;Depth (m);DO (mg/L)\n"
        "2019-07-16T14:00:00Z;ROV-A;40.52;-74.53;1.5;7.25\n"
        "2019-07-16T14:00:01.5;ROV-A;40.5201;-74.5301;2.0;7.5\n"
        "2019-07-16T14:00:00+01:00;ROV-B;40.6;-74.6;;8.0\n"
    )
    options = IngestOptions(
        variables=(parse_variable("do_mg_l=DO (mg/L)"),),
        csv_columns=(
            ("time", "GPS Time"),
            ("lat", "Latitude N"),
            ("lon", "Longitude E"),
            ("depth", "Depth (m)"),
            ("vehicle", "Boat"),
        ),
    )
    samples = ingest([tmp_path / "s.csv"], tmp_path / "c", options).samples
    a = samples[samples["vehicle"] == "ROV-A@s.csv"]
    b = samples[samples["vehicle"] == "ROV-B@s.csv"]
    assert a["time_ns"].tolist() == [1_563_285_600_000_000_000, 1_563_285_601_500_000_000]
    assert a["do_mg_l"].tolist() == [7.25, 7.5]
    assert a["depth_m"].tolist() == [1.5, 2.0]
    assert b["time_ns"].tolist() == [1_563_285_600_000_000_000 - 3_600_000_000_000]
    assert b["depth_m"].isna().all()


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    seconds=st.floats(1e9, 2e9, allow_nan=False), unit=st.sampled_from([1, 1_000, 1_000_000, 1_000_000_000])
)
def test_epoch_numbers_in_any_unit_become_the_same_instant(tmp_path: Path, seconds: float, unit: int) -> None:
    ns = round(seconds * 1e3) * 1_000_000  # whole ms, so every unit below holds it
    value = ns // (1_000_000_000 // unit) if unit < 1_000_000_000 else ns
    text = f"time,lat,lon,temperature_c\n{value if unit > 1 else f'{ns / 1e9:.3f}'},40.5,-74.5,12.0\n"
    (tmp_path / f"e{unit}.csv").write_text(text)
    samples = ingest([tmp_path / f"e{unit}.csv"], tmp_path / f"o{unit}").samples
    assert samples["time_ns"].iloc[0] == pytest.approx(ns, abs=1_000)


def test_missing_columns_are_named_with_the_header_and_how_to_map_them(tmp_path: Path) -> None:
    (tmp_path / "s.csv").write_text("GPS Time,Latitude N,Longitude E,t\n1563285600,40.5,-74.5,12\n")
    with pytest.raises(
        NoDataError,
        match=r"no column for time, lat, lon, temperature_c; the header has GPS Time, Latitude N, "
        r"Longitude E, t; map them with `csv_columns` KEY=NAME",
    ):
        ingest([tmp_path / "s.csv"], tmp_path / "c")
    options = IngestOptions(
        variables=(parse_variable("temperature_c=t"),),
        csv_columns=(("time", "GPS Time"), ("lat", "Latitude N"), ("lon", "Longitude E")),
    )
    assert len(ingest([tmp_path / "s.csv"], tmp_path / "d", options).samples) == 1


def test_a_mapped_column_absent_from_the_header_is_a_config_error(tmp_path: Path) -> None:
    (tmp_path / "s.csv").write_text("time,lat,lon,temperature_c\n1563285600,40.5,-74.5,12\n")
    with pytest.raises(ConfigError, match=r"s\.csv: csv column lat='Lat' is not in the header"):
        ingest([tmp_path / "s.csv"], tmp_path / "c", IngestOptions(csv_columns=(("lat", "Lat"),)))


def test_text_without_a_header_row_is_not_taken_for_a_csv(tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("1,2,3\n4,5,6\n")
    _tlog(tmp_path / "dive.tlog")
    result = ingest([tmp_path], tmp_path / "out")
    assert [Path(p).name for p in result.report["ignored_files"]] == ["notes.txt"]


def test_rows_without_a_time_position_or_value_are_dropped_and_counted(tmp_path: Path) -> None:
    (tmp_path / "s.csv").write_text(
        "time,lat,lon,temperature_c\n"
        "1563285600,40.52,-74.53,12.0\n"
        ",40.52,-74.53,12.1\n"  # no time
        "1563285602,,-74.53,12.2\n"  # no position
        "1563285603,40.52,-74.53,\n"  # no value
        "  ,40.52,-74.53,12.4\n"  # no time
        "1563285605,40.52,-74.53,12.5\n"
    )
    result = ingest([tmp_path / "s.csv"], tmp_path / "c")
    assert result.samples["time_ns"].tolist() == [1_563_285_600_000_000_000, 1_563_285_605_000_000_000]
    assert result.samples["temperature_c"].tolist() == [12.0, 12.5]
    report = result.report["files"][0]["report"]
    assert (report["rows_without_time"], report["rows_without_position"], report["rows_without_value"]) == (
        2,
        1,
        1,
    )
    assert result.warnings == [
        f"{tmp_path / 's.csv'}: damaged: rows dropped: 2 without a time, 1 without a position, "
        "1 without a value"
    ]


def test_a_blank_iso_time_drops_its_row_and_a_bad_one_names_its_line(tmp_path: Path) -> None:
    (tmp_path / "s.csv").write_text(
        "time_utc,lat,lon,temperature_c\n2019-07-16T14:00:00Z,40.52,-74.53,12.0\n,40.52,-74.53,12.1\n"
    )
    assert len(ingest([tmp_path / "s.csv"], tmp_path / "c").samples) == 1
    (tmp_path / "t.csv").write_text(
        "time_utc,lat,lon,temperature_c\n2019-07-16T14:00:00Z,40.52,-74.53,12.0\nnoon,40.52,-74.53,12.1\n"
    )
    with pytest.raises(InputError, match=r"t\.csv: line 3: time 'noon' is neither ISO 8601 nor a number"):
        ingest([tmp_path / "t.csv"], tmp_path / "d")


def test_a_ragged_row_is_one_error_line_naming_the_file_and_line(tmp_path: Path) -> None:
    (tmp_path / "s.csv").write_text(
        "time,lat,lon,temperature_c\n1563285600,40.52,-74.53,12.0\n1563285601,40.52,-74.53,12.1,oops\n"
    )
    result = CliRunner().invoke(app, ["ingest", str(tmp_path / "s.csv"), "-o", str(tmp_path / "c")])
    assert result.exit_code == 1
    assert result.stderr == f"error: {tmp_path / 's.csv'}: line 3: 5 fields where the header has 4\n"


def test_tables_of_other_tools_are_not_taken_for_survey_csvs(tmp_path: Path) -> None:
    (tmp_path / "train").mkdir()
    (tmp_path / "train" / "learning_curve.csv").write_text("step,reward,temperature_c\n0,1.5,12.0\n")
    _tlog(tmp_path / "dive.tlog")
    result = ingest([tmp_path], tmp_path / "out")
    assert [Path(p).name for p in result.report["ignored_files"]] == ["learning_curve.csv"]


def _ctd_export(path: Path, delimiter: str = "\t") -> Path:
    """A CTD export: tab-separated, units after a `;` in the names."""
    rows = ["TIME;UTC", "LATITUDE;DEG", "LONGITUDE;DEG", "TEMP;DEGC"]
    lines = [delimiter.join(rows)]
    for k in range(12):
        lines.append(
            delimiter.join([str(1563285600 + k), f"{40.52 + k * 1e-5:.6f}", "-74.53", f"{12 + k / 10:.1f}"])
        )
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


CTD_COLUMNS = (("time", "TIME;UTC"), ("lat", "LATITUDE;DEG"), ("lon", "LONGITUDE;DEG"))


def test_the_delimiter_is_the_one_that_splits_every_line_alike(tmp_path: Path) -> None:
    export = _ctd_export(tmp_path / "ctd.tsv")
    options = IngestOptions(variables=(parse_variable("temperature_c=TEMP;DEGC"),), csv_columns=CTD_COLUMNS)
    samples = ingest([export], tmp_path / "out", options).samples
    assert len(samples) == 12
    assert samples["temperature_c"].tolist() == pytest.approx([12 + k / 10 for k in range(12)])


def test_csv_delimiter_overrides_the_choice(tmp_path: Path, cli: CliRunner) -> None:
    export = _ctd_export(tmp_path / "ctd.tsv")
    args = ["ingest", str(export), "-o", str(tmp_path / "out"), "--variable", "temperature_c=TEMP;DEGC"]
    args += [f"--csv-column={k}={v}" for k, v in CTD_COLUMNS]
    ok = cli.invoke(app, [*args, "--csv-delimiter", "tab"])
    assert ok.exit_code == 0, ok.stderr
    wrong = cli.invoke(app, [*args, "--csv-delimiter", ";"])
    assert wrong.exit_code == 1
    assert "csv column time='TIME;UTC' is not in the header (TIME, UTC\tLATITUDE" in wrong.stderr


def _times_csv(path: Path, header: str, times: list[str]) -> Path:
    rows = [f"{t},{40.52 + k * 1e-5:.6f},-74.53,{12 + k / 10:.1f}" for k, t in enumerate(times)]
    path.write_text("\n".join([header, *rows]) + "\n", encoding="utf-8")
    return path


def test_day_first_times_by_csv_time_format(tmp_path: Path) -> None:
    survey = _times_csv(
        tmp_path / "s.csv",
        "time,lat,lon,temperature_c",
        ["30/09/2021 15:46:09.000", "01/10/2021 15:46:10.500"],
    )
    samples = ingest(
        [survey], tmp_path / "out", IngestOptions(csv_time_format="%d/%m/%Y %H:%M:%S.%f")
    ).samples
    assert samples["time_ns"].tolist() == [
        int(pd.Timestamp("2021-09-30T15:46:09Z").value),
        int(pd.Timestamp("2021-10-01T15:46:10.5Z").value),
    ]
    with pytest.raises(InputError, match=r"line 2: time '30/09/2021 15:46:09\.000' is neither ISO 8601"):
        ingest([survey], tmp_path / "iso")
    with pytest.raises(
        InputError,
        match=r"line 2: time '30/09/2021 15:46:09\.000' is not in `csv_time_format` '%m/%d/%Y %H:%M:%S\.%f'",
    ):
        ingest([survey], tmp_path / "us", IngestOptions(csv_time_format="%m/%d/%Y %H:%M:%S.%f"))


def test_a_date_and_a_time_column_make_the_time_and_local_times_take_their_zone(tmp_path: Path) -> None:
    survey = tmp_path / "qgc.csv"
    survey.write_text(
        "date,time,lat,lon,temperature_c\n2021-07-16,10:00:00,40.52,-74.53,12.0\n2021-07-16,10:00:01,40.52001,-74.53,12.1\n",
        encoding="utf-8",
    )
    utc = ingest([survey], tmp_path / "utc").samples
    assert utc["time_ns"].tolist() == [
        int(pd.Timestamp("2021-07-16T10:00:00Z").value) + k * 10**9 for k in range(2)
    ]
    local = ingest([survey], tmp_path / "ny", IngestOptions(csv_timezone="America/New_York")).samples
    assert (local["time_ns"] - utc["time_ns"]).tolist() == [4 * 3600 * 10**9] * 2  # EDT is UTC-4
    with pytest.raises(OptionError, match=r"^csv_timezone = 'Mars/Olympus': not a time zone"):
        IngestOptions(csv_timezone="Mars/Olympus")
