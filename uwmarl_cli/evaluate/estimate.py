"""The one estimator every method's samples go through: binned samples, then two Gaussian processes.

Samples (at their logged positions) are binned on a lattice of the scenario's
`estimator_bin_m`: per bin the count, mean position, mean and variance (ddof 1). The mean
field is a GP (constant × RBF) on the bin means, each with noise variance σ²_b / n_b (σ²_b the
bin's variance from three samples on, else the pooled median, never below the sensor's
noise). The variability map is a GP on the bins' fluctuation std
√max(σ²_b − sensor², 0) (bins of three samples or more), each with noise σ²_b / (2(n_b − 1)),
the variance of a sample std, around the median bin std; it is clipped at zero. Kernel
hyperparameters are fitted once per scenario and seed on the Phase-0 bins (a seeded subsample,
the fit being cubic) and then held fixed for every method, so methods differ only in their
samples.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from uwmarl_cli.evaluate.scenario import Scenario

#: Bins the hyperparameters are fitted on, at most.
FIT_BINS = 64
#: Bins a variance needs this many samples.
MIN_VAR_SAMPLES = 3


@dataclass(frozen=True, eq=False)
class Bins:
    """Samples per estimator bin (only bins with samples)."""

    x_m: np.ndarray  # mean position
    y_m: np.ndarray
    count: np.ndarray
    mean: np.ndarray
    var: np.ndarray  # NaN below MIN_VAR_SAMPLES


@dataclass(frozen=True)
class Kernels:
    """The two GPs' fitted kernels (sklearn kernel objects, noise-free parts)."""

    mean: Any
    std: Any


def bin_samples(scenario: Scenario, x_m: np.ndarray, y_m: np.ndarray, value: np.ndarray) -> Bins:
    """Bin samples on the estimator lattice; samples outside the region or without a value are left out."""
    size = scenario.estimator_bin_m
    cols = max(1, math.ceil(scenario.width_m / size))
    rows = max(1, math.ceil(scenario.height_m / size))
    ok = np.isfinite(x_m) & np.isfinite(y_m) & np.isfinite(value)
    c = np.floor((x_m[ok] + scenario.width_m / 2) / size).astype(np.int64)
    r = np.floor((y_m[ok] + scenario.height_m / 2) / size).astype(np.int64)
    inside = (c >= 0) & (c < cols) & (r >= 0) & (r < rows)
    k = (r * cols + c)[inside]
    x, y, v = x_m[ok][inside], y_m[ok][inside], value[ok][inside]
    _, k = np.unique(k, return_inverse=True)
    n = np.bincount(k)
    mean = np.bincount(k, v) / n
    dev = v - mean[k]
    with np.errstate(invalid="ignore", divide="ignore"):
        var = np.bincount(k, dev * dev) / (n - 1)
    return Bins(
        np.bincount(k, x) / n,
        np.bincount(k, y) / n,
        n,
        mean,
        np.where(n >= MIN_VAR_SAMPLES, var, np.nan),
    )


def _noise_var(scenario: Scenario, bins: Bins) -> np.ndarray:
    """Per-bin variance of one sample: the bin's own, else the pooled median; at least the sensor's."""
    seen = np.isfinite(bins.var)
    pooled = float(np.median(bins.var[seen])) if seen.any() else scenario.sensor_noise_c**2
    return np.maximum(np.where(seen, bins.var, pooled), scenario.sensor_noise_c**2)


def _std_targets(scenario: Scenario, bins: Bins) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Bins with a variance: which, their fluctuation std and its noise variance."""
    keep = np.flatnonzero(np.isfinite(bins.var))
    var = np.maximum(bins.var[keep], scenario.sensor_noise_c**2)
    std = np.sqrt(np.maximum(bins.var[keep] - scenario.sensor_noise_c**2, 0.0))
    return keep, std, var / (2.0 * (bins.count[keep] - 1))


def fit_kernels(scenario: Scenario, bins: Bins, seed: int) -> Kernels:
    """Fit both GPs' hyperparameters on (Phase-0) bins; see the module docstring."""
    longer = max(scenario.width_m, scenario.height_m)
    size = scenario.estimator_bin_m
    rng = np.random.default_rng([seed, 0xE5])
    xy = np.column_stack([bins.x_m, bins.y_m])
    mean_kernel = _fit(xy, bins.mean, (size, longer), rng, seed)
    keep, std, _ = _std_targets(scenario, bins)
    std_kernel = _fit(xy[keep], std, (size, longer / 2), rng, seed)
    return Kernels(mean_kernel, std_kernel)


def _fit(xy: np.ndarray, y: np.ndarray, length_bounds: tuple[float, float], rng: np.random.Generator, seed: int) -> Any:
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    scale = float(np.var(y)) if y.size > 1 and np.var(y) > 0 else 1e-4
    low, high = length_bounds
    signal = ConstantKernel(scale, (scale * 1e-3, scale * 1e3)) * RBF(math.sqrt(low * high), (low, high))
    if y.size < 3:
        return signal
    pick = rng.permutation(y.size)[:FIT_BINS]
    kernel = signal + WhiteKernel(scale * 0.1, (scale * 1e-6, scale * 10))
    with warnings.catch_warnings():
        # A length scale at its bound (flat water, or a patch smaller than a bin) is an answer.
        warnings.simplefilter("ignore", ConvergenceWarning)
        tuned = GaussianProcessRegressor(kernel, random_state=seed).fit(xy[pick], y[pick] - y[pick].mean())
    return tuned.kernel_.k1


def reconstruct(
    scenario: Scenario, kernels: Kernels, bins: Bins, gx: np.ndarray, gy: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The mean field and the variability map (both °C) at the points (gx, gy)."""
    xy = np.column_stack([bins.x_m, bins.y_m])
    grid = np.column_stack([gx, gy])
    noise = _noise_var(scenario, bins)
    mean = _predict(kernels.mean, xy, bins.mean, noise / bins.count, grid)
    keep, std, std_noise = _std_targets(scenario, bins)
    variability = _predict(kernels.std, xy[keep], std, std_noise, grid, centre=np.median)
    return mean, np.maximum(variability, 0.0)


def _predict(
    kernel: Any, xy: np.ndarray, y: np.ndarray, noise: np.ndarray, grid: np.ndarray, centre: Any = None
) -> np.ndarray:
    """GP posterior mean at `grid` with a fixed kernel and per-point noise, around a constant."""
    from scipy.linalg import cho_factor, cho_solve

    if y.size == 0:
        return np.zeros(len(grid))
    if centre is None:
        w = 1.0 / noise
        level = float(np.sum(w * y) / np.sum(w))
    else:
        level = float(centre(y))
    k = kernel(xy) + np.diag(noise)
    alpha = cho_solve(cho_factor(k, lower=True), y - level)
    return level + kernel(grid, xy) @ alpha
