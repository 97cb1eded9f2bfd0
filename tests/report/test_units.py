"""Numbers as the report and the terminal print them: one rounding rule per unit."""

from __future__ import annotations

import math

import pytest

from uwmarl_cli.units import cell_size, duration, metres, number, percent, time_span, watt_hours


@pytest.mark.parametrize(
    ("value", "text"),
    [(24937.2, "24937"), (3068, "3068"), (41.776, "41.78"), (0.0136157, "0.01362"), (0.0012379, "0.001238"),
     (999.96, "1000"), (2.5, "2.5"), (0.0, "0"), (-0.348476, "-0.3485"), (3.2e-6, "3.200e-06"),
     (None, "–"), (math.nan, "–"), (math.inf, "–")],
)  # fmt: skip
def test_numbers_keep_four_significant_digits_without_exponents_in_the_usual_range(
    value: float | None, text: str
) -> None:
    assert number(value) == text


@pytest.mark.parametrize(
    ("seconds", "text"),
    [(41.776, "0:00:42"), (24937.2, "6:55:37"), (3599.6, "1:00:00"), (0, "0:00:00"), (-90, "−0:01:30")],
)
def test_durations_read_as_hours_minutes_seconds(seconds: float, text: str) -> None:
    assert duration(seconds) == text


def test_lengths_energies_and_percentages_round_by_magnitude() -> None:
    assert [metres(v) for v in (2.0028, 16.946, 538.4)] == ["2.00 m", "16.9 m", "538 m"]
    assert cell_size(2.002835, 2.004215) == "2.00 m × 2.00 m"
    assert [watt_hours(v) for v in (1.1604, 178.488)] == ["1.2 Wh", "178 Wh"]
    assert [percent(v) for v in (0.65, 87.0)] == ["0.7 %", "87 %"]


def test_a_time_span_writes_the_date_once_within_a_day() -> None:
    start = 1563285600038608000  # 2019-07-16 14:00:00 UTC
    assert time_span(start, start + 341 * 10**9) == "2019-07-16 14:00–14:05 UTC"
    assert time_span(start, start + 86400 * 10**9) == "2019-07-16 14:00–2019-07-17 14:00 UTC"


def test_a_negative_zero_or_a_length_that_rounds_to_zero_has_no_minus_sign() -> None:
    assert metres(-0.0) == "0.00 m"
    assert metres(-0.001) == "0.00 m"
    assert metres(-1.5) == "-1.50 m"
