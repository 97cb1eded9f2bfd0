"""`findings.md`: each result the paper reports (DESIGN §6) against our sweep, with a verdict.

A verdict is computed from the runs table, never written by hand: "reproduced", "not
reproduced on this data" or "mixed". Steps are steps to policy convergence; medians leave out
runs that never converged, and every count of those is reported.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from uwmarl_cli.marl.params import T_MIN

if TYPE_CHECKING:
    import pandas as pd

    from uwmarl_cli.marl.sweep import SweepConfig, SweepResult

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced on this data"
MIXED = "mixed"


@dataclass(frozen=True)
class Finding:
    """One claim of the paper, what our runs show, and the verdict."""

    claim: str
    ours: str
    verdict: str


def _median(table: pd.DataFrame) -> float:
    """Median steps over converged runs (NaN if none converged)."""
    steps = table["policy_steps"].dropna()
    return float(steps.median()) if len(steps) else float("nan")


def _trend(table: pd.DataFrame, x: str) -> tuple[float, str]:
    """Spearman ρ of median steps against `x`, and the medians as text."""
    medians = table.dropna(subset=["policy_steps"]).groupby(x)["policy_steps"].median().astype(float)
    text = ", ".join(f"{k:g}: {v:.0f}" for k, v in medians.items())
    if len(medians) < 2 or medians.nunique() < 2:
        return float("nan"), text
    rho = float(medians.index.to_series().rank().corr(medians.rank()))
    return rho, text


def _by_sign(value: float, strong: float) -> str:
    """Reproduced when `value` ≥ `strong`, not reproduced when ≤ 0 (or undefined), mixed between."""
    if not np.isfinite(value) or value <= 0:
        return NOT_REPRODUCED
    return REPRODUCED if value >= strong else MIXED


def findings(table: pd.DataFrame, config: SweepConfig) -> list[Finding]:
    """Evaluate every finding of DESIGN §6 on the sweep's table."""
    t_ref, a_ref = config.ref_t_half, config.ref_a_half
    at_ref = table[(table["t_half"] == t_ref) & (table["a_half"] == a_ref)]
    expanded = table[table["reward"] == "expanded"]
    one = expanded[expanded["agents"] == 1]
    out = []

    raw, exp_ = (
        table[table["reward"] == k].set_index(["agents", "t_half", "a_half", "seed"])["policy_steps"]
        for k in ("raw", "expanded")
    )
    paired = (exp_ - raw).dropna()
    share = float((paired < 0).mean()) if len(paired) else float("nan")
    m_raw, m_exp = _median(table[table["reward"] == "raw"]), _median(expanded)
    faster = m_exp < m_raw
    out.append(
        Finding(
            "Convergence is faster on the expanded variance than on the raw variance.",
            f"median steps expanded {m_exp:.0f} vs raw {m_raw:.0f}; expanded faster in {share:.0%} of "
            f"{len(paired)} paired runs (same agents, half-lives, seed)",
            REPRODUCED if faster and share > 0.5 else (MIXED if faster or share > 0.5 else NOT_REPRODUCED),
        )
    )

    for x, label in (("t_half", "tHalf"), ("a_half", "aHalf")):
        rho, text = _trend(one, x)
        out.append(
            Finding(
                f"With one agent, a lower {label} needs fewer steps.",
                f"one agent, expanded reward, median steps by {label} (pooled over the other half-life): {text}; "
                f"Spearman ρ = {rho:.2f}",
                _by_sign(rho, 0.7),
            )
        )

    by_agents = at_ref[at_ref["reward"] == "expanded"].dropna(subset=["policy_steps"])
    medians = by_agents.groupby("agents")["policy_steps"].median().astype(float)
    text = ", ".join(f"{k}: {v:.0f}" for k, v in medians.items())
    if len(medians) >= 3:
        knee = min(medians.index, key=lambda k: (abs(k - 20), k))
        first, mid, last = medians.iloc[0], medians[knee], medians.iloc[-1]
        early_drop, late_drop = 1 - mid / first, 1 - last / mid
        ours = (
            f"tHalf = {t_ref:g}, aHalf = {a_ref:g}, expanded reward, median steps by agents: {text}; "
            f"drop {medians.index[0]}→{knee}: {early_drop:.0%}, {knee}→{medians.index[-1]}: {late_drop:.0%}"
        )
        verdict = (
            REPRODUCED
            if early_drop >= 0.5 and late_drop < early_drop / 2
            else MIXED
            if early_drop > 0
            else NOT_REPRODUCED
        )
    else:
        ours, verdict = f"too few agent counts to judge ({text})", MIXED
    out.append(
        Finding("Steps to convergence fall sharply from 1 to ~20 agents and little after.", ours, verdict)
    )

    ref_expanded = at_ref[at_ref["reward"] == "expanded"].groupby("agents")
    pearson = ref_expanded["visit_reward_corr"].mean()
    spearman = ref_expanded["visit_reward_rank_corr"].mean()
    claim = "With one agent the visit heatmap resembles the reward heatmap more than with five."
    if 1 in pearson.index and 5 in pearson.index:
        more = [float(c[1]) > float(c[5]) for c in (pearson, spearman)]
        out.append(
            Finding(
                claim,
                f"mean correlation of visits and reward over seeds (tHalf = {t_ref:g}, aHalf = {a_ref:g}): "
                f"Pearson 1 agent {pearson[1]:.2f} vs 5 agents {pearson[5]:.2f}; "
                f"Spearman (rank) 1 agent {spearman[1]:.2f} vs 5 agents {spearman[5]:.2f}",
                REPRODUCED if all(more) else (MIXED if any(more) else NOT_REPRODUCED),
            )
        )
    else:
        out.append(Finding(claim, "the sweep has no 1- or 5-agent runs", MIXED))

    fifty = expanded[(expanded["t_half"] == 50) & (expanded["a_half"] == a_ref)]
    ref = expanded[(expanded["t_half"] == t_ref) & (expanded["a_half"] == a_ref)]
    if len(fifty) and t_ref != 50:
        hit50, hit_ref = (
            float(fifty["most_visited_is_top_reward"].mean()),
            float(ref["most_visited_is_top_reward"].mean()),
        )
        out.append(
            Finding(
                "tHalf = 50 is bad: the most visited state is not the highest-variance one.",
                f"most visited cell is the top-reward cell in {hit50:.0%} of runs at tHalf = 50 "
                f"vs {hit_ref:.0%} at tHalf = {t_ref:g} (aHalf = {a_ref:g}, all agent counts)",
                REPRODUCED
                if hit50 < 0.5 and hit50 < hit_ref
                else (MIXED if hit50 < hit_ref else NOT_REPRODUCED),
            )
        )
    else:
        out.append(
            Finding(
                "tHalf = 50 is bad: the most visited state is not the highest-variance one.",
                "the sweep has no tHalf = 50 runs",
                MIXED,
            )
        )

    grid_one = one.dropna(subset=["policy_steps"]).groupby(["t_half", "a_half"])["policy_steps"].median()
    best_t, best_a = grid_one.idxmin() if len(grid_one) else (float("nan"), float("nan"))
    knee_agents = _knee(medians)
    near = all(100 <= v <= 500 for v in (best_t, best_a))
    out.append(
        Finding(
            "The paper's pick: fewer than 10 agents, aHalf and tHalf around 200.",
            f"fastest one-agent pair: tHalf = {best_t:g}, aHalf = {best_a:g} ({grid_one.min():.0f} steps); "
            f"more agents stop paying (< 10 % fewer steps per step up) from {knee_agents} agent(s)",
            REPRODUCED
            if near and knee_agents is not None and knee_agents < 10
            else (MIXED if near or (knee_agents is not None and knee_agents < 10) else NOT_REPRODUCED),
        )
    )
    return out


