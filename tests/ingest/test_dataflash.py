"""DataFlash ingest: BARO instance 1 is the water, TimeUS goes onto UTC by GPS, an offset or a tlog."""

from __future__ import annotations

import datetime as dt
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from pymavlink import DFReader
from typer.testing import CliRunner

from uwmarl_cli.cli import app
from uwmarl_cli.errors import InputError, NoDataError, OptionError
from uwmarl_cli.ingest import IngestOptions, ingest, parse_variable, read_file
from uwmarl_cli.ingest.dataflash_adapter import read_variables
from uwmarl_cli.ingest.stage import damage_warnings
from uwmarl_cli.mavlink.dataflash import (
    Format,
    encode_dataflash,
    read_dataflash,
    write_dataflash,
)
from uwmarl_cli.mavlink.writer import Message, write_tlog

FORMATS = [
    Format(129, "PARM", "QNf", ("TimeUS", "Name", "Value")),
    Format(130, "GPS", "QBIHLL", ("TimeUS", "Status", "GMS", "GWk", "Lat", "Lng")),
    Format(131, "POS", "QLL", ("TimeUS", "Lat", "Lng")),
    Format(132, "BARO", "QBff", ("TimeUS", "I", "Press", "Temp")),
]
WEEK, MS0 = 2062, 309_600_000  # 2019-07-16 13:59:42 GPS = 13:59:24 UTC
BOOT_US = 60_000_000


def _records(n: int = 40, gps_week: int = WEEK, with_gps: bool = True) -> list[tuple[str, dict[str, Any]]]:
    out: list[tuple[str, dict[str, Any]]] = [
        ("PARM", {"TimeUS": 1000, "Name": "SYSID_THISMAV", "Value": 1.0})
    ]
    for k in range(n):
        t = BOOT_US + k * 100_000
        if with_gps:
            out.append(
                (
                    "GPS",
                    {
                        "TimeUS": t,
                        "Status": 3,
                        "GMS": MS0 + k * 100,
                        "GWk": gps_week,
                        "Lat": 40.52,
                        "Lng": -74.53,
                    },
                )
            )
        out.append(("POS", {"TimeUS": t + 10, "Lat": 40.52 + k * 1e-6, "Lng": -74.53}))
        out.append(("BARO", {"TimeUS": t + 20, "I": 0, "Press": 99_000.0, "Temp": 47.0}))
        out.append(("BARO", {"TimeUS": t + 30, "I": 1, "Press": 101_300.0 + 50.0 * k, "Temp": 12.0 + k / 10}))
    return out


def _utc_ns(week: int, ms: int) -> int:
    gps = dt.datetime(1980, 1, 6, tzinfo=dt.UTC) + dt.timedelta(weeks=week, milliseconds=ms)
    return round((gps - dt.timedelta(seconds=18)).timestamp() * 1e9)


def test_water_is_baro_instance_1_and_time_is_utc_through_gps_week(tmp_path: Path) -> None:
    write_dataflash(tmp_path / "dive.BIN", FORMATS, _records())
    result = ingest([tmp_path / "dive.BIN"], tmp_path / "c")
    samples = result.samples
    assert result.report["files"][0]["format"] == "dataflash"
    assert len(samples) == 40
    assert samples["temperature_c"].to_numpy() == pytest.approx(12.0 + np.arange(40) / 10, abs=1e-5)
    boot_utc = _utc_ns(WEEK, MS0) - BOOT_US * 1000
    assert samples["time_ns"].tolist() == [boot_utc + (BOOT_US + k * 100_000 + 30) * 1000 for k in range(40)]
    assert set(samples["position_source"]) == {"pos"}
    assert samples["depth_m"].iloc[-1] == pytest.approx(39 * 50.0 / (997.0 * 9.80665))
    assert set(samples["vehicle"]) == {"sys1@dive.BIN"}


