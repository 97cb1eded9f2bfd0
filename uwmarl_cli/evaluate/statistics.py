"""Medians over seeds with bootstrap 95 % confidence intervals, ratios to the reference and verdicts."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

BOOTSTRAP_RESAMPLES = 2000
CONFIDENCE = 0.95


@dataclass(frozen=True)
class Interval:
    """A median and its bootstrap confidence interval."""

    median: float
    low: float
    high: float
    n: int


def median_ci(values: np.ndarray, seed: int) -> Interval:
    """The median of the finite `values` and its percentile-bootstrap 95 % interval (seeded)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return Interval(math.nan, math.nan, math.nan, 0)
    rng = np.random.default_rng([seed, v.size])
    resamples = np.median(rng.choice(v, (BOOTSTRAP_RESAMPLES, v.size), replace=True), axis=1)
    tail = (1.0 - CONFIDENCE) / 2 * 100
    low, high = np.percentile(resamples, [tail, 100 - tail])
    return Interval(float(np.median(v)), float(low), float(high), int(v.size))


def verdict(ratio: Interval) -> str:
    """"better" when the ratio's interval lies wholly below 1, "worse" wholly above, else "no better"."""
    if ratio.n == 0:
        return "no data"
    if ratio.high < 1.0:
        return "better"
    if ratio.low > 1.0:
        return "worse"
    return "no better"