def _knee(medians: pd.Series) -> int | None:
    """The first agent count after which the next count saves less than 10 % of the steps."""
    counts = list(medians.index)
    for here, nxt in itertools.pairwise(counts):
        if medians[nxt] > 0.9 * medians[here]:
            return int(here)
    return int(counts[-1]) if counts else None


def verdicts(table: pd.DataFrame, config: SweepConfig) -> tuple[str, ...]:
    """One line per finding: the verdict and the claim."""
    return tuple(f"{f.verdict}: {f.claim}" for f in findings(table, config))


def findings_markdown(result: SweepResult, config: SweepConfig) -> str:
    """The sweep's `findings.md`: setup, each finding with our numbers and its verdict."""
    table = result.table
    never = int(table["policy_steps"].isna().sum())
    lines = [
        "# Phase 1 findings: the paper's results on this campaign",
        "",
        f"{len(table)} runs of {config.steps} steps, {config.seeds} seeds per setting, γ = {config.gamma:g}, "
        f"policy convergence window {config.window} steps. {never} runs never converged; they are left out "
        "of the medians. Steps count iterations (every agent acts once per step).",
        "",
    ]
    lines += _exploration_note(result.reward_spread)
    for f in findings(table, config):
        lines += [f"## {f.claim}", "", f"- Ours: {f.ours}.", f"- Verdict: **{f.verdict}**.", ""]
    if result.comms_table is not None:
        lines += comms_cost(result.comms_table, config)
    return "\n".join(lines)


