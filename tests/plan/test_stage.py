"""The plan stage end to end on a small synthetic campaign built in tmp_path, and `uwmarl plan`."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from common import sealed_manifest
from pymavlink import mavwp
from typer.testing import CliRunner

from uwmarl_cli import layout
from uwmarl_cli.cli import app
from uwmarl_cli.errors import OptionError
from uwmarl_cli.grid import GridOptions, grid_campaign
from uwmarl_cli.mission import read_mission
from uwmarl_cli.plan.options import PlanOptions
from uwmarl_cli.plan.stage import plan_campaign

LAT0, LON0 = 40.0, -74.0
#: These tests check the paper's method, which is not the default planner.
PAPER = ["--planner", "paper"]
M_PER_DEG_LAT = 111_000.0
M_PER_DEG_LON = 111_000.0 * np.cos(np.radians(LAT0))


def _campaign(tmp_path: Path) -> Path:
    """A 40 m x 40 m lawnmower survey; the water is noisiest in the north-east quarter."""
    rng = np.random.default_rng(7)
    east, north = np.meshgrid(np.arange(0.0, 40.0, 0.5), np.arange(0.25, 40.0, 2.0))
    east, north = east.ravel(), north.ravel()
    spread = np.where((east > 20) & (north > 20), 0.6, 0.05)
    vehicle = np.where(north < 20, "sys1@dive1.tlog", "sys2@dive2.tlog")
    samples = pd.DataFrame(
        {
            "time_ns": np.arange(east.size, dtype=np.int64) * 1_000_000_000,
            "vehicle": vehicle,
            "source_file": [v.split("@")[1] for v in vehicle],
            "lat_deg": LAT0 + north / M_PER_DEG_LAT,
            "lon_deg": LON0 + east / M_PER_DEG_LON,
            "depth_m": np.full(east.size, 1.0),
            "position_source": "global_position_int",
            "depth_source": "scaled_pressure2",
            "position_dt_ns": np.zeros(east.size, dtype=np.int64),
            "temperature_c": 28.5 + rng.normal(0.0, spread),
        }
    )
    campaign = tmp_path / "campaign"
    campaign.mkdir()
    samples.to_parquet(campaign / layout.SAMPLES)
    grid_campaign(campaign, GridOptions())
    return campaign


FLEET = """
[defaults]
cruise_speed_m_s = 0.5

[vehicles.sys1]
sysid = 1
start = "logs"
energy_pct = 90

