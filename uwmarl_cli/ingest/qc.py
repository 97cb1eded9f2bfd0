"""Sensor quality control with `ioos_qc`'s QARTOD tests: a flag per sample, so a bad reading never feeds the variance.

Each variable with limits gets four tests per vehicle, in time order: gross range, spike,
rate of change and flat line (QARTOD's implementations in `ioos_qc.qartod`; the flat line
computed as ioos_qc defines it but in O(n) memory, see `flat_line_flags`); the flags
are aggregated the QARTOD way (the worst wins) into a `<variable>_qc` column of
`samples.parquet` with QARTOD's values: 1 good, 2 not evaluated, 3 suspect, 4 fail, 9 missing.
A variable without limits is flagged 2 (not evaluated). The grid uses samples flagged 1 or 2
unless told otherwise.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from uwmarl_cli.ingest.samples import qc_column

GOOD, NOT_EVALUATED, SUSPECT, FAIL, MISSING = 1, 2, 3, 4, 9
FLAG_NAMES = {
    GOOD: "good",
    NOT_EVALUATED: "not evaluated",
    SUSPECT: "suspect",
    FAIL: "fail",
    MISSING: "missing",
}
#: What the grid keeps by default.
USABLE = (GOOD, NOT_EVALUATED)


@dataclass(frozen=True)
class QcLimits:
    """The QARTOD limits of one variable, in its own unit (per second for rates, seconds for flat lines)."""

    fail_span: tuple[float, float]
    suspect_span: tuple[float, float]
    spike_suspect: float
    spike_fail: float
    rate_per_s: float
    flat_suspect_s: float
    flat_fail_s: float
    flat_tolerance: float

    def as_dict(self) -> dict[str, object]:
        """The limits as plain JSON values, for manifests."""
        return {
            "fail_span": list(self.fail_span),
            "suspect_span": list(self.suspect_span),
            "spike_suspect": self.spike_suspect,
            "spike_fail": self.spike_fail,
            "rate_per_s": self.rate_per_s,
            "flat_suspect_s": self.flat_suspect_s,
            "flat_fail_s": self.flat_fail_s,
            "flat_tolerance": self.flat_tolerance,
        }


#: Water temperature from a Bar30-class sensor (0.01 °C resolution): a thermocline crossed at
#: 1 m/s stays under the rate limit; a stuck sensor repeats its last value exactly.
WATER_TEMPERATURE_LIMITS = QcLimits(
    fail_span=(-5.0, 45.0),
    suspect_span=(-2.0, 40.0),
    spike_suspect=0.5,
    spike_fail=2.0,
    rate_per_s=2.0,
    flat_suspect_s=300.0,
    flat_fail_s=900.0,
    flat_tolerance=1e-6,
)
DEFAULT_LIMITS: dict[str, QcLimits] = {"temperature_c": WATER_TEMPERATURE_LIMITS}


def qartod_flags(values: np.ndarray, time_ns: np.ndarray, limits: QcLimits) -> np.ndarray:
    """QARTOD flags (uint8) of one sensor's readings in time order: the worst of the four tests."""
    from ioos_qc import qartod

    values = np.asarray(values, np.float64)
    seconds = np.asarray(time_ns, np.int64) / 1e9
    if len(values) == 0:
        return np.zeros(0, np.uint8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ioos_qc warns on masked and NaN input, which it flags itself
        results = [
            qartod.gross_range_test(values, limits.fail_span, limits.suspect_span),
            qartod.spike_test(values, limits.spike_suspect, limits.spike_fail),
            qartod.rate_of_change_test(values, seconds, limits.rate_per_s),
            flat_line_flags(values, seconds, limits),
        ]
        flags = qartod.qartod_compare(results)
    out = np.ma.filled(flags, MISSING).astype(np.uint8)
    out[np.isnan(values)] = MISSING
    return out


def flat_line_flags(values: np.ndarray, seconds: np.ndarray, limits: QcLimits) -> np.ndarray:
    """QARTOD's flat line test exactly as `ioos_qc.qartod.flat_line_test` defines it, in O(n) memory.

    A reading is flagged when the range of it and the `count` readings before it is below the
    tolerance, `count` being the threshold over the median interval in whole seconds (ioos_qc's
    rule; an interval under 1 s, where ioos_qc fails, as it is). ioos_qc computes that range on a window per reading (n x count values: gigabytes for
    a 10 Hz log and a 15-minute threshold); running minima and maxima give the same flags.
    """
    out = np.full(len(values), GOOD, np.uint8)
    if len(values) < 3:
        return out
    median = float(np.median(np.diff(seconds)))
    # ioos_qc rounds the interval down to whole seconds, which fails below 1 s: there it is taken as it is.
    interval = float(np.floor(median)) if median >= 1 else median
    for threshold, flag in ((limits.flat_suspect_s, SUSPECT), (limits.flat_fail_s, FAIL)):
        count = int(int(threshold) / interval) if interval > 0 else len(values)
        if count >= len(values):
            continue
        # The window of reading p is [p - count, p], pandas' trailing window (the first `count`
        # readings have none and are never flat); pandas is loaded already, scipy.ndimage is not.
        window = pd.Series(values).rolling(count + 1)
        spread = (window.max() - window.min()).to_numpy()
        flat = spread < limits.flat_tolerance
        out[flat] = flag
    return out


def flag_samples(
    samples: pd.DataFrame, variables: Sequence[str], limits: Mapping[str, QcLimits]
) -> tuple[pd.DataFrame, dict[str, dict[str, int]]]:
    """Add a `<variable>_qc` column per variable (samples sorted by vehicle, then time); return the counts per flag."""
    counts: dict[str, dict[str, int]] = {}
    vehicles = samples["vehicle"].to_numpy(object)
    bounds = np.flatnonzero(vehicles[1:] != vehicles[:-1]) + 1 if len(samples) else np.zeros(0, np.int64)
    pieces = np.split(np.arange(len(samples)), bounds) if len(samples) else []
    t = samples["time_ns"].to_numpy(np.int64)
    for column in variables:
        values = samples[column].to_numpy(np.float64)
        flags = np.full(len(samples), NOT_EVALUATED, np.uint8)
        found = limits.get(column)
        if found is not None:
            for rows in pieces:
                rows = rows[~np.isnan(values[rows])]  # this sensor's readings, not the rows of others
                flags[rows] = qartod_flags(values[rows], t[rows], found)
        flags[np.isnan(values)] = MISSING
        samples[qc_column(column)] = flags
        numbers, n = np.unique(flags, return_counts=True)
        counts[column] = {FLAG_NAMES[int(f)]: int(k) for f, k in zip(numbers, n, strict=True)}
    return samples, counts
