"""The sample campaign's BlueOS MCAP site gives its tlog site's samples, less what the tlogs' damage cost."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uwmarl_cli import synth
from uwmarl_cli.ingest import ingest
from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR

SITE = "carnegie"
BLUEOS_SITE = f"{SITE}-blueos"
TRUTH = json.loads((SAMPLE_CAMPAIGN_DIR / "truth.json").read_text(encoding="utf-8"))
#: The message each `position_source` of the samples table comes from.
POSITION_TYPE = {
    "global_position_int": "GLOBAL_POSITION_INT",
    "gps_raw_int": "GPS_RAW_INT",
    "local_ned+origin": "LOCAL_POSITION_NED",
}
READING_TYPE = "SCALED_PRESSURE2"
# A seed whose bit flips hit the Carnegie tlogs where it shows: a temperature reading and a position fix.
DAMAGING_SEED = 39

Spoiled = dict[tuple[int, str], set[int]]


def _spoiled(folder: Path, truth: dict[str, Any]) -> Spoiled:
    """(sysid, message type) -> arrival times (µs) of the site's tlog frames that a bit flip made unreadable."""
    out: Spoiled = {}
    for rel, info in truth["files"].items():
        if info["format"] != "tlog" or info["site"] != SITE:
            continue
        data = (folder / rel).read_bytes()
        for flip in info["bit_flipped_frames"]:
            at = flip["record_offset"]  # a record starts with its 8-byte big-endian µs stamp
            stamp = int.from_bytes(data[at : at + 8], "big")
            out.setdefault((info["system_id"], flip["type"]), set()).add(stamp)
    return out


def _by_sysid(samples: pd.DataFrame) -> pd.DataFrame:
    """Samples keyed by (sysid, time_ns): vehicle names differ between the sites by file name."""
    sysid = samples["vehicle"].str.extract(r"^sys(\d+)@", expand=False).astype("int64")
    keyed = samples.drop(columns=["vehicle", "source_file"]).assign(sysid=sysid)
    return keyed.set_index(["sysid", "time_ns"]).sort_index()


def _damaged(mcap: pd.DataFrame, spoiled: Spoiled) -> tuple[pd.Index, pd.Index]:
    """The MCAP samples whose reading the tlogs lost, and those whose position fix they lost."""
    sysid = mcap.index.get_level_values("sysid").to_numpy()
    t_us = mcap.index.get_level_values("time_ns").to_numpy() // 1000
    dt_us = mcap["position_dt_ns"].to_numpy() // 1000
    fix_type = mcap["position_source"].map(POSITION_TYPE).to_numpy()
    lost_reading = np.array(
        [t in spoiled.get((s, READING_TYPE), set()) for s, t in zip(sysid, t_us, strict=True)]
    )
    # The fix used lies position_dt before or after the reading.
    lost_fix = np.array(
        [
            bool({t - dt, t + dt} & spoiled.get((s, f), set()))
            for s, t, dt, f in zip(sysid, t_us, dt_us, fix_type, strict=True)
        ]
    )
    return mcap.index[lost_reading], mcap.index[lost_fix & ~lost_reading]


def _compare_sites(folder: Path, truth: dict[str, Any], out: Path) -> tuple[int, int]:
    """Ingest the tlog and the MCAP site, check they agree but for the damage; return (lost readings, lost fixes)."""
    tlog = _by_sysid(ingest([folder / SITE], out / "tlog").samples)
    mcap = _by_sysid(ingest([folder / BLUEOS_SITE], out / "mcap").samples)
    # Depth comes from the reading's own frame, so only its loss (not another frame's) changes depth.
    assert set(mcap["depth_source"]) == {"scaled_pressure2"}
    lost_readings, lost_fixes = _damaged(mcap, _spoiled(folder, truth))
    assert tlog.index.equals(mcap.index.drop(lost_readings))
    same = mcap.index.drop(lost_readings.union(lost_fixes))
    pd.testing.assert_frame_equal(tlog.loc[same], mcap.loc[same], check_exact=True)
    # Where the tlog lost the nearest fix it took the next one: another position, no nearer in time.
    moved_tlog, moved_mcap = tlog.loc[lost_fixes], mcap.loc[lost_fixes]
    assert (moved_tlog["position_dt_ns"] >= moved_mcap["position_dt_ns"]).all()
    assert (moved_tlog[["lat_deg", "lon_deg"]] != moved_mcap[["lat_deg", "lon_deg"]]).any(axis=1).all()
    return len(lost_readings), len(lost_fixes)


def test_blueos_site_gives_the_tlog_sites_samples_but_for_the_tlogs_damage(tmp_path: Path) -> None:
    _compare_sites(SAMPLE_CAMPAIGN_DIR, TRUTH, tmp_path)


def test_blueos_site_has_one_sample_per_simulated_reading_named_after_its_mcap(tmp_path: Path) -> None:
    samples = ingest([SAMPLE_CAMPAIGN_DIR / BLUEOS_SITE], tmp_path / "mcap").samples
    mcaps = {rel: info for rel, info in TRUTH["files"].items() if rel.startswith(f"{BLUEOS_SITE}/")}
    assert len(samples) == sum(info["temperature_samples"] for info in mcaps.values())
    expected = {f"sys{info['system_id']}@{Path(rel).name}" for rel, info in mcaps.items()}
    assert set(samples["vehicle"]) == expected


def test_readings_and_fixes_a_bit_flip_spoiled_are_the_only_differences(tmp_path: Path) -> None:
    folder = tmp_path / "sample-campaign"
    truth = synth.write_sample_campaign(folder, seed=DAMAGING_SEED)
    lost_readings, lost_fixes = _compare_sites(folder, truth, tmp_path)
    # The seed is chosen so both kinds of loss occur; otherwise this test would check nothing more.
    assert lost_readings > 0 and lost_fixes > 0


def test_tlog_and_mcap_of_the_same_dives_in_one_folder_give_each_reading_once(tmp_path: Path) -> None:
    dives = tmp_path / "day"
    dives.mkdir()
    for site in (SITE, BLUEOS_SITE):
        for log in sorted((SAMPLE_CAMPAIGN_DIR / site).iterdir()):
            shutil.copy(log, dives / log.name)
    keyed = _by_sysid(ingest([dives], tmp_path / "both").samples)
    assert not keyed.index.duplicated().any()
    mcaps = [info for rel, info in TRUTH["files"].items() if rel.startswith(f"{BLUEOS_SITE}/")]
    assert len(keyed) == sum(info["temperature_samples"] for info in mcaps)