[vehicles.sys2]
sysid = 2
start_lat_deg = 40.0004
start_lon_deg = -73.9996
energy_wh = 150
sampling_depth_m = 2.5
"""


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp_path = tmp_path_factory.mktemp("plan")
    campaign = _campaign(tmp_path)
    fleet = tmp_path / "fleet.toml"
    fleet.write_text(FLEET, encoding="utf-8")
    plan_campaign(campaign, fleet, PlanOptions(planner="paper", steps=500, seed=3))
    return campaign, fleet


def test_plan_writes_every_artifact(planned: tuple[Path, Path]) -> None:
    campaign, _ = planned
    names = sorted(p.name for p in (campaign / "plan").iterdir())
    assert names == sorted(
        [
            "assignment.json",
            "final_map.parquet",
            "final_map.png",
            "manifest.json",
            "plan.png",
            "rois.geojson",
            "sys1.plan",
            "sys1.waypoints",
            "sys2.plan",
            "sys2.waypoints",
        ]
    )


def test_the_noisy_quarter_is_the_region_and_both_vehicles_serve_it(planned: tuple[Path, Path]) -> None:
    campaign, _ = planned
    doc = json.loads((campaign / "plan" / "assignment.json").read_text())
    (roi,) = doc["rois"]
    # Only the north-east 2 x 2 block is significantly above the noise floor.
    assert sorted(map(tuple, roi["cells"])) == [(0, 2), (0, 3), (1, 2), (1, 3)]
    assert roi["slots"] == 2
    for mode in ("paper", "optimal"):
        decisions = doc["assignments"][mode]["decisions"]
        assert [(d["vehicle"], d["roi"], d["decision"]) for d in decisions] == [
            ("sys1", 1, "assigned"),
            ("sys2", 1, "assigned"),
        ]
    assert {p["vehicle"] for p in doc["pairs"]} == {"sys1", "sys2"}
    assert all(p["feasible"] for p in doc["pairs"])


def test_routes_cover_the_refined_region_once_within_energy(planned: tuple[Path, Path]) -> None:
    campaign, _ = planned
    doc = json.loads((campaign / "plan" / "assignment.json").read_text())
    routes = doc["routes"]
    sampled = [tuple(c) for r in routes for c in r["cells"]]
    # 4 cells split 2 x 2 = 16 sub-cells, each searched by exactly one vehicle.
    assert len(sampled) == len(set(sampled)) == 16
    assert len(doc["searched_cells"]) == 16
    usable = {v["id"]: v["usable_energy_wh"] for v in doc["vehicles"]}
    for route in routes:
        assert 0 < route["energy_wh"] <= usable[route["vehicle"]]


def test_missions_set_the_speed_hold_one_waypoint_per_route_cell_and_end_at_the_start(
    planned: tuple[Path, Path],
) -> None:
    campaign, _ = planned
    doc = json.loads((campaign / "plan" / "assignment.json").read_text())
    routes = {r["vehicle"]: r for r in doc["routes"]}
    for vid, depth in (("sys1", 1.0), ("sys2", 2.5)):
        plan = read_mission(campaign / "plan" / f"{vid}.plan")
        waypoints = read_mission(campaign / "plan" / f"{vid}.waypoints")
        # QGC WPL 110 has no cruise speed; everything else matches.
        assert (plan.home_lat_deg, plan.home_lon_deg, plan.items) == (
            waypoints.home_lat_deg,
            waypoints.home_lon_deg,
            waypoints.items,
        )
        assert plan.cruise_speed_m_s == 0.5
        speed, *cells, end = plan.items
        assert (speed.command, speed.frame, speed.param2) == (178, 2, 0.5)
        assert len(cells) == len(routes[vid]["cells"]) == routes[vid]["mission_items"] - 2
        assert {(i.command, i.frame, i.alt_m, i.param1) for i in cells} == {(16, 3, -depth, 6.0)}
        assert (end.command, end.alt_m, end.param1) == (16, 0.0, 0.0)
        assert (end.lat_deg, end.lon_deg) == pytest.approx((plan.home_lat_deg, plan.home_lon_deg), abs=1e-7)
        assert routes[vid]["mission_files"] == [f"{vid}.plan", f"{vid}.waypoints"]
        loader = mavwp.MAVWPLoader()
        assert loader.load(str(campaign / "plan" / f"{vid}.waypoints")) == len(plan.items) + 1


def test_rois_geojson_and_final_map(planned: tuple[Path, Path]) -> None:
    campaign, _ = planned
    rois = json.loads((campaign / "plan" / "rois.geojson").read_text())
    (feature,) = rois["features"]
    assert feature["geometry"]["type"] == "MultiPolygon"
    assert len(feature["geometry"]["coordinates"]) == 4
    assert feature["properties"]["vehicles"] == ["sys1", "sys2"]
    surface = pd.read_parquet(campaign / "plan" / "final_map.parquet")
    assert list(surface.columns) == ["x_m", "y_m", "lat_deg", "lon_deg", "temperature_c"]
    inside = surface["temperature_c"].dropna()
    assert len(inside) > 0.8 * len(surface)
    assert 27.0 < inside.mean() < 30.0


def test_same_inputs_give_the_same_bytes(planned: tuple[Path, Path], tmp_path: Path) -> None:
    campaign, fleet = planned
    before = {p.name: p.read_bytes() for p in (campaign / "plan").iterdir()}
    plan_campaign(campaign, fleet, PlanOptions(planner="paper", steps=500, seed=3))
    after = {p.name: p.read_bytes() for p in (campaign / "plan").iterdir()}
    assert before == after


def test_left_out_vehicle_gets_no_mission_and_a_reason(tmp_path: Path) -> None:
    campaign = _campaign(tmp_path)
    fleet = tmp_path / "fleet.toml"
    fleet.write_text(FLEET.replace("energy_wh = 150", "energy_wh = 50"), encoding="utf-8")
    result = plan_campaign(campaign, fleet, PlanOptions(planner="paper", steps=200, assign="optimal"))
    assert result.missions == ("sys1",)
    left = result.assignment.optimal.decisions[1]
    assert left.roi is None
    assert "no usable energy" in left.reason
    assert not (campaign / "plan" / "sys2.plan").exists()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"refine": 0}, "refine = 0: split each cell"),
        ({"seed": -3}, "seed = -3: seeds are non-negative integers"),
        ({"assign": "best"}, "assign = 'best'"),
        ({"roi": "hot"}, "roi = 'hot'"),
        ({"roi": "variance>1e999"}, "roi = 'variance>1e999': the value must be a finite number"),
        ({"psi": -1e308}, "psi = -1e[+]?308: need a finite number within ±1000"),
        ({"mu": float("nan")}, "mu = nan: need a finite number"),
        ({"roi_level": 1.0}, "roi_level = 1.0: need a false-discovery rate between 0 and 1"),
        ({"noise_std": 0.0}, "noise_std = 0.0: need a finite standard deviation > 0"),
        ({"steps": 10**9}, "steps = 1000000000: need 1 to 10,000,000 Phase-1 steps"),
    ],
)
def test_plan_options_are_checked_naming_the_field(options: dict[str, object], message: str) -> None:
    with pytest.raises(OptionError, match=f"^{message}") as refused:
        PlanOptions(**options)  # type: ignore[arg-type]
    assert refused.value.field == next(iter(options))


def test_cli_plan_summarises_and_reports_errors(planned: tuple[Path, Path], cli: CliRunner) -> None:
    campaign, fleet = planned
    result = cli.invoke(
        app, ["plan", str(campaign), *PAPER, "--fleet", str(fleet), "--steps", "300", "--assign", "optimal"]
    )
    assert result.exit_code == 0, result.output
    assert "1 region(s) of interest (significant), assignment optimal" in result.output
    assert "sys1: RoI 1" in result.output
    assert "sys1: sys1.plan, RoI 1, " in result.output
    bad = cli.invoke(app, ["plan", str(campaign), *PAPER, "--fleet", str(fleet), "--roi", "variance>=2"])
    assert bad.exit_code == 1
    assert "error: --roi 'variance>=2'" in bad.output
    for flag, value, shown in (("--psi", "-1e308", "--psi -1e+308: need a finite number"),
                               ("--roi-level", "0", "--roi-level 0.0: need a false-discovery rate")):  # fmt: skip
        bad = cli.invoke(app, ["plan", str(campaign), *PAPER, "--fleet", str(fleet), flag, value])
        assert bad.exit_code == 1 and f"error: {shown}" in bad.stderr
        assert len(bad.stderr.strip().splitlines()) == 1 and "Traceback" not in bad.output


def test_phase1_visits_come_from_the_train_stage_when_it_exists(tmp_path: Path) -> None:
    from uwmarl_cli.marl.options import TrainOptions
    from uwmarl_cli.marl.stage import train

    campaign = _campaign(tmp_path)
    fleet = tmp_path / "fleet.toml"
    fleet.write_text(FLEET, encoding="utf-8")
    trained = train(campaign, TrainOptions(agents=2, steps=300, seed=5))
    plan_campaign(campaign, fleet, PlanOptions(planner="paper", steps=200))
    doc = json.loads((campaign / "plan" / "assignment.json").read_text())
    assert doc["phase1_visits_from"] == "train/"
    (roi,) = doc["rois"]
    visits = trained.visits
    expected = sum(visits[r, c] for r, c in roi["cells"]) / visits.sum()
    assert roi["phase1_visit_share"] == pytest.approx(expected)
    assert "train/cells.parquet" in {i["path"] for i in doc["manifest"]["inputs"]}


def test_without_train_phase1_is_learned_here_and_gives_the_visit_share(planned: tuple[Path, Path]) -> None:
    campaign, _ = planned
    doc = json.loads((campaign / "plan" / "assignment.json").read_text())
    # (Other tests plan this campaign again with other steps and seeds.)
    assert re.fullmatch(
        r"learned here \(train/ is absent\): 2 agent\(s\), \d+ steps, seed \d+", doc["phase1_visits_from"]
    )
    ((roi,),) = [doc["rois"]]
    # Γ is the region's visits per cell relative to the grid's: its 4 of 16 cells against all 16.
    assert 0.0 < roi["phase1_visit_share"] < 1.0
    assert roi["Gamma"] == pytest.approx(roi["phase1_visit_share"] * 16 / 4)
    assert "train/cells.parquet" not in {i["path"] for i in doc["manifest"]["inputs"]}


def test_ideal_comms_plans_as_before_with_moving_and_sampling_time_only(planned: tuple[Path, Path]) -> None:
    from uwmarl_cli.plan.fleet import load_fleet

    campaign, _ = planned
    doc = json.loads((campaign / "plan" / "assignment.json").read_text())
    assert doc["comms"]["comms"] == "ideal" and doc["comms"]["teams"] == [
        {"roi": 1, "cells_between_surfacings": 1, "surfacings": 0, "collisions": 0}
    ]
    specs = {v.id: v for v in load_fleet(campaign.parent / "fleet.toml")}
    for route in doc["routes"]:
        clock, spec = route["mission_clock"], specs[route["vehicle"]]
        # The plan's old estimate: travel at cruise speed plus the hold per cell, to the millisecond.
        moving = route["travel_m"] / spec.cruise_speed_m_s
        assert clock["moving_s"] == pytest.approx(moving, abs=1e-3 * (route["waypoints"] + 1))
        assert clock["sampling_s"] == route["waypoints"] * spec.time_per_cell_s
        assert clock["surfacing_s"] == clock["channel_s"] == 0.0
        assert route["time_s"] == clock["total_s"] == pytest.approx(clock["moving_s"] + clock["sampling_s"])
        assert route["within_usable_energy"]


@pytest.mark.parametrize("comms", ["underwater", "surface"])
def test_comms_plan_times_surfacing_and_channel_and_the_parts_add_up(
    planned: tuple[Path, Path], tmp_path: Path, cli: CliRunner, comms: str
) -> None:
    import shutil

    source, fleet = planned
    campaign = Path(shutil.copytree(source, tmp_path / "campaign"))
    args = ["plan", str(campaign), *PAPER, "--fleet", str(fleet), "--steps", "500", "--seed", "3"]
    planned_ideal = cli.invoke(app, args)
    assert planned_ideal.exit_code == 0
    assert "surfacing and on the radio" not in planned_ideal.stdout  # ideal: none of it
    ideal = json.loads((campaign / "plan" / "assignment.json").read_text())
    ideal_plan = (campaign / "plan" / "sys1.plan").read_bytes()
    result = cli.invoke(app, [*args, "--comms", comms])
    assert result.exit_code == 0, result.output
    assert f"assignment paper, {comms} comms" in result.stdout
    assert "of them surfacing and on the radio), " in result.stdout
    doc = json.loads((campaign / "plan" / "assignment.json").read_text())
    assert doc["manifest"]["parameters"]["comms"] == comms
    (team,) = doc["comms"]["teams"]
    assert team["surfacings"] > 0 if comms == "underwater" else team["collisions"] >= 0
    for route, before in zip(doc["routes"], ideal["routes"], strict=True):
        clock = route["mission_clock"]
        parts = clock["moving_s"] + clock["sampling_s"] + clock["surfacing_s"] + clock["channel_s"]
        assert parts == pytest.approx(clock["total_s"], abs=1e-9) and route["time_s"] == clock["total_s"]
        assert clock["channel_s"] > 0
        assert (clock["surfacing_s"] > 0) == (comms == "underwater")
        assert route["energy_wh"] == pytest.approx(before["energy_wh"] * route["time_s"] / before["time_s"])
    if comms == "underwater":
        # Surfacing after every cell shares every update at once: learning and routes are ideal's, and
        # the missions are ideal's with a surfacing waypoint after each cell the clock surfaces at.
        assert [r["cells"] for r in doc["routes"]] == [r["cells"] for r in ideal["routes"]]
        mission = read_mission(campaign / "plan" / "sys1.plan")
        assert ideal_plan != (campaign / "plan" / "sys1.plan").read_bytes()
        up = [i for i in mission.items if i.command == 16 and i.alt_m == 0.0][:-1]
        assert len(up) == len(doc["routes"][0]["surfacings"]) == team["surfacings"] > 0
        assert all(r["time_s"] > b["time_s"] for r, b in zip(doc["routes"], ideal["routes"], strict=True))


def test_underwater_plan_cuts_the_routes_surfacing_puts_over_budget_to_a_part_of_ideals(
    planned: tuple[Path, Path], tmp_path: Path
) -> None:
    import shutil

    source, fleet = planned
    campaign = Path(shutil.copytree(source, tmp_path / "campaign"))
    plan_campaign(campaign, fleet, PlanOptions(planner="paper", steps=500, seed=3))
    ideal = json.loads((campaign / "plan" / "assignment.json").read_text())
    plan_campaign(campaign, fleet, PlanOptions(planner="paper", steps=500, seed=3, comms="underwater"))
    whole = json.loads((campaign / "plan" / "assignment.json").read_text())
    # Halfway between what each route takes in ideal and underwater: enough for ideal, too little
    # once every cell adds a surfacing.
    energy = {
        r["vehicle"]: round((r["energy_wh"] + w["energy_wh"]) / 2, 1)
        for r, w in zip(ideal["routes"], whole["routes"], strict=True)
    }
    tight = tmp_path / "tight.toml"
    tight.write_text(
        FLEET.replace("energy_pct = 90", f"energy_wh = {energy['sys1']}\nreserve_pct = 0")
        .replace("energy_wh = 150", f"energy_wh = {energy['sys2']}\nreserve_pct = 0")
        .replace("[defaults]", "[defaults]\ncapacity_wh = 1000"),
        encoding="utf-8",
    )
    plan_campaign(campaign, tight, PlanOptions(planner="paper", steps=500, seed=3))
    as_before = json.loads((campaign / "plan" / "assignment.json").read_text())
    assert [r["cells"] for r in as_before["routes"]] == [r["cells"] for r in ideal["routes"]]
    plan_campaign(campaign, tight, PlanOptions(planner="paper", steps=500, seed=3, comms="underwater"))
    doc = json.loads((campaign / "plan" / "assignment.json").read_text())
    for route, uncut in zip(doc["routes"], ideal["routes"], strict=True):
        assert route["within_usable_energy"] and route["energy_wh"] <= energy[route["vehicle"]]
        assert 0 < len(route["cells"]) < len(uncut["cells"])
        assert route["cells"] == uncut["cells"][: len(route["cells"])]
        assert (
            route["end"]
            == f"energy budget with surfacing and channel ({energy[route['vehicle']]:.1f} Wh usable)"
        )
    # The cells cut are no longer counted as searched.
    assert len(doc["searched_cells"]) == sum(len(r["cells"]) for r in doc["routes"])
    assert len(doc["searched_cells"]) < len(ideal["searched_cells"])


def test_plan_refuses_an_unknown_comms_mode(planned: tuple[Path, Path], cli: CliRunner) -> None:
    campaign, fleet = planned
    bad = cli.invoke(app, ["plan", str(campaign), *PAPER, "--fleet", str(fleet), "--comms", "acoustic"])
    assert bad.exit_code == 1
    assert "error: --comms 'acoustic': expected one of ideal, surface, underwater" in bad.stderr


def test_the_bundled_example_fleet_is_valid() -> None:
    from uwmarl_cli.plan.fleet import load_fleet

    one, two = load_fleet(layout.DATASETS_DIR / "fleet.toml")
    assert (one.id, one.sysid, one.start_from_logs, one.energy_from_logs) == ("sys1", 1, True, True)
    assert (two.id, two.sysid, two.energy_from_logs) == ("sys2", 2, False)


def test_plan_records_its_expected_manifest_relearns_past_a_stale_train_and_refuses_a_stale_grid(
    tmp_path: Path, cli: CliRunner
) -> None:
    from uwmarl_cli.marl.options import TrainOptions
    from uwmarl_cli.marl.stage import train
    from uwmarl_cli.plan.stage import expected_manifest

    campaign = _campaign(tmp_path)
    fleet = tmp_path / "fleet.toml"
    fleet.write_text(FLEET, encoding="utf-8")
    options = PlanOptions(planner="paper", steps=200)
    for _ in ("without train/", "with train/"):
        plan_campaign(campaign, fleet, options)
        recorded = sealed_manifest(campaign / "plan")
        assert recorded == expected_manifest(campaign, fleet, options).as_read()
        train(campaign, TrainOptions(agents=2, steps=200, seed=5))
    assert "train/cells.parquet" in {i.path for i in recorded.inputs}

    # The grid is made again with other options: train/ learned on a grid that is gone, so the plan
    # learns Phase 1 itself and says why.
    assert cli.invoke(app, ["grid", str(campaign), "--min-samples", "6"]).exit_code == 0
    relearned = cli.invoke(app, ["plan", str(campaign), *PAPER, "--fleet", str(fleet), "--steps", "200"])
    assert relearned.exit_code == 0, relearned.output
    assert "Phase 1 from learned here (train/ was made from another grid)" in relearned.stdout
    recorded = sealed_manifest(campaign / "plan")
    assert "train/cells.parquet" not in {i.path for i in recorded.inputs}
    assert recorded == expected_manifest(campaign, fleet, options).as_read()

    samples = pd.read_parquet(campaign / layout.SAMPLES)
    samples["temperature_c"] += 0.5
    samples.to_parquet(campaign / layout.SAMPLES)
    stale = cli.invoke(app, ["plan", str(campaign), *PAPER, "--fleet", str(fleet), "--steps", "200"])
    assert stale.exit_code == 1
    assert (
        f"error: grid/ was made from another samples.parquet; rerun `uwmarl grid {campaign}`" in stale.stderr
    )