def test_no_gps_time_is_refused_with_how_to_give_an_offset(tmp_path: Path, cli: Any) -> None:
    write_dataflash(tmp_path / "dive.BIN", FORMATS, _records(with_gps=False))
    with pytest.raises(InputError, match=r"dive\.BIN: cannot put on UTC: .*as `time_offset_s` \(seconds since"):
        ingest([tmp_path / "dive.BIN"], tmp_path / "c")
    result = cli.invoke(app, ["ingest", str(tmp_path / "dive.BIN"), "-o", str(tmp_path / "c")])
    assert result.exit_code == 1
    assert "as --time-offset (seconds since" in result.stderr and "Traceback" not in result.stderr


def test_time_offset_places_a_log_without_gps_time(tmp_path: Path) -> None:
    write_dataflash(tmp_path / "dive.BIN", FORMATS, _records(with_gps=False))
    boot_s = 1_563_285_000.25
    samples = ingest([tmp_path / "dive.BIN"], tmp_path / "c", IngestOptions(time_offset_s=boot_s)).samples
    assert samples["time_ns"].iloc[0] == round(boot_s * 1e9) + (BOOT_US + 30) * 1000


def _overlapping_tlog(path: Path, boot_utc_us: int) -> None:
    """A tlog of the same boot as `_records()`: its SYSTEM-time stamps put the BIN's clock on UTC."""
    tlog = [
        (
            boot_utc_us + BOOT_US + k * 250_000,
            Message(
                "SCALED_PRESSURE2",
                {"time_boot_ms": (BOOT_US + k * 250_000) // 1000, "press_abs": 1013.0, "temperature": 1300},
            ),
        )
        for k in range(16)
    ] + [
        (
            boot_utc_us + BOOT_US + k * 250_000 + 5,
            Message(
                "GLOBAL_POSITION_INT",
                {"time_boot_ms": (BOOT_US + k * 250_000) // 1000, "lat": 405_200_000, "lon": -745_300_000},
            ),
        )
        for k in range(16)
    ]
    write_tlog(path, sorted(tlog, key=lambda r: r[0]))


def test_an_overlapping_tlog_of_the_same_boot_puts_the_log_on_utc(tmp_path: Path) -> None:
    write_dataflash(tmp_path / "dive.BIN", FORMATS, _records(with_gps=False))
    boot_utc_us = 1_563_285_600_000_000
    _overlapping_tlog(tmp_path / "dive.tlog", boot_utc_us)
    result = ingest([tmp_path], tmp_path / "c")
    from_bin = result.samples[result.samples["source_file"] == "dive.BIN"]
    assert len(from_bin) > 0
    assert from_bin["time_ns"].min() >= boot_utc_us * 1000 + BOOT_US * 1000
    bin_report = next(f for f in result.report["files"] if f["path"].endswith(".BIN"))
    assert bin_report["report"]["time_base"] == "boot_clock_of"


def test_a_dataflash_variable_reads_with_the_tlog_that_puts_the_log_on_utc(tmp_path: Path) -> None:
    write_dataflash(tmp_path / "dive.BIN", FORMATS, _records(with_gps=False))
    boot_utc_us = 1_563_285_600_000_000
    _overlapping_tlog(tmp_path / "dive.tlog", boot_utc_us)
    options = IngestOptions(variables=(parse_variable("air_c=BARO[0].Temp"),))
    result = ingest([tmp_path / "dive.BIN", tmp_path / "dive.tlog"], tmp_path / "c", options)
    assert set(result.samples["source_file"]) == {"dive.BIN"}
    assert result.samples["air_c"].to_numpy() == pytest.approx(47.0)
    assert result.samples["time_ns"].min() >= boot_utc_us * 1000 + BOOT_US * 1000  # placed by the tlog
    tlog_report = next(f for f in result.report["files"] if f["path"].endswith(".tlog"))
    assert any("no BARO[0].Temp for air_c (a DataFlash message)" in p for p in tlog_report["problems"])
    # Without a DataFlash log a DataFlash source is a mistake: MAVLink has no such message.
    with pytest.raises(
        OptionError, match=r"^variable = 'BARO\[0\]\.Temp': no MAVLink message .* give that log too"
    ):
        ingest([tmp_path / "dive.tlog"], tmp_path / "d", options)


def test_ardusub_log_without_position_is_refused_listing_its_messages(real_logs: Path) -> None:
    log = real_logs / "ardusub-small.BIN"
    with pytest.raises(
        NoDataError, match=r"no position \(no GPS with a 3D fix, no POS\).*it holds .*BARO 474"
    ):
        ingest([log], Path("/nonexistent-output-never-written"))
    result = read_file(log, IngestOptions())
    assert result.format == "dataflash"
    assert result.report["time_base"] == "boot"


def test_ardusub_external_baro_is_instance_1(real_logs: Path) -> None:
    baro = read_dataflash(real_logs / "ardusub-small.BIN", ["BARO"]).get("BARO")
    assert baro is not None
    external = baro["I"] == 1
    # The real log's external Bar30: 977–979 hPa and about 18.5 °C; the internal one is warmer.
    assert 977.0 <= baro["Press"][external].min() / 100 <= baro["Press"][external].max() / 100 <= 979.5
    assert baro["Temp"][external].mean() < baro["Temp"][~external].mean()


def test_truncated_arduplane_log_reads_with_gps_time_like_dfreader(real_logs: Path, tmp_path: Path) -> None:
    log = real_logs / "arduplane-px4v4-truncated.BIN"
    with pytest.raises(NoDataError, match=r"no variable \(no BARO instance 1"):
        ingest([log], tmp_path / "a")
    options = IngestOptions(variables=(parse_variable("baro_temp_c=BARO.Temp"),))
    samples = ingest([log], tmp_path / "b", options).samples
    reader = DFReader.DFReader_binary(str(log), zero_time_base=False)
    oracle = []
    while (m := reader.recv_match(type="BARO")) is not None:
        oracle.append((m._timestamp, m.Temp))
    assert len(samples) == len(oracle) == 8
    # DFReader sets its clock from the first GPS fix, ingest from the median over fixes: a few ms apart.
    assert samples["time_ns"].to_numpy() / 1e9 == pytest.approx([t for t, _ in oracle], abs=1e-2)
    assert samples["baro_temp_c"].tolist() == [v for _, v in oracle]
    assert samples["lat_deg"].between(-35.37, -35.36).all()


def test_explicit_baro_temp_reads_instance_1_and_an_index_picks_another(real_logs: Path) -> None:
    log = read_dataflash(real_logs / "ardusub-small.BIN", ["BARO"])
    options = IngestOptions(
        variables=(
            parse_variable("water_c=BARO.Temp"),
            parse_variable("water1_c=BARO[1].Temp"),
            parse_variable("enclosure_c=BARO[0].Temp"),
        )
    )
    readings, missing = read_variables(log, options)
    assert missing == []
    water, water1, enclosure = (readings[c].dropna() for c in ("water_c", "water1_c", "enclosure_c"))
    assert len(water) == len(enclosure) == 237
    assert water.tolist() == water1.tolist()
    assert water.between(18.0, 19.0).all()  # the water; the enclosure runs near 47 °C
    assert enclosure.between(46.0, 48.0).all()


def test_a_message_of_several_instances_must_name_one(tmp_path: Path) -> None:
    formats = [*FORMATS, Format(133, "MAG", "QBhhh", ("TimeUS", "I", "MagX", "MagY", "MagZ"))]
    records = _records() + [("MAG", {"TimeUS": BOOT_US + k, "I": k % 2, "MagX": k}) for k in range(10)]
    write_dataflash(tmp_path / "mag.BIN", formats, records)
    options = IngestOptions(variables=(parse_variable("mag_x=MAG.MagX"),))
    with pytest.raises(
        OptionError,
        match=r"^variable = 'MAG\.MagX': .*mag\.BIN has MAG instances 0, 1; name one, e\.g\. MAG\[0\]\.MagX",
    ):
        ingest([tmp_path / "mag.BIN"], tmp_path / "out", options)
    one = IngestOptions(variables=(parse_variable("mag_x=MAG[1].MagX"),))
    assert read_variables(read_dataflash(tmp_path / "mag.BIN", ["MAG"]), one)[0]["mag_x"].tolist() == [
        1.0,
        3.0,
        5.0,
        7.0,
        9.0,
    ]


def _with_bad_format(data: bytes, at: int) -> bytes:
    damaged = bytearray(data)
    damaged[at + 9] = ord("X")  # no DataFlash type is called X: DFReader refuses the file
    return bytes(damaged)


def test_a_damaged_header_is_one_error_line_naming_the_file(real_logs: Path, tmp_path: Path) -> None:
    bad = tmp_path / "header.BIN"
    bad.write_bytes(_with_bad_format((real_logs / "ardusub-small.BIN").read_bytes(), 0))
    result = CliRunner().invoke(app, ["ingest", str(bad), "-o", str(tmp_path / "out")])
    assert result.exit_code == 1
    assert result.stderr == (
        f"error: {bad}: not a readable DataFlash log (Exception: Unsupported format char: 'X' "
        "in message FMT) (at byte 0)\n"
    )


def test_a_damaged_record_mid_file_is_read_up_to_and_reported(tmp_path: Path) -> None:
    records = _records()
    clean = encode_dataflash(FORMATS, records)
    cut = len(encode_dataflash(FORMATS, records[: len(records) // 2]))  # a record boundary mid-file
    # A damaged FMT record between two data records: what comes before it is good, the rest is not read.
    extra = encode_dataflash([Format(140, "XTRA", "Qf", ("TimeUS", "V"))], [])
    data = clean[:cut] + _with_bad_format(extra, 89)[89:] + clean[cut:]
    (tmp_path / "middle.BIN").write_bytes(data)
    result = read_file(tmp_path / "middle.BIN", IngestOptions())
    (warning,) = result.report["warnings"]
    assert (
        warning
        == f"damaged FMT record at byte {cut}: read up to it, {len(data) - cut} bytes after it not read"
    )
    assert result.contents["BARO"] == sum(name == "BARO" for name, _ in records[: len(records) // 2])
    assert any("damaged: damaged FMT record" in w for w in damage_warnings(result))


def test_a_cut_tail_reads_every_whole_record(real_logs: Path, tmp_path: Path) -> None:
    data = (real_logs / "ardusub-small.BIN").read_bytes()
    (tmp_path / "cut.BIN").write_bytes(data[: len(data) // 2 + 7])  # mid-record, most likely
    whole = read_dataflash(real_logs / "ardusub-small.BIN", ["BARO"]).counts
    cut = read_dataflash(tmp_path / "cut.BIN", ["BARO"]).counts
    assert 0 < cut["BARO"] < whole["BARO"]


def test_inspect_says_a_boot_clock_span_is_time_since_boot(real_logs: Path) -> None:
    result = CliRunner().invoke(app, ["inspect", str(real_logs / "ardusub-small.BIN")])
    assert result.exit_code == 0
    time_line = result.stdout.splitlines()[1]
    assert time_line.startswith(
        "  time: 265.7 s .. 289.3 s since boot (23.6 s); the log's clock is not on UTC"
    )
    assert "1970" not in result.stdout


def test_inspect_prints_a_gps_timed_span_in_utc(tmp_path: Path) -> None:
    write_dataflash(tmp_path / "gps.BIN", FORMATS, _records())
    result = CliRunner().invoke(app, ["inspect", str(tmp_path / "gps.BIN")])
    time_line = result.stdout.splitlines()[1]
    assert time_line.startswith("  time: 2019-07-1") and "since boot" not in time_line


def test_an_index_0_reads_a_log_written_before_instance_columns(real_logs: Path, tmp_path: Path) -> None:
    log = real_logs / "arduplane-px4v4-truncated.BIN"
    plain = ingest([log], tmp_path / "a", IngestOptions(variables=(parse_variable("t=BARO.Temp"),))).samples
    first = ingest(
        [log], tmp_path / "b", IngestOptions(variables=(parse_variable("t=BARO[0].Temp"),))
    ).samples
    assert len(first) == 8
    pd.testing.assert_frame_equal(first, plain)
    with pytest.raises(NoDataError, match=r"no BARO\[1\]\.Temp for t"):
        ingest([log], tmp_path / "c", IngestOptions(variables=(parse_variable("t=BARO[1].Temp"),)))
