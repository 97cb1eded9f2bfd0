"""The gridding hot loops, compiled with numba: one pass per job, no large temporaries.

On 10 M samples, numpy's chain of whole-array expressions spends most of its time allocating
and filling temporaries; these loops touch each sample once or twice.
"""

# numba compiles these with its own integer types; numpy scalars where mypy expects int are fine.
# mypy: disable-error-code="return-value,arg-type,assignment"
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit


class Lattice(NamedTuple):
    """A grid's cells on its projected plane: the north-west corner, the cell size (m) and the shape."""

    west: float
    north: float
    width: float
    height: float
    rows: int
    cols: int


@njit(cache=True, nogil=True)
def cell_index(x: np.ndarray, y: np.ndarray, lattice: Lattice, tolerance: float) -> np.ndarray:
    """Flat cell (row * cols + col) of each point, -1 outside the closed lattice (or NaN)."""
    west, north, width, height, rows, cols = lattice
    n = x.shape[0]
    out = np.empty(n, dtype=np.int64)
    tol_u = tolerance / width
    tol_v = tolerance / height
    for i in range(n):
        u = (x[i] - west) / width
        v = (north - y[i]) / height
        # Written so that NaN fails every comparison and lands outside.
        if u >= -tol_u and u <= cols + tol_u and v >= -tol_v and v <= rows + tol_v:
            col = min(max(math.floor(u), 0), cols - 1)
            row = min(max(math.floor(v), 0), rows - 1)
            out[i] = row * cols + col
        else:
            out[i] = -1
    return out


@njit(cache=True, nogil=True)
def moments(
    cell: np.ndarray, values: np.ndarray, n_cells: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-cell count, first-pass mean, sum and sum of squares of deviations from it, min, max."""
    count = np.zeros(n_cells, dtype=np.int64)
    total = np.zeros(n_cells)
    low = np.full(n_cells, np.inf)
    high = np.full(n_cells, -np.inf)
    for i in range(cell.shape[0]):
        k = cell[i]
        if k < 0:
            continue
        v = values[i]
        count[k] += 1
        total[k] += v
        low[k] = min(low[k], v)
        high[k] = max(high[k], v)
    mean = np.full(n_cells, np.nan)
    for k in range(n_cells):
        if count[k] > 0:
            mean[k] = total[k] / count[k]
    sum_dev = np.zeros(n_cells)
    sum_sq = np.zeros(n_cells)
    for i in range(cell.shape[0]):
        k = cell[i]
        if k < 0:
            continue
        d = values[i] - mean[k]
        sum_dev[k] += d
        sum_sq[k] += d * d
    return count, mean, sum_dev, sum_sq, low, high


@njit(cache=True, nogil=True)
def mark_crossed_cells(x: np.ndarray, y: np.ndarray, lattice: Lattice, mask: np.ndarray) -> None:
    """Set `mask[row * cols + col]` for every cell whose interior the polyline (x, y) passes through.

    Each segment is cut where it crosses the lattice's lines; the middle of each piece lies in
    the interior of exactly one cell, unless the piece runs along a line (it touches, not enters).
    """
    west, north, width, height, rows, cols = lattice
    for i in range(x.shape[0] - 1):
        u0 = (x[i] - west) / width
        v0 = (north - y[i]) / height
        du = (x[i + 1] - west) / width - u0
        dv = (north - y[i + 1]) / height - v0
        k_u0 = max(math.ceil(min(u0, u0 + du)), 0)
        k_u1 = min(math.floor(max(u0, u0 + du)), cols)
        k_v0 = max(math.ceil(min(v0, v0 + dv)), 0)
        k_v1 = min(math.floor(max(v0, v0 + dv)), rows)
        cuts = np.empty(2 + max(k_u1 - k_u0 + 1, 0) + max(k_v1 - k_v0 + 1, 0))
        cuts[0] = 0.0
        cuts[1] = 1.0
        n = 2
        if du != 0.0:
            for k in range(k_u0, k_u1 + 1):
                cuts[n] = min(max((k - u0) / du, 0.0), 1.0)
                n += 1
        if dv != 0.0:
            for k in range(k_v0, k_v1 + 1):
                cuts[n] = min(max((k - v0) / dv, 0.0), 1.0)
                n += 1
        cuts = np.sort(cuts[:n])
        for j in range(n - 1):
            if cuts[j + 1] <= cuts[j]:
                continue
            t = 0.5 * (cuts[j] + cuts[j + 1])
            u = u0 + t * du
            v = v0 + t * dv
            if not (0.0 < u < cols and 0.0 < v < rows):
                continue
            col = math.floor(u)
            row = math.floor(v)
            if (du == 0.0 and u == col) or (dv == 0.0 and v == row):
                continue
            mask[row * cols + col] = True
