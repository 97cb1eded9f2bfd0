"""`summary.md`: per scenario and budget each method's ratio to the lawnmower with its CI, and verdicts."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from uwmarl_cli.evaluate.options import REFERENCE
from uwmarl_cli.evaluate.statistics import Interval, median_ci, verdict

if TYPE_CHECKING:
    import pandas as pd

#: The goal the product aims at: the default planner's variability RMSE at most this × the lawnmower's.
GOAL_RATIO = 0.7
#: Scenarios the planner default is chosen on.
FIELD_SCENARIOS = ("river-200m", "lake-500m")
METRIC = "variability_rmse"


@dataclass(frozen=True)
class Ratio:
    """A method's paired ratio to the reference on one metric at one scenario and budget."""

    scenario: str
    method: str
    budget_factor: float
    ratio: Interval
    verdict: str


def ratios(results: pd.DataFrame, metric: str = METRIC) -> list[Ratio]:
    """Per scenario, budget and method, the median over seeds of metric / the reference's (same seed), with CI."""
    out = []
    keys = ["scenario", "budget_factor", "seed"]
    reference = results[results["method"] == REFERENCE].set_index(keys)[metric]
    for (scenario, factor, method), rows in results.groupby(["scenario", "budget_factor", "method"], sort=True):
        if method == REFERENCE:
            continue
        paired = rows.set_index(keys)[metric] / reference.reindex(rows.set_index(keys).index)
        ci = median_ci(paired.to_numpy(), seed=0)
        out.append(Ratio(str(scenario), str(method), float(factor), ci, verdict(ci)))
    return out


def _ci(i: Interval, digits: int = 2) -> str:
    if i.n == 0 or not math.isfinite(i.median):
        return "n/a"
    return f"{i.median:.{digits}f} [{i.low:.{digits}f}–{i.high:.{digits}f}]"


def best_planner(found: list[Ratio], scenarios: Sequence[str], factor: float) -> tuple[str, float] | None:
    """The method (oracle excluded) with the lowest worst-case median ratio over `scenarios` at `factor`."""
    worst: dict[str, float] = {}
    for r in found:
        if r.scenario in scenarios and r.budget_factor == factor and r.method != "oracle":
            worst[r.method] = max(worst.get(r.method, -math.inf), r.ratio.median)
    if not worst or any(s not in {r.scenario for r in found} for s in scenarios):
        return None
    method = min(worst, key=lambda m: (worst[m], m))
    return method, worst[method]


def summary_markdown(results: pd.DataFrame, methods: Sequence[str], headline_factor: float) -> str:
    """The whole `summary.md`."""
    found = ratios(results)
    by_key = {(r.scenario, r.budget_factor, r.method): r for r in found}
    seeds = results.groupby("scenario")["seed"].nunique()
    others = [m for m in methods if m != REFERENCE]
    lines = [
        "# Evaluation: do the missions map the water better than a lawnmower?",
        "",
        "Every method starts from the same Phase-0 survey (flown, logged as tlogs, ingested and gridded by the",
        "pipeline), gets the same mission time per vehicle, and its samples go through the same estimator.",
        f"Ratios are the median over seeds of the method's {METRIC} divided by the lawnmower's on the same",
        "seed, with a bootstrap 95 % confidence interval; below 1 is better. Verdict: interval wholly below 1",
        "→ better, wholly above → worse, else no better.",
        "",
        "## Verdicts",
        "",
    ]
    for scenario in sorted(results["scenario"].unique()):
        for method in others:
            r = by_key.get((scenario, headline_factor, method))
            if r is not None:
                lines.append(
                    f"- {scenario}: {method} vs lawnmower at {headline_factor:g}× budget: "
                    f"variability RMSE ratio {_ci(r.ratio)} — {r.verdict}"
                )
    lines += ["", "## The goal: variability RMSE ≤ 0.7 × the lawnmower's on the river and the lake", ""]
    best = best_planner(found, FIELD_SCENARIOS, headline_factor)
    if best is None:
        lines.append(f"Not measured: the evaluation did not include {' and '.join(FIELD_SCENARIOS)}.")
    else:
        method, worst = best
        reached = "reaches" if worst <= GOAL_RATIO else "does not reach"
        lines.append(
            f"Best planner on {' and '.join(FIELD_SCENARIOS)} at {headline_factor:g}× budget (oracle excluded): "
            f"**{method}**, worst median ratio {worst:.2f}; it {reached} the goal of {GOAL_RATIO:g}."
        )
    for scenario in sorted(results["scenario"].unique()):
        rows = results[results["scenario"] == scenario]
        lines += ["", f"## {scenario} ({int(seeds[scenario])} seeds)", "", "Variability RMSE ratio to the lawnmower:", ""]
        lines += ["| budget | " + " | ".join(others) + " |", "|---" * (len(others) + 1) + "|"]
        for factor in sorted(rows["budget_factor"].unique()):
            cells = [_ci(by_key[(scenario, factor, m)].ratio) if (scenario, factor, m) in by_key else "n/a" for m in others]
            lines.append(f"| {factor:g}× | " + " | ".join(cells) + " |")
        lines += ["", "Medians over seeds [95 % CI] at each budget:", ""]
        metrics = [
            ("variability_rmse", "variability RMSE (°C)", 4),
            ("mean_rmse", "mean RMSE (°C)", 4),
            ("patch_rmse", "patch RMSE (°C)", 4),
            ("top_cell_recall", "top-10 % recall", 2),
            ("first_patch_s", "first sample in top patch (s)", 0),
            ("idle_s", "held after mission end (s, fleet)", 1),
        ]
        lines += ["| budget | method | " + " | ".join(t for _, t, _ in metrics) + " |"]
        lines += ["|---" * (len(metrics) + 2) + "|"]
        for factor in sorted(rows["budget_factor"].unique()):
            for method in methods:
                sel = rows[(rows["budget_factor"] == factor) & (rows["method"] == method)]
                cells = [_ci(median_ci(sel[c].to_numpy(np.float64), 0), d) for c, _, d in metrics]
                never = int(np.isnan(sel["first_patch_s"].to_numpy(np.float64)).sum())
                if never:
                    cells[4] += f" ({never} never)"
                lines.append(f"| {factor:g}× | {method} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
