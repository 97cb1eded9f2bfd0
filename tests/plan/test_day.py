"""The whole fleet's day, missions that do what the mission clock counts, and the bundled Raritan site."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest
from common import survey_campaign, survey_fleet
from matplotlib.figure import Figure
from matplotlib.text import Annotation
from mission.vehicle_peer import VehiclePeer
from typer.testing import CliRunner

from uwmarl_cli import layout
from uwmarl_cli.cli import app
from uwmarl_cli.errors import ArtifactError
from uwmarl_cli.mavlink.upload import upload_file
from uwmarl_cli.mission import read_mission
from uwmarl_cli.plan.artifact import AssignmentFile
from uwmarl_cli.plan.options import PlanOptions
from uwmarl_cli.plan.route import Route
from uwmarl_cli.plan.stage import plan_campaign

#: These tests check the paper's method, which is not the default planner.
PAPER = ["--planner", "paper"]


THREE = [(0, 0), (0, 3), (3, 1)]


def test_with_two_vehicles_and_three_regions_a_vehicle_with_budget_left_takes_the_third(
    tmp_path: Path,
) -> None:
    campaign = survey_campaign(tmp_path, THREE)
    result = plan_campaign(campaign, survey_fleet(tmp_path), PlanOptions(planner="paper", steps=300))
    doc = AssignmentFile.read(campaign / "plan" / "assignment.json")
    assert sorted(c for r in doc.rois for c in r.cells) == sorted(THREE)
    assert doc.unassigned == () and result.unassigned == ()
    assert all(r.vehicles and r.unassigned_reason is None for r in doc.rois)
    # One vehicle per region first (2 vehicles, 3 regions); the third is a second mission of one of them.
    assert sorted((r.vehicle, r.sortie) for r in doc.routes)[-1][1] == 2
    second = next(r for r in doc.routes if r.sortie == 2)
    assert second.mission_files == (f"{second.vehicle}-2.plan", f"{second.vehicle}-2.waypoints")
    assert (campaign / "plan" / f"{second.vehicle}-2.plan").is_file()
    # Its two missions together stay within its energy.
    spent = sum(r.energy_wh for r in doc.routes if r.vehicle == second.vehicle)
    assert spent <= next(v.usable_energy_wh for v in doc.vehicles if v.id == second.vehicle)


def test_a_region_no_vehicle_can_afford_is_listed_with_the_reason(tmp_path: Path) -> None:
    campaign = survey_campaign(tmp_path, THREE)
    # Enough for one region each, not for a second: the lowest-priority region is left out.
    plan_campaign(campaign, survey_fleet(tmp_path, energy_wh=6), PlanOptions(planner="paper", steps=300))
    doc = AssignmentFile.read(campaign / "plan" / "assignment.json")
    (left,) = doc.unassigned
    assert left.roi == doc.rois[-1].id
    assert left.reason.startswith("no energy: ") and "Wh for the whole region" in left.reason
    assert doc.rois[-1].unassigned_reason == left.reason and doc.rois[-1].vehicles == ()
    assert {r.sortie for r in doc.routes} == {1}


def test_a_mission_time_budget_is_kept_and_named(tmp_path: Path) -> None:
    campaign = survey_campaign(tmp_path, [(0, 0), (0, 1), (1, 0), (1, 1)])
    plan_campaign(
        campaign, survey_fleet(tmp_path, "mission_time_s = 150"), PlanOptions(planner="paper", steps=300)
    )
    doc = AssignmentFile.read(campaign / "plan" / "assignment.json")
    assert all(0 < r.time_s <= 150 for r in doc.routes)
    assert all(v.mission_time_s == 150 for v in doc.vehicles)
    assert any(r.end.startswith("energy or time budget") for r in doc.routes)


@pytest.fixture(scope="module")
def underwater(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, AssignmentFile]:
    """One rough 2 x 2 block both vehicles share, planned with underwater comms (surfacing after every cell)."""
    folder = tmp_path_factory.mktemp("underwater")
    campaign = survey_campaign(folder, [(0, 2), (0, 3), (1, 2), (1, 3)])
    plan_campaign(campaign, survey_fleet(folder, sys2='role = "surface"\nposition_accuracy_m = 1.0'),
                  PlanOptions(planner="paper", steps=300, comms="underwater"))  # fmt: skip
    return campaign, AssignmentFile.read(campaign / "plan" / "assignment.json")


def test_every_mission_holds_what_the_clock_timed_each_surfacing_and_the_end(
    underwater: tuple[Path, AssignmentFile],
) -> None:
    campaign, doc = underwater
    (team,) = doc.comms.teams
    assert team.surfacings > 0 and {r.roi for r in doc.routes} == {team.roi}
    depth = {v.id: v.sampling_depth_m for v in doc.vehicles}
    for route in doc.routes:
        mission = read_mission(campaign / "plan" / f"{route.vehicle}.plan")
        speed, *body, end = mission.items
        assert (speed.command, speed.param2) == (178, 0.5)
        # Each cell's waypoint holding the time per cell, and after each cell the clock surfaces at a
        # waypoint at depth 0 holding the time the clock spends up there.
        up = {s.after_cell: s.surface_s for s in route.surfacings}
        expected: list[tuple[int, float, float]] = []
        for t in range(len(route.cells)):
            expected.append((16, -depth[route.vehicle], 6.0))
            if t in up:
                expected.append((16, 0.0, float(round(up[t]))))
        assert [(i.command, i.alt_m, i.param1) for i in body] == expected
        assert len(mission.items) == route.mission_items == len(route.cells) + len(up) + 2
        clock = route.mission_clock
        assert clock["surfacing_s"] == pytest.approx(len(route.surfacings) * doc.comms.surfacing_s)
        assert sum(up.values()) == pytest.approx(clock["channel_s"], abs=1e-9)
        assert (end.command, end.alt_m, end.param1) == (16, 0.0, 0.0)
        assert (end.lat_deg, end.lon_deg) == pytest.approx(
            (mission.home_lat_deg, mission.home_lon_deg), abs=1e-7
        )


def test_a_surface_vehicle_stays_at_depth_zero(underwater: tuple[Path, AssignmentFile]) -> None:
    campaign, doc = underwater
    assert {v.id: v.role for v in doc.vehicles} == {"sys1": "submerged", "sys2": "surface"}
    mission = read_mission(campaign / "plan" / "sys2.plan")
    assert {i.alt_m for i in mission.items if i.command == 16} == {0.0}
    assert -1.0 in {i.alt_m for i in read_mission(campaign / "plan" / "sys1.plan").items}


def test_each_written_mission_reads_back_from_the_vehicle_equal_to_the_file(
    underwater: tuple[Path, AssignmentFile],
) -> None:
    campaign, doc = underwater
    for route in doc.routes:
        for name in route.mission_files:
            path = campaign / "plan" / name
            mission = read_mission(path)
            with VehiclePeer() as peer:
                report = upload_file(path, peer.gcs_connect, timeout_s=0.15, retries=8)
            assert report.items == len(mission.items) + 1
            assert len(peer.stored) == len(mission.items) + 1
            for seq, item in enumerate(mission.items, start=1):
                got = peer.stored[seq]
                assert (got.command, got.frame) == (item.command, item.frame)
                assert (got.x, got.y) == (round(item.lat_deg * 1e7), round(item.lon_deg * 1e7))
                assert got.z == pytest.approx(item.alt_m, abs=1e-6)
                assert (got.param1, got.param2, got.param3, got.param4) == pytest.approx(
                    item.params[:4], abs=1e-6
                )


def test_the_assignment_file_reads_back_as_the_records_written(
    underwater: tuple[Path, AssignmentFile],
) -> None:
    campaign, doc = underwater
    text = (campaign / "plan" / "assignment.json").read_text()
    assert AssignmentFile.from_json(json.loads(text), "assignment.json") == doc
    assert json.loads(text) == json.loads(json.dumps(doc.to_json()))


def test_the_bundled_raritan_site_sends_a_vehicle_to_each_shaded_patch_and_none_to_the_noise(
    tmp_path: Path, cli: CliRunner
) -> None:
    campaign = tmp_path / "raritan"
    site = layout.DATASETS_DIR / "sample-campaign" / "raritan"
    assert cli.invoke(app, ["ingest", str(site), "-o", str(campaign)]).exit_code == 0
    assert cli.invoke(app, ["grid", str(campaign)]).exit_code == 0
    planned = cli.invoke(
        app, ["plan", str(campaign), *PAPER, "--fleet", str(layout.DATASETS_DIR / "fleet.toml")]
    )
    assert planned.exit_code == 0, planned.output
    doc = AssignmentFile.read(campaign / "plan" / "assignment.json")
    served = {c for r in doc.rois if r.vehicles for c in r.cells}
    assert {(0, 3), (2, 0)} <= served
    assert not {(2, 3), (3, 3)} & {c for r in doc.rois for c in r.cells}
    tests = {(t.row, t.col): t for t in doc.cell_tests or ()}
    assert tests[(0, 3)].significant and tests[(2, 0)].significant
    assert not tests[(2, 3)].significant and not tests[(3, 3)].significant
    assert doc.unassigned == ()


def test_a_damaged_assignment_file_is_refused_naming_the_key(underwater: tuple[Path, AssignmentFile]) -> None:
    campaign, _ = underwater
    good = json.loads((campaign / "plan" / "assignment.json").read_text())
    bad = json.loads(json.dumps(good))
    bad["routes"][0]["waypoints"] = "many"
    with pytest.raises(
        ArtifactError, match=r'routes\[0\]\.waypoints is "many"; expected a whole number; rerun `uwmarl plan`'
    ):
        AssignmentFile.from_json(bad, "assignment.json")
    del good["criterion"]["level"]
    with pytest.raises(ArtifactError, match=r"criterion\.level is missing; expected a number or null"):
        AssignmentFile.from_json(good, "assignment.json")


def _on_the_page(fig: Figure) -> bool:
    """Whether everything `fig` draws (texts, legends, colour bars) lies within its page, a pixel of slack."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    drawn = fig.get_tightbbox(canvas.get_renderer())  # inches
    width, height = fig.get_size_inches()
    slack = 1.0 / fig.dpi
    return bool(
        drawn.x0 >= -slack and drawn.y0 >= -slack and drawn.x1 <= width + slack and drawn.y1 <= height + slack
    )


