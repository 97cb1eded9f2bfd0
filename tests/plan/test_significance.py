"""The `significant` region criterion on the simulator's water, whose variability is known everywhere."""

from __future__ import annotations

import numpy as np
import pytest

from uwmarl_cli.errors import NoDataError
from uwmarl_cli.plan.options import parse_criterion
from uwmarl_cli.plan.roi import CellTests, criterion_mask, local_variance, significant_cells
from uwmarl_cli.synth import Patch, TemperatureField

#: The bundled Raritan site's water: a gentle gradient and two shaded patches, at (0, 3) and (2, 0).
PATCHES = (Patch(0, 3, 0.15, 0.3, 1.0, 0.05), Patch(2, 0, 0.12, 0.25, 0.8, 0.04))


def _field(patches: tuple[Patch, ...]) -> TemperatureField:
    return TemperatureField(28.95, 0.045, -0.035, patches)


def _survey(field: TemperatureField, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Two vehicles' lawnmowers (east-west and north-south lanes 2/3 m apart), one reading every 0.1 m.

    The second vehicle reads 0.02 °C warm, as two sensors do; readings are in 0.01 °C steps.
    """
    rng = np.random.default_rng(seed)
    half = field.region_size_m / 2
    lanes = -half + 2 / 3 * (np.arange(12) + 0.5)
    along = np.arange(-half + 0.05, half - 0.05, 0.1)
    a, c = (m.ravel() for m in np.meshgrid(along, lanes))
    east = np.concatenate([a, c])
    north = np.concatenate([c, a])
    group = np.repeat([0, 1], a.size)
    readings = field.measure_c(east, north, rng) + 0.02 * group
    return east, north, np.round(readings, 2), group


def _tests(field: TemperatureField, seed: int, noise_std: float | None = None) -> CellTests:
    east, north, values, group = _survey(field, seed)
    row, col = field.cell_of(east, north)
    n = field.cells_per_side
    flat = np.where(row >= 0, row * n + col, -1)
    variance, dof = local_variance(flat, group, east, north, values, n * n)
    return significant_cells(
        variance.reshape(n, n), dof.reshape(n, n), np.ones((n, n), bool), 0.05, noise_std
    )


def test_flat_water_gives_no_region_where_a_percentile_rule_always_finds_one() -> None:
    flagged = [int(_tests(_field(()), seed).significant.sum()) for seed in range(10)]
    # At a 5 % false-discovery rate flat water should almost never give a region; p75 always gives 4 cells.
    assert sum(f > 0 for f in flagged) <= 1
    tests = _tests(_field(()), 0)
    p75, _ = criterion_mask(parse_criterion("variance>p75"), tests.variance, tests.variance, tests.dof > 0)
    assert p75.sum() == 4


@pytest.mark.parametrize("seed", range(4))
def test_both_patches_are_detected_and_no_cell_at_the_floor_is(seed: int) -> None:
    tests = _tests(_field(PATCHES), seed)
    truth = np.zeros((4, 4), bool)
    truth[0, 3] = truth[2, 0] = True
    assert (tests.significant == truth).all(), tests.q
    assert tests.floor_from == "data" and tests.level == 0.05
    assert tests.q[truth].max() < 1e-6 < tests.q[~truth].min()


def test_the_floor_is_the_sensor_noise_when_given() -> None:
    # The simulator's Bar30 noise is 0.01 °C; the readings' 0.01 °C steps add a little on top.
    tests = _tests(_field(PATCHES), 0, noise_std=0.0105)
    assert tests.floor_from == "sensor" and tests.floor_var == pytest.approx(0.0105**2)
    assert tests.significant[0, 3] and tests.significant[2, 0] and tests.significant.sum() == 2


def test_local_variance_removes_the_plane_and_each_vehicles_offset() -> None:
    rng = np.random.default_rng(1)
    x, y = rng.uniform(0, 2, 400), rng.uniform(0, 2, 400)
    group = np.repeat([0, 1], 200)
    noise = rng.normal(0, 0.1, 400)
    values = 5.0 + 0.7 * x - 0.4 * y + 0.3 * group + noise
    variance, dof = local_variance(np.zeros(400, np.int64), group, x, y, values, 1)
    assert dof[0] == 400 - 2 - 2  # two offsets and two slopes
    residual = (
        noise
        - np.linalg.lstsq(np.c_[group == 0, group == 1, x, y], noise, rcond=None)[0]
        @ np.c_[group == 0, group == 1, x, y].T
    )
    assert variance[0] == pytest.approx(residual @ residual / dof[0], rel=1e-9)


def test_samples_on_one_line_fit_one_slope_and_empty_cells_are_not_tested() -> None:
    x = np.linspace(0, 1, 50)
    values = 2 * x + np.random.default_rng(0).normal(0, 0.05, 50)
    variance, dof = local_variance(
        np.zeros(50, np.int64), np.zeros(50, np.int64), x, np.full(50, 3.0), values, 2
    )
    assert dof.tolist() == [50 - 1 - 1, 0]
    assert np.isfinite(variance[0]) and np.isnan(variance[1])


def test_constant_readings_give_no_floor_to_test_against() -> None:
    with pytest.raises(NoDataError, match="noise floor of 0"):
        significant_cells(np.zeros((2, 2)), np.full((2, 2), 10), np.ones((2, 2), bool), 0.05, None)
    with pytest.raises(NoDataError, match="no cell has enough samples"):
        significant_cells(
            np.full((2, 2), np.nan), np.zeros((2, 2), np.int64), np.ones((2, 2), bool), 0.05, None
        )
