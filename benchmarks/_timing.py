"""What every benchmark shares: timing a call the same way."""

from __future__ import annotations

import time
from collections.abc import Callable


def best_of(repeats: int, func: Callable[[], object]) -> float:
    """The fastest of `repeats` timed calls, in seconds (the least disturbed by other work)."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        best = min(best, time.perf_counter() - start)
    return best
