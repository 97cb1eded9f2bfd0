"""Per-cell statistics that stay exact for values with a large common offset (28.x degC)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uwmarl_cli.grid._kernels import moments


@dataclass(frozen=True)
class CellStats:
    """Per-cell count and moments of a flat array of cells; NaN where a cell has too few samples."""

    count: np.ndarray  # int64
    mean: np.ndarray
    var: np.ndarray  # NaN where count <= ddof
    min: np.ndarray
    max: np.ndarray


def cell_stats(cell: np.ndarray, values: np.ndarray, n_cells: int, ddof: int) -> CellStats:
    """Count, mean, variance (with `ddof`), min and max of `values` per flat `cell` index.

    Samples with a negative cell index are ignored. The variance is the corrected two-pass
    form: the per-cell mean is taken first and the squares are of deviations from it, plus a
    correction term for the rounding of that mean. A one-pass sum of squares would cancel
    catastrophically for values such as 28.123 degC that vary in the fourth decimal.
    """
    count, first_mean, sum_dev, sum_sq, low, high = moments(
        np.ascontiguousarray(cell, dtype=np.int64), np.ascontiguousarray(values, dtype=np.float64), n_cells
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        mean = first_mean + sum_dev / count
        var = np.maximum(sum_sq - sum_dev * sum_dev / count, 0.0) / (count - ddof)
    var[count <= ddof] = np.nan
    unseen = count == 0
    low[unseen] = np.nan
    high[unseen] = np.nan
    return CellStats(count=count, mean=mean, var=var, min=low, max=high)
