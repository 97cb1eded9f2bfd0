"""`plan --planner`: the survey planners over the whole grid, written as missions the paper's way."""

from __future__ import annotations

import dataclasses
import math
import shutil
from pathlib import Path

import pytest
from common import plan_vehicle, survey_campaign, survey_fleet
from mission.vehicle_peer import VehiclePeer
from typer.testing import CliRunner

from uwmarl_cli import manifest
from uwmarl_cli.cli import app
from uwmarl_cli.errors import ConfigError
from uwmarl_cli.grid import load_grid
from uwmarl_cli.mavlink.upload import upload_file
from uwmarl_cli.mission import read_mission, validate_ardusub
from uwmarl_cli.plan.artifact import AssignmentFile
from uwmarl_cli.plan.options import PLANNER_NAMES, PlanOptions
from uwmarl_cli.plan.stage import plan_campaign
from uwmarl_cli.plan.survey import budget_s
from uwmarl_cli.planners import PLANNERS

SURVEY = [name for name in PLANNER_NAMES if name != "paper"]
#: sys1 has 5 min of mission time; sys2 an hour, but its 200 Wh at 1000 W last 12 min: budgets that differ.
SYS2 = "sampling_depth_m = 2.0\nmission_time_s = 3600\npower_w = 1000"
BUDGETS = {"sys1": 300.0, "sys2": 720.0}
POWER_W = {"sys1": 100.0, "sys2": 1000.0}


@pytest.fixture(scope="module")
def planned(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple[Path, AssignmentFile]]:
    """The same campaign and fleet planned by each survey planner, in a folder of its own."""
    folder = tmp_path_factory.mktemp("survey")
    campaign = survey_campaign(folder, [(0, 0), (0, 3), (3, 1)])
    fleet = survey_fleet(folder, "mission_time_s = 300", sys2=SYS2)
    out = {}
    for name in SURVEY:
        copy = folder / name
        shutil.copytree(campaign, copy)
        plan_campaign(copy, fleet, PlanOptions(planner=name, seed=5))
        out[name] = copy, AssignmentFile.read(copy / "plan" / "assignment.json")
    return out


def _item_time_s(campaign: Path, path: Path, speed_m_s: float) -> float:
    """What a mission file's items take: every leg from home through the waypoints at cruise speed, every hold."""
    spec = load_grid(campaign).spec
    mission = read_mission(path)
    x, y = spec.to_xy(mission.home_lat_deg, mission.home_lon_deg)
    here = (float(x), float(y), 0.0)
    total = 0.0
    for item in mission.items:
        if item.command != 16:
            continue
        x, y = spec.to_xy(item.lat_deg, item.lon_deg)
        there = (float(x), float(y), item.alt_m)
        total += math.dist(here, there) / speed_m_s + item.param1
        here = there
    return total


def test_the_planner_names_are_the_paper_and_the_planner_library() -> None:
    assert set(SURVEY) == set(PLANNERS)


@pytest.mark.parametrize("name", SURVEY)
def test_each_vehicle_flies_one_checked_mission_over_the_grid_within_its_budget(
    planned: dict[str, tuple[Path, AssignmentFile]], name: str
) -> None:
    campaign, doc = planned[name]
    assert doc.planner == name and doc.rois == () and doc.pairs == ()
    assert manifest.read(campaign / "plan").parameters["planner"] == name
    assert {v.id: v.mission_time_s for v in doc.vehicles} == {"sys1": 300.0, "sys2": 3600.0}
    assert {r.vehicle for r in doc.routes} == {"sys1", "sys2"}
    for route in doc.routes:
        mission = read_mission(campaign / "plan" / f"{route.vehicle}.plan")
        validate_ardusub(mission, max_items=700, max_depth_m=100.0)
        speed, *body, end = mission.items
        assert (speed.command, speed.param2) == (178, 0.5)
        assert len(body) == route.waypoints > 3
        depth = 1.0 if route.vehicle == "sys1" else 2.0
        assert all(i.command == 16 and i.alt_m == -depth for i in body)
        assert (end.command, end.alt_m) == (16, 0.0)
        assert (end.lat_deg, end.lon_deg) == pytest.approx(
            (mission.home_lat_deg, mission.home_lon_deg), abs=1e-7
        )
        # The file's items (positions stored to 1e-7°), the way home too, take what the clock says; the
        # fleet shares the shortest budget.
        path = campaign / "plan" / f"{route.vehicle}.plan"
        assert _item_time_s(campaign, path, 0.5) == pytest.approx(route.time_s, rel=1e-3)
        assert 0.8 * BUDGETS["sys1"] < route.time_s <= BUDGETS[route.vehicle]
        assert route.energy_wh == pytest.approx(POWER_W[route.vehicle] * route.time_s / 3600)
        assert route.within_usable_energy


