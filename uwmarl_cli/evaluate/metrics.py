"""The metrics every method is scored by, against the truth on the scenario's truth grid."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: The share of truth-grid points whose recall is measured: the most variable tenth.
TOP_SHARE = 0.10


@dataclass(frozen=True)
class Scores:
    """One run's map errors (°C) and recall."""

    variability_rmse: float
    mean_rmse: float
    patch_rmse: float  # variability RMSE inside the true patches
    top_cell_recall: float


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    """Root-mean-square difference; NaN for no points."""
    return float(np.sqrt(np.mean((a - b) ** 2))) if a.size else math.nan


def top_cells(values: np.ndarray, share: float = TOP_SHARE) -> np.ndarray:
    """Indices of the ceil(share × n) highest values (first index first among equals)."""
    k = max(1, math.ceil(share * values.size))
    return np.argsort(-values, kind="stable")[:k]


def score(
    true_mean: np.ndarray,
    true_std: np.ndarray,
    in_patch: np.ndarray,
    est_mean: np.ndarray,
    est_std: np.ndarray,
) -> Scores:
    """Score a reconstruction on the truth grid.

    Recall counts the true top-tenth points that have any variability (a patch smaller than a
    tenth of the region leaves the rest of the top tenth flat, which no map can rank) found in
    the estimate's top tenth.
    """
    true_top = top_cells(true_std)
    true_top = true_top[true_std[true_top] > 0]
    found = np.isin(true_top, top_cells(est_std)).mean() if true_top.size else math.nan
    return Scores(
        variability_rmse=rmse(est_std, true_std),
        mean_rmse=rmse(est_mean, true_mean),
        patch_rmse=rmse(est_std[in_patch], true_std[in_patch]),
        top_cell_recall=float(found),
    )
