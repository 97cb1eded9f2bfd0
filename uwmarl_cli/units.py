"""Numbers as a person reads them: one place for units and rounding (report, terminal, figure titles)."""

from __future__ import annotations

import math
from datetime import UTC, datetime

#: What a value that is absent or not finite reads as.
NONE = "–"


def _finite(value: float | int | None) -> bool:
    return value is not None and not isinstance(value, bool) and math.isfinite(value)


def number(value: float | int | None) -> str:
    """A plain number: integers whole, 1000 and above to the unit, else four significant digits."""
    if value is None or not _finite(value):
        return NONE
    if isinstance(value, int):
        return str(value)
    if value == 0:
        return "0"
    if abs(value) >= 1000:
        return str(round(value))
    if abs(value) < 1e-4:
        return f"{value:.3e}"
    decimals = 3 - math.floor(math.log10(abs(value)))
    return f"{value:.{decimals}f}".rstrip("0").rstrip(".")


def metres(value: float | None) -> str:
    """A length: centimetres under 10 m, decimetres under 100 m, whole metres above."""
    if value is None or not _finite(value):
        return NONE
    decimals = 2 if abs(value) < 10 else 1 if abs(value) < 100 else 0
    # A depth of 0 is often −0.0 (the negative of a zero altitude): "0.00 m", never "-0.00 m".
    return f"{round(value, decimals) + 0.0:.{decimals}f} m"


def cell_size(width_m: float, height_m: float) -> str:
    """A cell's size, as both the report's tables and the maps' titles print it."""
    return f"{metres(width_m)} × {metres(height_m)}"


def watt_hours(value: float | None) -> str:
    """An energy: tenths of a watt-hour under 100 Wh, whole watt-hours above."""
    if value is None or not _finite(value):
        return NONE
    return f"{value:.1f} Wh" if abs(value) < 100 else f"{value:.0f} Wh"


def percent(value_pct: float | None) -> str:
    """A percentage (given in percent): one decimal under 10 %, whole above."""
    if value_pct is None or not _finite(value_pct):
        return NONE
    return f"{value_pct:.1f} %" if abs(value_pct) < 10 else f"{value_pct:.0f} %"


def duration(seconds: float | None) -> str:
    """A duration as h:mm:ss, to the second."""
    if seconds is None or not _finite(seconds):
        return NONE
    sign, total = ("−" if seconds < 0 else ""), round(abs(seconds))
    hours, rest = divmod(total, 3600)
    return f"{sign}{hours}:{rest // 60:02d}:{rest % 60:02d}"


def utc(time_ns: int) -> datetime:
    """A time of the program's time base (ns since the Unix epoch) as an aware UTC datetime."""
    return datetime.fromtimestamp(time_ns / 1e9, tz=UTC)


def time_span(first_ns: int, last_ns: int) -> str:
    """The span between two times in UTC, the date written once when both fall on one day."""
    first, last = utc(first_ns), utc(last_ns)
    end = f"{last:%H:%M}" if first.date() == last.date() else f"{last:%Y-%m-%d %H:%M}"
    return f"{first:%Y-%m-%d %H:%M}–{end} UTC"
