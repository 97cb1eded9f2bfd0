"""The bundled sample campaign: regenerates byte for byte, and is what its truth.json says."""

from __future__ import annotations

import hashlib
import json
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil

from uwmarl_cli import synth
from uwmarl_cli.layout import SAMPLE_CAMPAIGN_DIR

TRUTH = json.loads((SAMPLE_CAMPAIGN_DIR / "truth.json").read_text(encoding="utf-8"))
TLOGS = sorted(rel for rel, info in TRUTH["files"].items() if info["format"] == "tlog")
MCAPS = sorted(rel for rel, info in TRUTH["files"].items() if info["format"] == "blueos-mcap")


def _files(folder: Path) -> dict[str, bytes]:
    return {
        p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def _without_version(manifest_bytes: bytes) -> dict[str, Any]:
    data = json.loads(manifest_bytes)
    data.pop("version")
    return data


def test_regenerating_gives_the_committed_bytes(tmp_path: Path) -> None:
    fresh = tmp_path / "sample-campaign"
    synth.write_sample_campaign(fresh, seed=TRUTH["seed"])
    committed, regenerated = _files(SAMPLE_CAMPAIGN_DIR), _files(fresh)
    assert sorted(committed) == sorted(regenerated)
    # The manifest names the tool version that wrote it; everything else must match exactly.
    assert _without_version(committed.pop("manifest.json")) == _without_version(
        regenerated.pop("manifest.json")
    )
    for name, data in committed.items():
        assert data == regenerated[name], name


def test_the_campaign_is_small_and_labelled_synthetic() -> None:
    assert TRUTH["synthetic"] is True
    assert "Synthetic" in TRUTH["description"]
    assert all("synthetic" in site["title"] for site in TRUTH["sites"].values())
    # Four tlogs (~2.9 MB) and two BlueOS MCAPs, whose per-message index and firehose copy
    # make each about twice its tlog.
    assert sum(len(d) for d in _files(SAMPLE_CAMPAIGN_DIR).values()) < 6_000_000


@pytest.mark.parametrize("rel", sorted(TRUTH["files"]))
def test_committed_files_match_their_recorded_hash_and_size(rel: str) -> None:
    data = (SAMPLE_CAMPAIGN_DIR / rel).read_bytes()
    assert len(data) == TRUTH["files"][rel]["bytes"]
    assert hashlib.sha256(data).hexdigest() == TRUTH["files"][rel]["sha256"]


@pytest.fixture(scope="module")
def simulated() -> list[synth.SimSurvey]:
    """Every vehicle's survey, simulated afresh (not read from the files)."""
    return [survey for survey, *_ in synth.sample_campaign(TRUTH["seed"])]


@pytest.mark.parametrize("site_key", sorted(TRUTH["sites"]))
def test_simulated_temperatures_and_patch_cells_are_what_truth_says(
    simulated: list[synth.SimSurvey], site_key: str
) -> None:
    site_truth = TRUTH["sites"][site_key]
    surveys = [s for s in simulated if s.site.key == site_key]
    assert len(surveys) == 2
    temp = np.concatenate([s.samples.temperature_c for s in surveys])
    low, high = site_truth["temperature_field"]["range_c"]
    assert low <= temp.min() and temp.max() <= high
    assert temp.max() - temp.min() > 0.6  # the samples span most of the stated range

    field = surveys[0].site.field
    row, col = field.cell_of(
        np.concatenate([s.samples.east_m for s in surveys]),
        np.concatenate([s.samples.north_m for s in surveys]),
    )
    assert (row >= 0).all()
    counts = np.zeros((4, 4), int)
    np.add.at(counts, (row, col), 1)
    assert counts.min() >= 100
    var = np.array([[temp[(row == r) & (col == c)].var(ddof=1) for c in range(4)] for r in range(4)])
    patches = {(p["row"], p["col"]) for p in site_truth["temperature_field"]["patches"]}
    top = {divmod(int(i), 4) for i in np.argsort(var, axis=None)[::-1][: len(patches)]}
    assert top == patches


def _messages(rel: str, types: list[str]) -> dict[str, list[Any]]:
    conn = mavutil.mavlink_connection(str(SAMPLE_CAMPAIGN_DIR / rel), dialect="ardupilotmega")
    out: dict[str, list[Any]] = {t: [] for t in types}
    while (msg := conn.recv_match(type=types)) is not None:
        out[msg.get_type()].append(msg)
    return out


_POSITION_TYPES = [
    "GLOBAL_POSITION_INT",
    "GPS_RAW_INT",
    "LOCAL_POSITION_NED",
    "GPS_GLOBAL_ORIGIN",
    "HEARTBEAT",
]


@pytest.mark.parametrize("rel", [r for r in TLOGS if "dvl" in r])
def test_dvl_vehicle_has_no_global_fix_but_local_position_and_an_origin(rel: str) -> None:
    msgs = _messages(rel, _POSITION_TYPES)
    assert msgs["GLOBAL_POSITION_INT"] and all(m.lat == 0 and m.lon == 0 for m in msgs["GLOBAL_POSITION_INT"])
    assert all(m.fix_type == 0 for m in msgs["GPS_RAW_INT"])
    assert len(msgs["LOCAL_POSITION_NED"]) >= TRUTH["files"][rel]["intact_frames"]["LOCAL_POSITION_NED"] - 3
    origin = TRUTH["files"][rel]["ekf_origin_lat_lon_deg"]
    assert {(m.latitude / 1e7, m.longitude / 1e7) for m in msgs["GPS_GLOBAL_ORIGIN"]} == {tuple(origin)}
    assert {(m.type, m.autopilot) for m in msgs["HEARTBEAT"] if m.get_srcSystem() != 255} == {(12, 3)}


def _region_local(site_key: str, lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    site = TRUTH["sites"][site_key]
    return synth.latlon_to_local(site["centre_lat_deg"], site["centre_lon_deg"], lat, lon)


@pytest.mark.parametrize("rel", TLOGS)
def test_reported_positions_fall_inside_the_region(rel: str) -> None:
    info = TRUTH["files"][rel]
    msgs = _messages(rel, _POSITION_TYPES)
    if "surface" in rel:
        gpi = msgs["GLOBAL_POSITION_INT"]
        assert all(m.lat != 0 for m in gpi) and all(m.fix_type == 3 for m in msgs["GPS_RAW_INT"])
        east, north = _region_local(
            info["site"], np.array([m.lat for m in gpi]) / 1e7, np.array([m.lon for m in gpi]) / 1e7
        )
    else:
        origin_east, origin_north = _region_local(
            info["site"], *map(np.array, info["ekf_origin_lat_lon_deg"])
        )
        ned = msgs["LOCAL_POSITION_NED"]
        east = origin_east + np.array([m.y for m in ned])
        north = origin_north + np.array([m.x for m in ned])
    half = TRUTH["sites"][info["site"]]["region"]["size_m"] / 2
    assert np.abs(east).max() < half + 0.2 and np.abs(north).max() < half + 0.2
    # The track spans the region: to its edges along lanes, to the outer lanes' centres across them.
    assert min(np.ptp(east), np.ptp(north)) > 2 * half - 1.0


@pytest.mark.parametrize("rel", TLOGS)
def test_bar30_reads_the_water_and_the_internal_barometer_the_enclosure_air(rel: str) -> None:
    info = TRUTH["files"][rel]
    site = TRUTH["sites"][info["site"]]
    msgs = _messages(rel, ["SCALED_PRESSURE", "SCALED_PRESSURE2"])
    water = np.array([m.temperature for m in msgs["SCALED_PRESSURE2"]]) / 100
    low, high = site["temperature_field"]["range_c"]
    assert low <= water.min() and water.max() <= high
    air = np.array([m.temperature for m in msgs["SCALED_PRESSURE"]]) / 100
    assert 29.0 < np.median(air) < 33.0
    # Depth from the Bar30 by hydrostatics, fresh water over the site's surface pressure.
    press = np.array([m.press_abs for m in msgs["SCALED_PRESSURE2"]])
    depth = (press - site["surface_pressure_hpa"]) * 100 / (site["water_density_kg_m3"] * 9.80665)
    assert np.median(depth) == pytest.approx(info["depth_m"], abs=0.05)


def _mcap_messages(rel: str) -> list[tuple[str, int, bytes]]:
    """(topic, log_time ns, payload) of every message of a committed MCAP, in file order."""
    from mcap.reader import make_reader

    with (SAMPLE_CAMPAIGN_DIR / rel).open("rb") as fh:
        return [
            (c.topic, m.log_time, m.data) for _, c, m in make_reader(fh).iter_messages(log_time_order=False)
        ]


@pytest.mark.parametrize("rel", MCAPS)
def test_blueos_mcap_holds_its_tlogs_frames_on_their_topics_and_again_on_the_firehose(rel: str) -> None:
    info = TRUTH["files"][rel]
    tlog = TRUTH["files"][info["same_survey_as"]]
    messages = _mcap_messages(rel)
    assert dict(Counter(topic for topic, _, _ in messages)) == info["messages_by_topic"]
    assert len(messages) == info["messages"]
    own = [(t, data) for topic, t, data in messages if topic != "mavlink/out"]
    assert [(t, data) for topic, t, data in messages if topic == "mavlink/out"] == own
    # The recorder saw every frame, those the tlog's bit flips spoiled too.
    by_type = Counter(topic.rsplit("/", 1)[1] for topic, _, _ in messages if topic != "mavlink/out")
    assert by_type == Counter(tlog["intact_frames"]) + Counter(f["type"] for f in tlog["bit_flipped_frames"])
    senders = {tuple(topic.split("/")[1:3]) for topic, _, _ in messages if topic != "mavlink/out"}
    assert senders == {(str(info["system_id"]), "1"), ("255", "190")}  # the vehicle and the ground station
    times = [t for t, _ in own]
    assert times == sorted(times)
    assert (times[0], times[-1]) == (tlog["first_time_us"] * 1000, tlog["last_time_us"] * 1000)
    assert (times[0], times[-1]) == (info["first_log_time_ns"], info["last_log_time_ns"])


@pytest.mark.parametrize("rel", MCAPS)
def test_blueos_mcap_chunks_are_zstd_compressed(rel: str) -> None:
    from mcap.reader import make_reader

    with (SAMPLE_CAMPAIGN_DIR / rel).open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.chunk_indexes
    assert {c.compression for c in summary.chunk_indexes} == {TRUTH["files"][rel]["compression"]} == {"zstd"}
    raw = sum(c.uncompressed_size for c in summary.chunk_indexes)
    assert raw > 4 * sum(c.compressed_size for c in summary.chunk_indexes)


@pytest.mark.parametrize("rel", MCAPS)
def test_blueos_mcap_payloads_are_mavlink2rest_json_with_the_tlogs_values(rel: str) -> None:
    info = TRUTH["files"][rel]
    sysid = info["system_id"]
    payloads: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    for topic, t, data in _mcap_messages(rel):
        if topic.startswith(f"mavlink/{sysid}/1/"):
            payloads.setdefault(topic.rsplit("/", 1)[1], []).append((t, json.loads(data)))
    _, heartbeat = payloads["HEARTBEAT"][0]
    assert set(heartbeat["header"]) == {"system_id", "component_id", "sequence"}
    assert (heartbeat["header"]["system_id"], heartbeat["header"]["component_id"]) == (sysid, 1)
    assert heartbeat["message"]["type"] == "HEARTBEAT"
    assert heartbeat["message"]["mavtype"] == {"type": "MAV_TYPE_SUBMARINE"}
    assert heartbeat["message"]["autopilot"] == {"type": "MAV_AUTOPILOT_ARDUPILOTMEGA"}

    # pymavlink's reading of the tlog is the oracle: same temperature, same float32 pressure.
    from_tlog = {
        round(m._timestamp * 1e6): (m.temperature, m.press_abs)
        for m in _messages(info["same_survey_as"], ["SCALED_PRESSURE2"])["SCALED_PRESSURE2"]
    }
    from_mcap = {
        t // 1000: (p["message"]["temperature"], p["message"]["press_abs"])
        for t, p in payloads["SCALED_PRESSURE2"]
    }
    spoiled = sum(
        f["type"] == "SCALED_PRESSURE2" for f in TRUTH["files"][info["same_survey_as"]]["bit_flipped_frames"]
    )
    assert len(from_mcap) == len(from_tlog) + spoiled and from_tlog.keys() <= from_mcap.keys()
    for t, (temperature, press_abs) in from_tlog.items():
        assert from_mcap[t][0] == temperature
        assert np.float32(from_mcap[t][1]) == np.float32(press_abs)
        # A float32 is written in its shortest form, as mavlink2rest does (1016.4, not 1016.4000244140625).
        assert repr(from_mcap[t][1]) == str(np.float32(press_abs))
