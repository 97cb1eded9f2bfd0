"""Scenario files: the bundled ones load; every mistake is one line naming the file and the key."""

from __future__ import annotations

from pathlib import Path

import pytest
from common import assert_refuses_field
from typer.testing import CliRunner

from uwmarl_cli.cli import app
from uwmarl_cli.errors import ConfigError, InputError
from uwmarl_cli.evaluate import BUNDLED, EvaluateOptions, load_scenario
from uwmarl_cli.evaluate.world import draw_world

from .tiny import TINY, tiny_scenario


@pytest.mark.parametrize("name", BUNDLED)
def test_bundled_scenarios_load_with_their_fleet(name: str) -> None:
    scenario = load_scenario(name)
    assert scenario.name == name
    assert scenario.source == f"bundled:{name}"
    assert len(scenario.vehicles) == 2
    assert {v.gps for v in scenario.vehicles} == {True, False}


def test_patches_are_drawn_off_grid_inside_the_region() -> None:
    scenario = load_scenario("paper-8m")
    centres = [(p.x_m, p.y_m) for seed in range(20) for p in draw_world(scenario, seed).patches]
    cell = scenario.width_m / scenario.cols
    # Offsets from the nearest cell centre are spread over the cell, not pinned to its centre.
    offsets = [abs(((x + scenario.width_m / 2) % cell) - cell / 2) for x, _ in centres]
    assert max(offsets) > 0.3 * cell
    assert min(offsets) < 0.2 * cell
    for seed in range(20):
        for p in draw_world(scenario, seed).patches:
            assert abs(p.x_m) + p.radius_m <= scenario.width_m / 2 + 1e-9
            assert abs(p.y_m) + p.radius_m <= scenario.height_m / 2 + 1e-9


def test_same_seed_same_world_other_seed_other_world() -> None:
    scenario = load_scenario("lake-500m")
    assert draw_world(scenario, 3) == draw_world(scenario, 3)
    assert draw_world(scenario, 3) != draw_world(scenario, 4)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("width_m = 6.0", "width_m = -6.0", "[region] key 'width_m' must be > 0, got -6.0"),
        ("width_m = 6.0", 'width_m = "six"', "[region] key 'width_m' must be a number, got 'six'"),
        ("base_c = 25.0", "base_c = 25.0\ntemperature = 3", "[water] key 'temperature': unknown key"),
        ("count = [1, 2]", "count = [2, 1]", "[patches] key 'count' must be [low, high]"),
        ("radius_m = [0.7, 1.1]", "radius_m = [0.7, 2.5]", "[patches] key 'radius_m' must be > 0 and less than half"),
        ('position = "dvl"', 'position = "usbl"', "[[vehicles]] #2 key 'position' must be one of gps, dvl"),
        ("sysid = 2", "sysid = 1", "[[vehicles]] #2 key 'sysid' = 1 is used twice"),
        ("rows = 2", "rows = 0", "[region] key 'rows' must be an integer 1-64, got 0"),
        ("sensor_rate_hz = 4.0", "sensor_rate_hz = 0", "[survey] key 'sensor_rate_hz' must be > 0"),
    ],
)
def test_scenario_mistakes_name_the_file_and_the_key(tmp_path: Path, old: str, new: str, message: str) -> None:
    path = tiny_scenario(tmp_path, TINY.replace(old, new, 1))
    with pytest.raises(ConfigError) as caught:
        load_scenario(str(path))
    assert str(caught.value).startswith(f"{path}: ")
    assert message in str(caught.value)


def test_a_missing_region_or_fleet_is_named(tmp_path: Path) -> None:
    no_region = tiny_scenario(tmp_path, 'title = "x"\n[[vehicles]]\nid = "a"\nsysid = 1\n', "a")
    with pytest.raises(ConfigError, match=r"a\.toml: key 'region' is missing"):
        load_scenario(str(no_region))
    no_fleet = tiny_scenario(tmp_path, TINY.split("[[vehicles]]")[0], "b")
    with pytest.raises(ConfigError, match=r"b\.toml: key 'vehicles' is missing"):
        load_scenario(str(no_fleet))


def test_unknown_names_and_bad_toml_are_input_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"no such scenario; give a scenario\.toml or one of paper-8m"):
        load_scenario("pond-3m")
    broken = tiny_scenario(tmp_path, "[region\n", "broken")
    with pytest.raises(InputError, match=r"broken\.toml: not valid TOML"):
        load_scenario(str(broken))


def test_cli_reports_a_scenario_mistake_on_one_line(tmp_path: Path, cli: CliRunner) -> None:
    path = tiny_scenario(tmp_path, TINY.replace("hold_s = 3.0", "hold_s = -1", 1))
    result = cli.invoke(app, ["evaluate", str(path), "-o", str(tmp_path / "out")])
    assert result.exit_code == 1
    assert result.stderr == f"error: {path}: [[vehicles]] #1 key 'hold_s' must be >= 0, got -1\n"
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--methods", "random"], "--methods random: lawnmower is the reference; keep it"),
        (["--methods", "lawnmower,dijkstra"], "--methods lawnmower,dijkstra: choose from lawnmower, random"),
        (["--budgets", "1,0"], "--budgets 1,0: give factors in (0, 16]"),
        (["--budgets", "1,x"], "--budgets '1,x': expected comma-separated numbers"),
        (["--seeds", "0"], "--seeds 0: at least 1"),
    ],
)
def test_cli_option_mistakes_are_one_line(tmp_path: Path, cli: CliRunner, args: list[str], message: str) -> None:
    result = cli.invoke(app, ["evaluate", "paper-8m", "-o", str(tmp_path), *args])
    assert result.exit_code == 1
    assert result.stderr.startswith(f"error: {message}")
    assert result.stderr.count("\n") == 1


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"methods": ("random",)}, "methods = random: lawnmower is the reference; keep it"),
        (
            {"methods": ("lawnmower", "dijkstra")},
            "methods = lawnmower,dijkstra: choose from lawnmower, random",
        ),
        ({"budgets": (1.0, 0.0)}, "budgets = 1,0: give factors in (0, 16]"),
        ({"budgets": (0.5, 0.5)}, "budgets = 0.5,0.5: a budget is named twice"),
        ({"seeds": 0}, "seeds = 0: at least 1"),
        ({"seed": -1}, "seed = -1: seeds are non-negative integers"),
    ],
)
def test_option_mistakes_name_the_field_a_library_caller_gave(
    options: dict[str, object], message: str
) -> None:
    assert_refuses_field(EvaluateOptions, options, message)
