"""Campaign folders: one timeline per vehicle, one source per time range, no duplicated samples."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uwmarl_cli.ingest import IngestOptions, ingest
from uwmarl_cli.ingest.mcap_writer import write_blueos_mcap
from uwmarl_cli.mavlink.writer import Message, write_tlog

T0_NS = 1_563_285_600_000_000_000


def _dive(start_s: float, seconds: float, lat0: int = 405_200_000) -> list[tuple[int, Message]]:
    """Position and Bar30 at 4 Hz from `start_s` for `seconds`; values follow time, so copies agree."""
    out: list[tuple[int, Message]] = []
    for k in range(int(seconds * 4)):
        t = T0_NS + round((start_s + k / 4) * 1e9)
        step = int((t - T0_NS) // 250_000_000)
        out.append(
            (t, Message("GLOBAL_POSITION_INT", {"lat": lat0 + 9 * step, "lon": -745_300_000 - 4 * step}))
        )
        out.append(
            (
                t + 1_000,
                Message("SCALED_PRESSURE2", {"press_abs": 1013.0 + step / 10, "temperature": 1200 + step}),
            )
        )
    return out


def _tlog(path: Path, records: list[tuple[int, Message]]) -> None:
    write_tlog(path, [(t // 1000, m) for t, m in records])


def test_the_same_dive_as_tlog_and_mcap_gives_each_sample_once(tmp_path: Path) -> None:
    logs = tmp_path / "logs"
    logs.mkdir()
    _tlog(logs / "dive3.tlog", _dive(0, 60))
    write_blueos_mcap(logs / "dive3.mcap", _dive(0, 60))
    single = ingest([logs / "dive3.tlog"], tmp_path / "one").samples
    both = ingest([logs], tmp_path / "both")
    samples = both.samples
    assert len(samples) == len(single) == 240
    assert samples["time_ns"].is_unique
    assert set(samples["vehicle"]) == {"sys1@dive3.tlog"}
    assert set(samples["source_file"]) == {"dive3.tlog"}
    (timeline,) = both.report["timelines"].values()
    assert timeline["duplicates_dropped"] == 240
    assert sorted(Path(p).name for p in timeline["files"]) == ["dive3.mcap", "dive3.tlog"]


def test_a_dive_split_over_files_is_one_vehicle_named_after_its_first_file(tmp_path: Path) -> None:
    _tlog(tmp_path / "dive3-b.tlog", _dive(60, 30))
    _tlog(tmp_path / "dive3-a.tlog", _dive(0, 60))
    result = ingest([tmp_path], tmp_path / "out")
    samples = result.samples
    assert len(samples) == 360
    assert set(samples["vehicle"]) == {"sys1@dive3-a.tlog"}
    assert samples["time_ns"].is_monotonic_increasing
    assert set(samples["source_file"]) == {"dive3-a.tlog", "dive3-b.tlog"}


def test_partly_overlapping_copies_keep_the_union_once(tmp_path: Path) -> None:
    _tlog(tmp_path / "a.tlog", _dive(0, 60))
    write_blueos_mcap(tmp_path / "b.mcap", _dive(30, 60))
    samples = ingest([tmp_path], tmp_path / "out", IngestOptions(tolerance_s=0.1)).samples
    expected = np.unique([t for t, m in _dive(0, 60) + _dive(30, 60) if m.name == "SCALED_PRESSURE2"])
    # The tlog keeps µs stamps, the MCAP ns ones: compare at µs.
    assert np.array_equal(np.unique(samples["time_ns"].to_numpy() // 1000), expected // 1000)
    assert len(samples) == len(expected)


def test_two_vehicles_with_the_same_id_at_the_same_time_are_both_kept(tmp_path: Path) -> None:
    _tlog(tmp_path / "rov-a.tlog", _dive(0, 30))
    _tlog(tmp_path / "rov-b.tlog", _dive(0, 30, lat0=405_300_000))  # about 1.1 km north
    result = ingest([tmp_path], tmp_path / "out")
    counts = result.samples["vehicle"].value_counts().to_dict()
    assert counts == {"sys1@rov-a.tlog": 120, "sys1@rov-b.tlog": 120}
    assert all(t["duplicates_dropped"] == 0 for t in result.report["timelines"].values())


def test_vehicles_in_different_folders_are_not_merged(tmp_path: Path) -> None:
    (tmp_path / "site1").mkdir()
    (tmp_path / "site2").mkdir()
    _tlog(tmp_path / "site1" / "d.tlog", _dive(0, 10))
    _tlog(tmp_path / "site2" / "e.tlog", _dive(100, 10))
    samples = ingest([tmp_path], tmp_path / "out").samples
    assert samples["vehicle"].value_counts().to_dict() == {"sys1@d.tlog": 40, "sys1@e.tlog": 40}


def _battery(start_s: float, seconds: float, first_pct: int, last_pct: int) -> list[tuple[int, Message]]:
    """BATTERY_STATUS at 1 Hz draining linearly from `first_pct` to `last_pct`."""
    n = int(seconds)
    levels = np.linspace(first_pct, last_pct, n).round().astype(int)
    return [
        (T0_NS + round((start_s + k) * 1e9) + 2_000, Message("BATTERY_STATUS", {"battery_remaining": int(p)}))
        for k, p in enumerate(levels)
    ]


def test_a_vehicle_of_two_dives_reports_the_battery_level_of_its_latest_dive(tmp_path: Path) -> None:
    _tlog(tmp_path / "dive1.tlog", sorted(_dive(0, 60) + _battery(0, 60, 95, 80), key=lambda r: r[0]))
    _tlog(tmp_path / "dive2.tlog", sorted(_dive(600, 60) + _battery(600, 60, 78, 55), key=lambda r: r[0]))
    result = ingest([tmp_path], tmp_path / "out")
    (vehicle,) = result.report["vehicles"].values()
    last = result.samples.iloc[-1]
    assert last["source_file"] == "dive2.tlog"
    assert vehicle["last_lat_deg"] == last["lat_deg"]
    assert vehicle["battery_remaining_pct"] == 55.0