@pytest.mark.parametrize("name", SURVEY)
def test_a_survey_mission_reads_back_from_the_vehicle_equal_to_the_file(
    planned: dict[str, tuple[Path, AssignmentFile]], name: str
) -> None:
    campaign, _ = planned[name]
    path = campaign / "plan" / "sys1.plan"
    mission = read_mission(path)
    with VehiclePeer() as peer:
        upload_file(path, peer.gcs_connect, timeout_s=0.15, retries=8)
    assert len(peer.stored) == len(mission.items) + 1
    for seq, item in enumerate(mission.items, start=1):
        got = peer.stored[seq]
        assert (got.command, got.frame) == (item.command, item.frame)
        assert (got.x, got.y) == (round(item.lat_deg * 1e7), round(item.lon_deg * 1e7))
        assert got.z == pytest.approx(item.alt_m, abs=1e-6)
        assert (got.param1, got.param2) == pytest.approx(item.params[:2], abs=1e-6)


@pytest.mark.parametrize("name", SURVEY)
def test_the_same_seed_writes_the_same_missions(
    planned: dict[str, tuple[Path, AssignmentFile]], name: str, tmp_path: Path
) -> None:
    campaign, _ = planned[name]
    again = tmp_path / "again"
    shutil.copytree(campaign, again)
    fleet = campaign.parent / "fleet.toml"
    plan_campaign(again, fleet, PlanOptions(planner=name, seed=5))
    for suffix in ("sys1.plan", "sys1.waypoints", "sys2.plan", "sys2.waypoints", "assignment.json"):
        assert (again / "plan" / suffix).read_bytes() == (campaign / "plan" / suffix).read_bytes()
    if name == "random":
        plan_campaign(again, fleet, PlanOptions(planner=name, seed=6))
        assert (again / "plan" / "sys1.plan").read_bytes() != (campaign / "plan" / "sys1.plan").read_bytes()


def test_the_shortest_budget_is_the_usable_energy_or_the_mission_time() -> None:
    v = plan_vehicle(
        "a", energy_wh=60.0, reserve_pct=20.0, cruise_speed_m_s=0.5, power_w=100.0, mission_time_s=3600.0
    )
    assert budget_s(v) == pytest.approx(40.0 * 36.0)
    assert budget_s(dataclasses.replace(v, mission_time_s=600.0)) == 600.0


def test_a_budget_short_of_the_way_there_and_back_is_refused_naming_the_vehicle(tmp_path: Path) -> None:
    campaign = survey_campaign(tmp_path, [(0, 0)])
    with pytest.raises(
        ConfigError,
        match=r"^vehicle sys2: its budget of 0\.5 min does not cover the way to the region and back$",
    ):
        plan_campaign(
            campaign, survey_fleet(tmp_path, "mission_time_s = 30"), PlanOptions(planner="lawnmower")
        )


def test_an_unknown_planner_is_a_one_line_error(tmp_path: Path, cli: CliRunner) -> None:
    with pytest.raises(ConfigError, match=r"^planner = 'nope': expected one of paper, informative"):
        PlanOptions(planner="nope")  # type: ignore[arg-type]
    result = cli.invoke(app, ["plan", str(tmp_path), "--fleet", "f.toml", "--planner", "nope"])
    assert result.exit_code == 1
    assert result.output.strip().splitlines() == [
        "error: --planner 'nope': expected one of paper, informative, greedy, lawnmower, random"
    ]


def test_a_route_longer_than_the_vehicle_stores_ends_at_its_last_storable_waypoint(tmp_path: Path) -> None:
    campaign = survey_campaign(tmp_path, [(0, 0)])
    fleet = survey_fleet(tmp_path, "mission_time_s = 600\nmax_mission_items = 12")
    plan_campaign(campaign, fleet, PlanOptions(planner="lawnmower"))
    doc = AssignmentFile.read(campaign / "plan" / "assignment.json")
    for route in doc.routes:
        mission = read_mission(campaign / "plan" / f"{route.vehicle}.plan")
        validate_ardusub(mission, max_items=12)
        assert len(mission.items) + 1 == 12 and route.waypoints == 9
        assert route.end.endswith("cut to the 12 mission items it stores") and route.time_s < 600


def test_plan_help_names_the_default_planner(cli: CliRunner) -> None:
    from uwmarl_cli.plan.options import DEFAULT_PLANNER

    shown = " ".join(cli.invoke(app, ["plan", "--help"]).output.split())
    assert f"{DEFAULT_PLANNER} (the evaluation's best" in shown
    assert f"[default: {DEFAULT_PLANNER}]" in shown


def test_a_refinement_the_positions_do_not_support_stops_only_the_paper(tmp_path: Path) -> None:
    campaign = survey_campaign(tmp_path, [(0, 0)])
    fleet = survey_fleet(tmp_path, "mission_time_s = 300\nposition_accuracy_m = 3.0")
    with pytest.raises(
        ConfigError, match=r"^refine = 2: sub-cells of .* are finer than the positions support: vehicle sys1"
    ):
        plan_campaign(campaign, fleet, PlanOptions(planner="paper", steps=100))
    plan_campaign(campaign, fleet, PlanOptions(planner="greedy"))
    assert AssignmentFile.read(campaign / "plan" / "assignment.json").planner == "greedy"
