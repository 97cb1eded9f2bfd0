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

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from uwmarl_cli.errors import ConfigError, read_toml
from uwmarl_cli.ingest.options import DEFAULT_LIMITS, QcLimits
from uwmarl_cli.ingest.samples import qc_column, vehicle_runs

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
#: Readings whose tests run at a time.
_QC_ROWS = 1 << 16


_SPANS = ("fail_span", "suspect_span")


def load_qc_limits(path: Path) -> tuple[tuple[str, QcLimits], ...]:
    """Read QARTOD limits per variable from a TOML file, over the defaults; a mistake names the file and key.

    Each table is a variable's column (`[temperature_c]`, `[do_mg_l]`) holding `QcLimits`'s keys;
    a variable with default limits may give only the keys it changes, any other must give all.
    """
    doc = read_toml(path, "QC limits file")
    limits = dict(DEFAULT_LIMITS)
    keys = [f.name for f in fields(QcLimits)]
    for column, table in doc.items():
        if not isinstance(table, dict):
            raise ConfigError(f"{path}: {column}: expected a table [{column}] of QARTOD limits")
        unknown = sorted(set(table) - set(keys))
        if unknown:
            raise ConfigError(f"{path}: [{column}] {unknown[0]}: not a QC limit; the limits are {', '.join(keys)}")
        base = limits.get(column)
        missing = [k for k in keys if k not in table] if base is None else []
        if missing:
            raise ConfigError(f"{path}: [{column}] {missing[0]}: missing (a variable without default limits gives every key)")
        values: dict[str, Any] = {} if base is None else {k: getattr(base, k) for k in keys}
        for key, value in table.items():
            values[key] = _limit(path, column, key, value)
        for key in _SPANS:
            low, high = values[key]
            if not low < high:
                raise ConfigError(f"{path}: [{column}] {key}: {[low, high]}: the low end must be below the high end")
        limits[column] = QcLimits(**values)
    return tuple(sorted(limits.items()))


def _limit(path: Path, column: str, key: str, value: object) -> Any:
    """One limit checked: a span is two finite numbers, any other limit a finite number ≥ 0."""

    def finite(v: object) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)

    if key in _SPANS:
        if isinstance(value, list) and len(value) == 2 and all(finite(v) for v in value):
            return (float(value[0]), float(value[1]))
        raise ConfigError(f"{path}: [{column}] {key}: {value!r}: expected [low, high], two numbers")
    if finite(value) and float(value) >= 0:  # type: ignore[arg-type]
        return float(value)  # type: ignore[arg-type]
    raise ConfigError(f"{path}: [{column}] {key}: {value!r}: expected a number of at least 0")


def qartod_flags(values: np.ndarray, time_ns: np.ndarray, limits: QcLimits) -> np.ndarray:
    """QARTOD flags (uint8) of one sensor's readings in time order: the worst of the four tests.

    Each test looks only at a reading and its neighbours (the flat line: the `count` readings
    before it, `count` taken from the whole series), so the tests run on blocks of `_QC_ROWS`
    readings with those neighbours and give the flags of the whole series at once, while
    ioos_qc's scratch arrays stay the size of a block.
    """
    values = np.asarray(values, np.float64)
    seconds = np.asarray(time_ns, np.int64) / 1e9
    windows = _flat_windows(seconds, limits)
    before = max((count for count, _ in windows), default=0) + 1
    out = np.empty(len(values), np.uint8)
    for start in range(0, len(values), _QC_ROWS):
        stop = min(start + _QC_ROWS, len(values))
        low, high = max(start - before, 0), min(stop + 1, len(values))
        flags = _block_flags(values[low:high], seconds[low:high], limits, windows)
        out[start:stop] = flags[start - low : stop - low]
    return out


def _block_flags(
    values: np.ndarray, seconds: np.ndarray, limits: QcLimits, windows: list[tuple[int, int]]
) -> np.ndarray:
    """The worst of the four tests' flags for consecutive readings (the first and last only as neighbours)."""
    from ioos_qc import qartod

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # ioos_qc warns on masked and NaN input, which it flags itself
        results = [
            qartod.gross_range_test(values, limits.fail_span, limits.suspect_span),
            qartod.spike_test(values, limits.spike_suspect, limits.spike_fail),
            qartod.rate_of_change_test(values, seconds, limits.rate_per_s),
            _flat_line(values, windows, limits.flat_tolerance),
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
    return _flat_line(np.asarray(values, np.float64), _flat_windows(seconds, limits), limits.flat_tolerance)


def _flat_windows(seconds: np.ndarray, limits: QcLimits) -> list[tuple[int, int]]:
    """(count, flag) of each flat-line threshold these times reach: a reading's window is it and `count` before it."""
    if len(seconds) < 3:
        return []
    median = float(np.median(np.diff(seconds)))
    # ioos_qc rounds the interval down to whole seconds, which fails below 1 s: there it is taken as it is.
    interval = float(np.floor(median)) if median >= 1 else median
    windows = []
    for threshold, flag in ((limits.flat_suspect_s, SUSPECT), (limits.flat_fail_s, FAIL)):
        count = int(int(threshold) / interval) if interval > 0 else len(seconds)
        if count < len(seconds):
            windows.append((count, flag))
    return windows


def _flat_line(values: np.ndarray, windows: list[tuple[int, int]], tolerance: float) -> np.ndarray:
    """Flat-line flags of consecutive readings; a reading with fewer than `count` before it is not flagged."""
    out = np.full(len(values), GOOD, np.uint8)
    for count, flag in windows:
        if count >= len(values):
            continue
        # The window of reading p is [p - count, p], pandas' trailing window (the first `count`
        # readings have none and are never flat); pandas is loaded already, scipy.ndimage is not.
        window = pd.Series(values).rolling(count + 1)
        spread = (window.max() - window.min()).to_numpy()
        flat = spread < tolerance
        out[flat] = flag
    return out


def flag_samples(
    samples: pd.DataFrame, variables: Sequence[str], limits: Mapping[str, QcLimits]
) -> tuple[pd.DataFrame, dict[str, dict[str, int]]]:
    """Add a `<variable>_qc` column per variable (samples sorted by vehicle, then time); return the counts per flag."""
    counts: dict[str, dict[str, int]] = {}
    runs = vehicle_runs(samples)
    t = samples["time_ns"].to_numpy(np.int64)
    for column in variables:
        values = samples[column].to_numpy(np.float64)
        flags = np.full(len(samples), NOT_EVALUATED, np.uint8)
        found = limits.get(column)
        if found is not None:
            for _, start, stop in runs:
                # This sensor's readings, not the rows of others: a range of rows when it has them all.
                missing = np.isnan(values[start:stop])
                rows = slice(start, stop) if not missing.any() else start + np.flatnonzero(~missing)
                flags[rows] = qartod_flags(values[rows], t[rows], found)
        flags[np.isnan(values)] = MISSING
        samples[qc_column(column)] = flags
        numbers, n = np.unique(flags, return_counts=True)
        counts[column] = {FLAG_NAMES[int(f)]: int(k) for f, k in zip(numbers, n, strict=True)}
    return samples, counts
