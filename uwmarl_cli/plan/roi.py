"""Regions of interest (DESIGN §7): connected groups of cells that meet a criterion, and their priority.

- The criterion is `variance>p75` (a percentile of the observed cells' variance), `variance>X`,
  `mean>X` or `mean<X` (X in the variable's unit); unobserved cells never qualify.
- Regions are connected components (`scipy.ndimage.label`) with 4-connectivity by default
  (cells sharing an edge, as the vehicles move); 8-connectivity also joins diagonal neighbours.
- D_i is the region's area in m², Γ_i the mean Phase-1 reward of its cells. Both are scaled to
  [0, 1] by dividing by their largest value across regions (ratios survive, so priorities stay
  proportional to size and variation) and Λ_i = μ·D̂_i + β·Γ̂_i.
- Regions are numbered 1, 2, … in decreasing Λ (ties: the region met first in row-major order).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import ndimage

from uwmarl_cli.errors import ConfigError

_CRITERION = re.compile(
    r"\s*(?P<stat>variance|mean)\s*(?P<op>[<>])\s*"
    r"(?:p(?P<pct>\d+(?:\.\d*)?)|(?P<value>[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?))\s*"
)


@dataclass(frozen=True)
class RoiCriterion:
    """Which cells belong to a region: `statistic op value`, value maybe a percentile."""

    statistic: Literal["variance", "mean"]
    op: Literal[">", "<"]
    value: float
    percentile: bool  # value is a percentile (0-100) of the observed cells' statistic

    def __str__(self) -> str:
        return f"{self.statistic}{self.op}{'p' if self.percentile else ''}{self.value:g}"


@dataclass(frozen=True)
class Roi:
    """One region of interest on the grid and its priority terms."""

    id: int
    cells: tuple[tuple[int, int], ...]  # (row, col), row-major order
    area_m2: float  # D_i
    gamma: float  # Γ_i: mean Phase-1 reward of the region's cells
    area_scaled: float  # D̂_i
    gamma_scaled: float  # Γ̂_i
    priority: float  # Λ_i


def parse_criterion(text: str) -> RoiCriterion:
    """Parse `variance>p75`, `variance>0.02`, `mean>29.0` or `mean<28.5`.

    Raises:
        ConfigError: the text is not one of those forms or the percentile is outside 0-100.
    """
    match = _CRITERION.fullmatch(text)
    if match is None:
        raise ConfigError(
            f"--roi {text!r}: expected STAT OP VALUE with STAT variance or mean, OP > or <, and "
            "VALUE a number or a percentile pNN (e.g. variance>p75, mean>29.0, mean<28.5)"
        )
    percentile = match["pct"] is not None
    value = float(match["pct"] if percentile else match["value"])
    if percentile and not 0.0 <= value <= 100.0:
        raise ConfigError(f"--roi {text!r}: percentile must be between p0 and p100")
    stat: Literal["variance", "mean"] = "variance" if match["stat"] == "variance" else "mean"
    op: Literal[">", "<"] = ">" if match["op"] == ">" else "<"
    return RoiCriterion(statistic=stat, op=op, value=value, percentile=percentile)


def criterion_mask(
    criterion: RoiCriterion, mean: np.ndarray, var: np.ndarray, observed: np.ndarray
) -> tuple[np.ndarray, float]:
    """Return the cells meeting `criterion` and the threshold used, in the statistic's unit.

    Raises:
        ConfigError: no cell is observed, so a percentile has nothing to rank.
    """
    values = var if criterion.statistic == "variance" else mean
    if not observed.any():
        raise ConfigError(f"--roi {criterion}: the grid has no observed cell")
    threshold = (
        float(np.percentile(values[observed], criterion.value)) if criterion.percentile else criterion.value
    )
    with np.errstate(invalid="ignore"):
        meets = values > threshold if criterion.op == ">" else values < threshold
    return meets & observed & np.isfinite(values), threshold


def label_regions(mask: np.ndarray, connectivity: Literal[4, 8] = 4) -> list[np.ndarray]:
    """Split `mask` into connected components; each is an (n, 2) array of (row, col), row-major.

    Components come in the order `scipy.ndimage.label` numbers them (by their first cell in
    row-major order).
    """
    structure = ndimage.generate_binary_structure(2, 1 if connectivity == 4 else 2)
    labels, count = ndimage.label(mask, structure=structure)
    return [np.argwhere(labels == k) for k in range(1, count + 1)]


def scale_to_unit(values: np.ndarray) -> np.ndarray:
    """Divide by the largest magnitude so values land in [-1, 1] ([0, 1] when non-negative)."""
    peak = float(np.max(np.abs(values))) if values.size else 0.0
    return values / peak if peak > 0.0 else np.zeros_like(values, dtype=np.float64)


def detect_rois(
    mask: np.ndarray,
    reward: np.ndarray,
    cell_area_m2: float,
    mu: float,
    beta: float,
    connectivity: Literal[4, 8] = 4,
) -> tuple[Roi, ...]:
    """Find the regions of `mask`, their D_i, Γ_i (mean of `reward`) and Λ_i, highest Λ first."""
    regions = label_regions(mask, connectivity)
    area = np.array([len(cells) * cell_area_m2 for cells in regions], dtype=np.float64)
    gamma = np.array([np.nanmean(reward[cells[:, 0], cells[:, 1]]) for cells in regions])
    area_scaled, gamma_scaled = scale_to_unit(area), scale_to_unit(gamma)
    priority = mu * area_scaled + beta * gamma_scaled
    # A stable sort on −Λ keeps ties in the labelling order.
    order = np.argsort(-priority, kind="stable")
    return tuple(
        Roi(
            id=rank + 1,
            cells=tuple((int(r), int(c)) for r, c in regions[k]),
            area_m2=float(area[k]),
            gamma=float(gamma[k]),
            area_scaled=float(area_scaled[k]),
            gamma_scaled=float(gamma_scaled[k]),
            priority=float(priority[k]),
        )
        for rank, k in enumerate(order)
    )
