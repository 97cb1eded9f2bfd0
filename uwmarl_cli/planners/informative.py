"""Informative: a Gaussian-process path planner that goes where it expects to remove the most map uncertainty.

The map is the water's variability on the lattice (`lattice.DEFAULT_CELLS` cells). A
`GaussianProcessRegressor` (constant × RBF + white noise) is fitted to the log sample variance
of the Phase-0 cells that have one; its posterior covariance over the cell centres is the
map's uncertainty, and each cell counts with the posterior's predicted variance as its weight
(a variance map's error grows with the variance itself, so water that is uncertain and likely
to vary is worth most). Vehicles take turns (the one with most time left first); each picks
the waypoint of highest expected weighted uncertainty reduction per second of travel and
hold, and every cell its leg crosses and the cell it holds in count as one observation with
the noise the GP learned, by exact rank-one updates of the covariance. The budget's last leg
ends where the time runs out.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from uwmarl_cli.planners.lattice import DEFAULT_CELLS, Lattice, lattice
from uwmarl_cli.planners.model import PlannerInput, PlannerVehicle, Route, fit_route

# Leg points every this share of a cell side, so a leg marks every cell it crosses.
_LEG_STEP = 0.5
# Cells the hyperparameters are fitted on, at most.
_FIT_CELLS = 48


def informative(inp: PlannerInput, cells: int = DEFAULT_CELLS) -> tuple[Route, ...]:
    """Plan every vehicle's waypoints by expected reduction of weighted map uncertainty (module docstring)."""
    grid = lattice(inp, cells)
    centres = grid.centres()
    cov, noise, weight = _posterior(grid, centres, inp.seed)
    vehicles = inp.vehicles
    here = [(v.start_x_m, v.start_y_m, 0.0) for v in vehicles]
    left = [inp.budget_s for _ in vehicles]
    points: list[list[tuple[float, float]]] = [[] for _ in vehicles]
    done = [False for _ in vehicles]
    while not all(done):
        k = max((j for j in range(len(vehicles)) if not done[j]), key=lambda j: (left[j], -j))
        v = vehicles[k]
        cost = _costs(v, here[k], centres)
        gain = (cov * cov) @ weight / (np.diag(cov) + noise)
        rate = gain / np.maximum(cost + v.hold_s, 1e-9)
        fits = cost + v.hold_s <= left[k]
        if not fits.any():
            # Nothing fits with its hold any more: go on towards the waypoints in order of rate;
            # the budget ends on the way (`fit_route` cuts it there).
            points[k].extend((float(x), float(y)) for x, y in centres[np.argsort(-rate, kind="stable")])
            done[k] = True
            continue
        j = int(np.argmax(np.where(fits, rate, -np.inf)))
        target = (float(centres[j, 0]), float(centres[j, 1]), v.depth_m)
        for cell in [*_crossed(grid, here[k], target), j]:
            _observe(cov, cell, noise)
        points[k].append(target[:2])
        left[k] -= cost[j] + v.hold_s
        here[k] = target
    return tuple(fit_route(v, p, inp.budget_s) for v, p in zip(vehicles, points, strict=True))


def _posterior(grid: Lattice, centres: np.ndarray, seed: int) -> tuple[np.ndarray, float, np.ndarray]:
    """Posterior covariance of the log variance over the cell centres, its noise, and each cell's weight."""
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    seen = np.flatnonzero(np.isfinite(grid.var) & (grid.var > 0))
    side = math.hypot(grid.region.width_m, grid.region.height_m)
    cell = min(grid.cell_w_m, grid.cell_h_m)
    y = np.log(grid.var[seen])
    level = float(y.mean()) if seen.size else 0.0
    scale = float(np.var(y)) if seen.size > 1 and np.var(y) > 0 else 1.0
    kernel = ConstantKernel(scale, (scale * 1e-3, scale * 1e3)) * RBF(side / 8, (cell / 2, side)) + WhiteKernel(
        scale * 0.1, (scale * 1e-6, scale * 10)
    )
    if seen.size < 3:
        return kernel.k1(centres), scale * 0.1, np.ones(len(centres))
    # Hyperparameters from a seeded subsample (the fit is cubic in the points), then the
    # posterior from every cell with a variance with them fixed.
    rng = np.random.default_rng(seed)
    fit = rng.permutation(seen.size)[:_FIT_CELLS]
    with warnings.catch_warnings():
        # A length scale at its bound (flat water, or a patch smaller than a cell) is an answer.
        warnings.simplefilter("ignore", ConvergenceWarning)
        tuned = GaussianProcessRegressor(kernel, random_state=seed).fit(centres[seen][fit], y[fit] - level)
    gp = GaussianProcessRegressor(tuned.kernel_, optimizer=None).fit(centres[seen], y - level)
    mean, cov = gp.predict(centres, return_cov=True)
    noise = max(float(gp.kernel_.k2.noise_level), 1e-12)
    # The predicted covariance carries the white noise on its diagonal; the map is the field.
    cov = np.array(cov, dtype=np.float64)
    cov[np.diag_indices_from(cov)] -= noise
    weight = np.exp(level + mean)
    return cov, noise, weight / weight.max()


def _costs(vehicle: PlannerVehicle, here: tuple[float, float, float], centres: np.ndarray) -> np.ndarray:
    """Travel time from `here` to every cell centre at the vehicle's depth."""
    d = np.sqrt((centres[:, 0] - here[0]) ** 2 + (centres[:, 1] - here[1]) ** 2 + (vehicle.depth_m - here[2]) ** 2)
    return d / vehicle.cruise_speed_m_s


def _crossed(grid: Lattice, a: tuple[float, float, float], b: tuple[float, float, float]) -> list[int]:
    """The cells a leg passes through, in order, without the one it ends in."""
    step = _LEG_STEP * min(grid.cell_w_m, grid.cell_h_m)
    n = max(1, math.ceil(math.dist(a[:2], b[:2]) / step))
    t = np.arange(n) / n
    cells = grid.index(a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
    end = int(grid.index(np.array([b[0]]), np.array([b[1]]))[0])
    keep = np.concatenate([[True], cells[1:] != cells[:-1]])
    return [int(c) for c in cells[keep] if c != end]


def _observe(cov: np.ndarray, cell: int, noise: float) -> None:
    """Condition the covariance on one noisy observation of `cell`, in place."""
    col = cov[:, cell].copy()
    cov -= np.outer(col, col) / (col[cell] + noise)

