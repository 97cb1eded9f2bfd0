"""Regions of interest on hand-made maps: criterion parsing, masks, connectivity and priorities."""

from __future__ import annotations

import numpy as np
import pytest

from uwmarl_cli.errors import ConfigError
from uwmarl_cli.plan.options import RoiCriterion, parse_criterion
from uwmarl_cli.plan.roi import criterion_mask, detect_rois, label_regions

NAN = np.nan
# Three regions above 5: A = (0,1),(0,2),(1,1) at 9; B = (1,4),(2,3),(2,4) at 8;
# C = (2,0),(3,0),(3,1),(3,2) at 6. (0,4) is unobserved.
VAR = np.array(
    [
        [1.0, 9.0, 9.0, 1.0, NAN],
        [1.0, 9.0, 1.0, 1.0, 8.0],
        [6.0, 1.0, 1.0, 8.0, 8.0],
        [6.0, 6.0, 6.0, 1.0, 1.0],
    ]
)
OBSERVED = np.isfinite(VAR)
CELLS_A = ((0, 1), (0, 2), (1, 1))
CELLS_B = ((1, 4), (2, 3), (2, 4))
CELLS_C = ((2, 0), (3, 0), (3, 1), (3, 2))


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("variance>p75", RoiCriterion("variance", ">", 75.0, True)),
        ("variance > 0.02", RoiCriterion("variance", ">", 0.02, False)),
        ("mean>29.0", RoiCriterion("mean", ">", 29.0, False)),
        ("mean<28.5", RoiCriterion("mean", "<", 28.5, False)),
        ("mean<-1e-3", RoiCriterion("mean", "<", -0.001, False)),
    ],
)
def test_criterion_forms_parse(text: str, expected: RoiCriterion) -> None:
    assert parse_criterion(text) == expected


@pytest.mark.parametrize("text", ["var>1", "variance>=1", "mean>", "mean>29.0x", "variance>p", "p75", ""])
def test_malformed_criterion_is_an_error_showing_the_accepted_forms(text: str) -> None:
    with pytest.raises(ConfigError, match=r"roi = .*expected significant, or STAT OP VALUE"):
        parse_criterion(text)


def test_percentile_above_100_is_an_error() -> None:
    with pytest.raises(ConfigError, match="percentile must be between p0 and p100"):
        parse_criterion("variance>p101")


def test_percentile_threshold_ranks_observed_cells_only() -> None:
    var = np.arange(1.0, 17.0).reshape(4, 4)
    observed = np.ones((4, 4), dtype=bool)
    mask, threshold = criterion_mask(parse_criterion("variance>p75"), var, var, observed)
    # numpy's linear percentile of 1..16 at 75 %: 12 + 0.25.
    assert threshold == pytest.approx(12.25)
    assert mask.tolist() == [[False] * 4] * 3 + [[True] * 4]
    # Hiding the top row from the ranking lowers the threshold and never selects it.
    observed[3, :] = False
    mask, threshold = criterion_mask(parse_criterion("variance>p75"), var, var, observed)
    assert threshold == pytest.approx(9.25)
    assert np.argwhere(mask).tolist() == [[2, 1], [2, 2], [2, 3]]


def test_unobserved_cells_never_meet_a_criterion() -> None:
    mean = np.where(OBSERVED, 28.0, NAN)
    mask, _ = criterion_mask(parse_criterion("mean<28.5"), mean, VAR, OBSERVED)
    assert mask.sum() == OBSERVED.sum()
    assert not mask[0, 4]
    # A stale finite value in a cell marked unobserved still does not count.
    observed = OBSERVED.copy()
    observed[0, 1] = False
    mask, _ = criterion_mask(parse_criterion("variance>5"), VAR, VAR, observed)
    assert not mask[0, 1]


def test_no_observed_cell_is_an_error() -> None:
    with pytest.raises(ConfigError, match="no observed cell"):
        criterion_mask(parse_criterion("variance>p50"), VAR, VAR, np.zeros_like(OBSERVED))


def test_four_connectivity_splits_diagonal_neighbours_and_eight_joins_them() -> None:
    mask = np.array([[True, False], [False, True]])
    assert len(label_regions(mask, 4)) == 2
    (joined,) = label_regions(mask, 8)
    assert joined.tolist() == [[0, 0], [1, 1]]


def _regions(mu: float, beta: float) -> list[tuple[tuple[int, int], ...]]:
    mask, _ = criterion_mask(parse_criterion("variance>5"), VAR, VAR, OBSERVED)
    return [roi.cells for roi in detect_rois(mask, VAR, VAR, 4.0, mu, beta)]


def test_regions_are_ranked_by_priority_and_weights_change_the_order() -> None:
    # D = 12, 12, 16 m² and Γ = 9, 8, 6 for A, B, C.
    assert _regions(mu=1.0, beta=0.0) == [CELLS_C, CELLS_A, CELLS_B]  # A, B tie: labelling order
    assert _regions(mu=0.0, beta=1.0) == [CELLS_A, CELLS_B, CELLS_C]
    assert _regions(mu=0.5, beta=0.5) == [CELLS_A, CELLS_C, CELLS_B]


def test_priority_terms_are_area_and_mean_reward_scaled_by_their_maximum() -> None:
    mask, _ = criterion_mask(parse_criterion("variance>5"), VAR, VAR, OBSERVED)
    a, c, b = detect_rois(mask, VAR, VAR, 4.0, 0.5, 0.5)
    assert [r.id for r in (a, c, b)] == [1, 2, 3]
    assert (a.area_m2, b.area_m2, c.area_m2) == (12.0, 12.0, 16.0)
    assert (a.gamma, b.gamma, c.gamma) == (9.0, 8.0, 6.0)
    assert (a.area_scaled, c.area_scaled) == (0.75, 1.0)
    assert b.gamma_scaled == pytest.approx(8.0 / 9.0)
    assert a.priority == pytest.approx(0.5 * 0.75 + 0.5 * 1.0)
    assert c.priority == pytest.approx(0.5 * 1.0 + 0.5 * 6.0 / 9.0)
    assert b.priority == pytest.approx(0.5 * 0.75 + 0.5 * 8.0 / 9.0)


def test_no_cell_meeting_the_criterion_gives_no_region() -> None:
    mask, _ = criterion_mask(parse_criterion("variance>100"), VAR, VAR, OBSERVED)
    assert detect_rois(mask, VAR, VAR, 4.0, 0.5, 0.5) == ()
