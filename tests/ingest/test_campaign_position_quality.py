"""Position quality: a UGPS's frozen fix while the vehicle moves is dropped; a vehicle at rest keeps its fixes."""

from __future__ import annotations

from pathlib import Path

from uwmarl_cli.ingest import ingest
from uwmarl_cli.mavlink.writer import Message, write_tlog

T0_US = 1_563_285_600_000_000
LAT0, LON0 = 405_200_000, -745_300_000


def _dive(path: Path, frozen_from: int, frozen_to: int, diving: bool) -> None:
    """60 s at 4 Hz: GLOBAL_POSITION_INT freezes between two steps; GPS_RAW_INT keeps the truth."""
    records = []
    for k in range(240):
        t = T0_US + k * 250_000
        true_lat = LAT0 + 20 * k  # about 0.55 m per second north
        shown = LAT0 + 20 * frozen_from if frozen_from <= k < frozen_to else true_lat
        records.append((t, Message("GLOBAL_POSITION_INT", {"lat": shown, "lon": LON0})))
        records.append((t + 5, Message("GPS_RAW_INT", {"lat": true_lat, "lon": LON0, "fix_type": 3})))
        press = 1013.0 + (k / 4 if diving else 0.0)
        records.append((t + 10, Message("SCALED_PRESSURE2", {"press_abs": press, "temperature": 1300})))
    write_tlog(path, records)


def test_frozen_ugps_fix_while_moving_is_dropped_and_the_next_source_used(tmp_path: Path) -> None:
    _dive(tmp_path / "dive.tlog", 80, 160, diving=True)  # 20 s frozen
    result = ingest([tmp_path / "dive.tlog"], tmp_path / "out")
    samples = result.samples
    assert len(samples) == 240
    sources = samples["position_source"].tolist()
    # Readings more than the 1 s tolerance from any live GLOBAL_POSITION_INT fix fall back to GPS_RAW_INT;
    # those nearer take the live fix of the better-ranked source.
    assert sources[84:156] == ["gps_raw_int"] * 72
    assert set(sources[:80] + sources[160:]) == {"global_position_int"}
    assert result.report["files"][0]["frozen_fixes_dropped"] == {
        "sys1@dive.tlog": {"global_position_int": 80}
    }
    assert any("dropped frozen position fixes (80 global_position_int)" in w for w in result.warnings)
    # Every sample lies within a second's travel (0.55 m) of the truth; the frozen fix was up to 17 m off.
    truth = (LAT0 + 20 * samples.index.to_numpy()) / 1e7
    assert ((samples["lat_deg"] - truth).abs() <= 80e-7 + 1e-12).all()


def test_a_short_repeat_is_not_a_frozen_fix(tmp_path: Path) -> None:
    _dive(tmp_path / "dive.tlog", 80, 100, diving=True)  # 5 s: below the threshold
    samples = ingest([tmp_path / "dive.tlog"], tmp_path / "out").samples
    assert set(samples["position_source"]) == {"global_position_int"}


def test_a_vehicle_at_rest_keeps_its_identical_fixes(tmp_path: Path) -> None:
    records = []
    for k in range(240):
        t = T0_US + k * 250_000
        records.append((t, Message("GLOBAL_POSITION_INT", {"lat": LAT0, "lon": LON0})))
        records.append((t + 10, Message("SCALED_PRESSURE2", {"press_abs": 1013.0, "temperature": 1300})))
    write_tlog(tmp_path / "rest.tlog", records)
    result = ingest([tmp_path / "rest.tlog"], tmp_path / "out")
    assert len(result.samples) == 240
    assert result.report["files"][0]["frozen_fixes_dropped"] == {}