def test_the_plan_figures_keep_every_label_and_legend_on_the_page(tmp_path: Path) -> None:
    from uwmarl_cli.plan.figures import final_map, final_map_figure, plan_figure
    from uwmarl_cli.plan.stage import compute

    campaign = survey_campaign(tmp_path, THREE)
    result = compute(campaign, survey_fleet(tmp_path, energy_wh=6), PlanOptions(planner="paper", steps=300))
    assert result.unassigned
    fig = plan_figure(result.maps, result.reward, "expanded", result.rois, result.routes, result.vehicles,
                      dict(result.unassigned))  # fmt: skip
    from matplotlib.text import Text

    texts = [t.get_text() for t in fig.findobj(Text)]
    # Waypoints numbered in order, the unserved region marked and explained, lat/lon on the far axes.
    assert {"1", "2", "3", "4"} <= set(texts) and "RoI 3 (no vehicle)" in texts
    assert any(t.startswith("RoI 3 has no vehicle: no energy") for t in texts)
    assert any("longitude" in t for t in texts) and any("latitude" in t for t in texts)
    assert _on_the_page(fig)
    # A leg flown again keeps the one arrow it has: a route flown twice over draws its legs' arrows
    # once, plus the leg from its last cell back to its first.
    route = next(r for r in result.routes if len(r.cells) > 1)
    twice = replace(route, cells=route.cells * 2, x_m=route.x_m * 2, y_m=route.y_m * 2)

    def arrows(routes: list[Route]) -> int:
        fig = plan_figure(result.maps, result.reward, "expanded", result.rois, routes, result.vehicles, {})
        return sum(isinstance(a, Annotation) and a.arrow_patch is not None for a in fig.axes[0].texts)

    assert arrows([twice]) == arrows([route]) + 1
    surface = final_map_figure(final_map(result.samples, result.maps), result.maps, result.samples)
    assert _on_the_page(surface)
    labels = [line.get_label() for line in surface.axes[0].get_lines()]
    assert labels == ["track of sys1", "track of sys2"]