def comms_cost(table: pd.DataFrame, config: SweepConfig) -> list[str]:
    """What the communication constraint costs: per setting and vehicle count, against ideal."""
    lines = [
        f"## What the communication constraint ({config.comms}) costs on this data",
        "",
        f"tHalf = {config.ref_t_half:g}, aHalf = {config.ref_a_half:g}, expanded reward, {config.seeds} seeds per "
        "row; medians over the runs that converged. Time is mission time to policy convergence; the channel "
        "share is the part of all vehicles' time spent surfacing or on the radio.",
        "",
        "| setting | vehicles | median steps | median time (min) | vs ideal | channel share | never converged |",
        "|---|---|---|---|---|---|---|",
    ]
    ideal = (
        table[table["comms"] == "ideal"].astype({"policy_s": float}).groupby("agents")["policy_s"].median()
    )
    for (mode, every), part in table.groupby(["comms", "surface_every_s"], dropna=False, sort=False):
        name = (
            "ideal"
            if mode == "ideal"
            else (f"underwater every {every:g} s" if mode == "underwater" else mode)
        )
        for agents, runs in part.groupby("agents"):
            steps = runs["policy_steps"].dropna().astype(float)
            minutes = runs["policy_s"].dropna().astype(float) / 60.0
            base = float(ideal.get(agents, float("nan")))
            ratio = float(minutes.median()) * 60.0 / base if len(minutes) and base > 0 else float("nan")
            lines.append(
                f"| {name} | {agents} | {steps.median() if len(steps) else float('nan'):.0f} | "
                f"{minutes.median() if len(minutes) else float('nan'):.1f} | {ratio:.2f} × | "
                f"{runs['channel_share'].mean():.0%} | {int(runs['policy_steps'].isna().sum())} |"
            )
    return [*lines, ""]


def _exploration_note(spread: dict[str, float]) -> list[str]:
    """How far Boltzmann exploration can ever exploit each reward: its Q spread against T_min."""
    lines = ["## Context: reward scale against the temperature", ""]
    for kind, width in sorted(spread.items()):
        lines.append(
            f"- {kind}: rewards span {width:.3g} (highest − lowest observed cell), i.e. {width / T_MIN:.3g} × "
            f"T_min = {T_MIN:g}. Boltzmann exploration only favours the better actions once T falls to "
            "about this span; below ~1 it stays close to uniformly random for the whole run."
        )
    return [*lines, ""]
