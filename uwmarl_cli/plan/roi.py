"""Regions of interest (docs/design.md §7): connected groups of cells that meet a criterion, and their priority.

- The default criterion, `significant`, keeps the cells whose local variance is significantly
  above the noise floor (`significant_cells`): a one-sided χ² test per cell with Benjamini–Hochberg
  control of the false-discovery rate across cells. A percentile rule always finds "high"
  cells, even in flat water; this one finds none there.
- The other forms are `variance>p75` (a percentile of the observed cells' variance),
  `variance>X`, `mean>X` or `mean<X` (X in the variable's unit); unobserved cells never qualify.
- Regions are connected components (`scipy.ndimage.label`) with 4-connectivity by default
  (cells sharing an edge, as the vehicles move); 8-connectivity also joins diagonal neighbours.
- D_i is the region's area in m², Γ_i its data-variation index from Phase 1 (the mean Phase-1
  visits of its cells, relative to the mean over the observed cells). Both are scaled to
  [0, 1] by dividing by their largest value across regions (ratios survive, so priorities stay
  proportional to size and variation) and Λ_i = μ·D̂_i + β·Γ̂_i.
- Regions are numbered 1, 2, … in decreasing Λ (ties: the region met first in row-major order).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy import ndimage, stats

from uwmarl_cli.errors import NoDataError, OptionError
from uwmarl_cli.plan.options import RoiCriterion


@dataclass(frozen=True)
class CellTests:
    """Each cell's one-sided χ² test of its local variance against the noise floor, FDR-controlled.

    Arrays are (rows, cols); NaN (or 0 degrees of freedom) where a cell was not tested.
    """

    variance: np.ndarray  # local variance: about the cell's plane, with one offset per vehicle
    dof: np.ndarray  # int64: samples − vehicles − slopes fitted
    floor_var: float  # σ0², in the variable's unit squared
    floor_from: Literal["data", "sensor"]
    level: float  # the false-discovery rate allowed across the tested cells
    statistic: np.ndarray  # dof · variance / σ0², χ²(dof) under the floor
    p: np.ndarray  # one-sided p-value
    q: np.ndarray  # Benjamini–Hochberg adjusted p-value
    significant: np.ndarray  # bool: q <= level


@dataclass(frozen=True)
class Roi:
    """One region of interest on the grid and its priority terms."""

    id: int
    cells: tuple[tuple[int, int], ...]  # (row, col), row-major order
    area_m2: float  # D_i
    gamma: float  # Γ_i: the Phase-1 data-variation index of the region
    mean_reward: float  # mean reward of the region's cells on the grid
    area_scaled: float  # D̂_i
    gamma_scaled: float  # Γ̂_i
    priority: float  # Λ_i


def criterion_mask(
    criterion: RoiCriterion, mean: np.ndarray, var: np.ndarray, observed: np.ndarray
) -> tuple[np.ndarray, float]:
    """Return the cells meeting `criterion` and the threshold used, in the statistic's unit.

    Raises:
        OptionError: no cell is observed, so a percentile has nothing to rank.
    """
    values = var if criterion.statistic == "variance" else mean
    if not observed.any():
        raise OptionError("roi", str(criterion), "the grid has no observed cell")
    threshold = (
        float(np.percentile(values[observed], criterion.value)) if criterion.percentile else criterion.value
    )
    with np.errstate(invalid="ignore"):
        meets = values > threshold if criterion.op == ">" else values < threshold
    return meets & observed & np.isfinite(values), threshold


def local_variance(
    flat_cell: np.ndarray,
    group: np.ndarray,
    x_m: np.ndarray,
    y_m: np.ndarray,
    values: np.ndarray,
    n_cells: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Per cell, the residual variance of `values` about a plane in (x, y) plus one offset per `group`.

    A cell's plain variance also holds the large-scale gradient across it and the offsets
    between vehicles (sensor bias, position error), neither of which is variability of the
    water in the cell; what is left is what a χ² test can compare with a noise floor.
    `flat_cell` is each sample's flat cell index (−1: none). Returns (variance, degrees of
    freedom), NaN and 0 where a cell has too few samples.
    """
    ok = (flat_cell >= 0) & np.isfinite(values) & np.isfinite(x_m) & np.isfinite(y_m)
    cell = flat_cell[ok]
    groups = int(group.max(initial=0)) + 1
    keys, member = np.unique(cell * groups + group[ok], return_inverse=True)
    size = np.bincount(member).astype(np.float64)
    centred = []
    for v in (x_m[ok], y_m[ok], values[ok]):
        centred.append(v - (np.bincount(member, weights=v) / size)[member])
    dx, dy, dv = centred

    def total(w: np.ndarray) -> np.ndarray:
        return np.bincount(cell, weights=w, minlength=n_cells)

    sxx, sxy, syy, sxv, syv, svv = (
        total(a * b) for a, b in ((dx, dx), (dx, dy), (dy, dy), (dx, dv), (dy, dv), (dv, dv))
    )
    normal = np.stack([np.stack([sxx, sxy], -1), np.stack([sxy, syy], -1)], -2)
    singular = np.linalg.svd(normal, compute_uv=False)
    # Samples along one line fit one slope, not two; a cell of one position fits none.
    slopes = np.count_nonzero(singular > 1e-9 * np.maximum(singular[:, :1], 1e-300), axis=1)
    across = np.stack([sxv, syv], -1)
    fitted = np.einsum("ci,cij,cj->c", across, np.linalg.pinv(normal, rcond=1e-9), across)
    dof = np.bincount(cell, minlength=n_cells) - np.bincount(keys // groups, minlength=n_cells) - slopes
    dof = np.maximum(dof, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        variance = np.where(dof >= 1, np.maximum(svv - fitted, 0.0) / dof, np.nan)
    return variance, dof.astype(np.int64)


def significant_cells(
    variance: np.ndarray, dof: np.ndarray, tested: np.ndarray, level: float, noise_std: float | None
) -> CellTests:
    """Test each `tested` cell's local variance against the noise floor, with BH control at `level`.

    The floor σ0² is the sensor's stated noise squared when `noise_std` is given, else the
    median local variance of the tested cells: robust while fewer than half the cells hold
    real variability.

    Raises:
        NoDataError: no cell can be tested, or the data give a floor of zero.
    """
    tested = tested & (dof >= 1) & np.isfinite(variance)
    if not tested.any():
        raise NoDataError("grid", "no cell has enough samples for a significance test of its variance")
    floor_from: Literal["data", "sensor"] = "data" if noise_std is None else "sensor"
    floor = float(np.median(variance[tested])) if noise_std is None else noise_std**2
    if not floor > 0.0:
        raise NoDataError(
            "grid",
            "the cells' local variances give a noise floor of 0 (constant readings); "
            "give the sensor's noise (noise_std) or another roi criterion",
        )
    statistic = np.where(tested, dof * variance / floor, np.nan)
    p = np.full(variance.shape, np.nan)
    p[tested] = stats.chi2.sf(statistic[tested], dof[tested])
    q = np.full(variance.shape, np.nan)
    q[tested] = stats.false_discovery_control(p[tested], method="bh")
    with np.errstate(invalid="ignore"):
        significant = tested & (q <= level)
    return CellTests(
        variance=np.where(tested, variance, np.nan),
        dof=np.where(tested, dof, 0),
        floor_var=floor,
        floor_from=floor_from,
        level=level,
        statistic=statistic,
        p=p,
        q=q,
        significant=significant,
    )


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
    index: np.ndarray,
    cell_area_m2: float,
    mu: float,
    beta: float,
    connectivity: Literal[4, 8] = 4,
) -> tuple[Roi, ...]:
    """Find the regions of `mask`, their D_i, Γ_i (mean of the Phase-1 `index`) and Λ_i, highest Λ first."""
    regions = label_regions(mask, connectivity)
    area = np.array([len(cells) * cell_area_m2 for cells in regions], dtype=np.float64)
    gamma = np.array([np.nanmean(index[cells[:, 0], cells[:, 1]]) for cells in regions])
    mean_reward = [float(np.nanmean(reward[cells[:, 0], cells[:, 1]])) for cells in regions]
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
            mean_reward=mean_reward[k],
            area_scaled=float(area_scaled[k]),
            gamma_scaled=float(gamma_scaled[k]),
            priority=float(priority[k]),
        )
        for rank, k in enumerate(order)
    )
