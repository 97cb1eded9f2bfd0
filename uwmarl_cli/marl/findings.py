"""`findings.md`: each result the paper reports against our sweep, at the paper's settings, with a verdict.

A verdict is computed from the runs table, never written by hand: "reproduced", "not
reproduced" or "not testable here" (the runs it needs are not in the table). Steps are steps
to policy convergence (the greedy policy's next cell stops changing) unless a finding says
otherwise. Medians are censored: a run that never converged counts as "more than its steps",
so it moves a median up instead of leaving it; a median that is itself censored reads "> S".
Every interval is a bootstrap 95 % interval over seeds (seeds resampled with replacement, every
run of a drawn seed kept), and a control that changes the verdict is named in `depends`.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from uwmarl_cli.marl.params import PAPER_VISITS_HALF, RESCALED, T_MIN

if TYPE_CHECKING:
    import pandas as pd

    from uwmarl_cli.marl.options import SweepOptions
    from uwmarl_cli.marl.sweep import SweepResult

REPRODUCED = "reproduced"
NOT_REPRODUCED = "not reproduced"
NOT_TESTABLE = "not testable here"
#: Bootstrap resamples per interval; the generator is seeded, so findings.md is reproducible.
BOOTSTRAP = 300
#: The agent count the paper's curve flattens at.
KNEE_AGENTS = 20


@dataclass(frozen=True)
class Finding:
    """One claim of the paper, the setting it is tested at, what our runs show, the verdict and what it depends on."""

    claim: str
    ours: str
    verdict: str
    setting: str = ""
    depends: str = ""


def study_rows(table: pd.DataFrame, name: str, gamma: float | None = None) -> pd.DataFrame:
    """The rows of one study (a table from before studies existed is all main), at `gamma` if given."""
    if "study" not in table.columns:
        rows = table if name == "main" else table.iloc[:0]
    else:
        rows = table[table["study"] == name]
    if gamma is not None and "gamma" in rows.columns:
        rows = rows[rows["gamma"] == gamma]
    return rows


def censored(values: pd.Series) -> np.ndarray:
    """Steps as floats, a run that never converged (NA) as infinity: more than any step count."""
    return values.astype("Float64").fillna(np.inf).to_numpy(dtype=np.float64)


def censored_median(values: pd.Series) -> float:
    """The median of `censored(values)`, an actual run's value (inf when most never converged; NaN if empty)."""
    return _median(censored(values))


def _steps(value: float, limit: int) -> str:
    """A censored median as text: "> S" when it is more than the runs' S steps."""
    if np.isnan(value):
        return "n/a"
    return f"> {limit}" if np.isinf(value) else f"{value:.0f}"


#: A table's columns as numpy arrays: what bootstrap statistics read (resampling a DataFrame
#: hundreds of times costs seconds; indexing arrays does not).
Columns = dict[str, np.ndarray]


def columns(table: pd.DataFrame) -> Columns:
    """The table's columns as arrays: steps censored (NA → inf), other numbers and flags as floats (NA → NaN)."""
    from pandas.api.types import is_bool_dtype, is_numeric_dtype

    out = {}
    for name in table.columns:
        col = table[name]
        if name.endswith("_steps"):
            out[name] = censored(col)
        elif is_numeric_dtype(col) or is_bool_dtype(col):
            out[name] = col.astype("Float64").to_numpy(dtype=np.float64, na_value=np.nan)
        else:
            out[name] = col.to_numpy()
    return out


def by(
    cols: Columns, key: str, value: str, how: Callable[[np.ndarray], float] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The distinct values of `key` and, per value, `how` (default the censored median) of `value`."""
    keys = np.unique(cols[key])
    how = how or _median
    return keys, np.array([how(cols[value][cols[key] == k]) for k in keys])


def _median(x: np.ndarray) -> float:
    """The median of censored steps (an actual run's value; NaN if empty)."""
    return float(np.quantile(x, 0.5, method="inverted_cdf")) if x.size else float("nan")


def bootstrap(cols: Columns, stat: Callable[[Columns], float], n: int = BOOTSTRAP) -> tuple[float, float]:
    """The 95 % interval of `stat` over seeds resampled with replacement (NaN, NaN with under two seeds)."""
    seeds = np.unique(cols["seed"])
    if seeds.size < 2:
        return float("nan"), float("nan")
    rows = [np.flatnonzero(cols["seed"] == s) for s in seeds]
    rng = np.random.default_rng(0)
    values = []
    for _ in range(n):
        pick = np.concatenate([rows[j] for j in rng.integers(0, seeds.size, seeds.size)])
        values.append(stat({k: v[pick] for k, v in cols.items()}))
    finite = np.array(values)[~np.isnan(values)]
    if not finite.size:
        return float("nan"), float("nan")
    lo, hi = np.quantile(finite, [0.025, 0.975], method="inverted_cdf")
    return float(lo), float(hi)


def _ci(lo: float, hi: float, fmt: str = ".2f") -> str:
    return "CI n/a" if np.isnan(lo) else f"95 % CI {lo:{fmt}} … {hi:{fmt}}"


def average_ranks(values: np.ndarray) -> np.ndarray:
    """Ranks from 1, ties sharing their mean rank, as `scipy.stats.rankdata` gives them without its import
    time (a NaN is left unranked). Each rank is a whole or half number, so exact."""
    values = np.asarray(values, dtype=np.float64)
    ranks = np.full(values.shape, np.nan)
    ranked = ~np.isnan(values)
    kept = values[ranked]
    order = np.argsort(kept, kind="stable")
    ordered = kept[order]
    starts = np.flatnonzero(np.r_[True, ordered[1:] != ordered[:-1]])
    ends = np.r_[starts[1:], ordered.size]
    # Sorted positions starts..ends-1 hold one value: ranks starts+1..ends, whose mean is this.
    mean_rank = (starts + 1 + ends) / 2.0
    sorted_ranks = np.repeat(mean_rank, ends - starts)
    inverse = np.empty_like(sorted_ranks)
    inverse[order] = sorted_ranks
    ranks[ranked] = inverse
    return ranks


def _spearman(x: np.ndarray, y: np.ndarray) -> float:
    """Spearman ρ of two arrays (ranks handle censored infinities); NaN when either is flat."""
    if x.size < 2 or np.unique(x).size < 2 or np.unique(y).size < 2:
        return float("nan")
    return float(np.corrcoef(average_ranks(x), average_ranks(y))[0, 1])


def _faster(c: Columns, slow: str, fast: str, column: str) -> float:
    """Censored median of `column` on reward `slow` minus that on reward `fast` (inf − inf is NaN)."""
    a, b = _median(c[column][c["reward"] == slow]), _median(c[column][c["reward"] == fast])
    with np.errstate(invalid="ignore"):
        return float(a - b)


def _f1_expanded(table: pd.DataFrame, config: SweepOptions) -> Finding:
    """F1: one agent, value convergence, raw vs expanded, with the raw rescaled to the expanded span.

    When most runs' values never settle on either reward, policy convergence stands in, and the
    setting says so.
    """
    import pandas as pd

    claim = "Convergence is faster on the expanded variance than on the raw variance."
    main = study_rows(table, "main", config.ref_gamma)
    one = main[(main["agents"] == 1) & main["reward"].isin(["raw", "expanded"])]
    if one.empty or one["reward"].nunique() < 2:
        setting = "one agent, every (tHalf, aHalf) pair, value convergence"
        return Finding(claim, "the sweep has no one-agent runs on both rewards", NOT_TESTABLE, setting)
    steps, c = config.steps, columns(one)
    column, measure = "value_steps", "value convergence"
    if np.isnan(_faster(c, "raw", "expanded", column)):
        column, measure = "policy_steps", f"policy convergence (values never settle within {steps} steps)"
    setting = f"one agent, every (tHalf, aHalf) pair, {measure}"
    medians = {k: _median(c[column][c["reward"] == k]) for k in ("raw", "expanded")}
    lo, hi = bootstrap(c, lambda t: _faster(t, "raw", "expanded", column))
    diff = _faster(c, "raw", "expanded", column)
    ours = (
        f"median steps: raw {_steps(medians['raw'], steps)}, expanded {_steps(medians['expanded'], steps)}; "
        f"raw − expanded {'n/a' if np.isnan(diff) else '∞' if np.isinf(diff) else f'{diff:.0f}'} "
        f"({_ci(lo, hi, '.0f')})"
    )
    verdict = NOT_TESTABLE if np.isnan(diff) else (REPRODUCED if lo > 0 else NOT_REPRODUCED)
    control = study_rows(table, "rescaled raw", config.ref_gamma)
    depends = "no rescaled-raw control in the table"
    if not control.empty:
        paired = columns(pd.concat([one[one["reward"] == "expanded"], control]))
        c_lo, c_hi = bootstrap(paired, lambda t: _faster(t, RESCALED, "expanded", column))
        ours += f"; raw rescaled linearly to the expanded span: {_steps(_median(paired[column][paired['reward'] == RESCALED]), steps)}"
        depends = (
            "the control cannot tell (too few converged runs)"
            if np.isnan(c_lo)
            else f"the rescaled raw is slower than the expanded reward too ({_ci(c_lo, c_hi, '.0f')} steps): "
            "the √-exponential shape matters, not only the scale"
            if c_lo > 0
            else f"the rescaled raw is not slower than the expanded reward ({_ci(c_lo, c_hi, '.0f')} steps): "
            "what the expansion adds is scale against the fixed temperature range, not its √-exponential shape"
        )
    return Finding(claim, ours, verdict, setting, depends)


def _f2_half_lives(table: pd.DataFrame, config: SweepOptions) -> list[Finding]:
    """F2: one agent, lower half-lives need fewer steps — with the policy loss beside the steps."""
    main = study_rows(table, "main", config.ref_gamma)
    c = columns(main[(main["agents"] == 1) & (main["reward"] == "expanded")])
    out = []
    for x, label in (("t_half", "tHalf"), ("a_half", "aHalf")):
        claim = f"With one agent, a lower {label} needs fewer steps."
        setting = f"one agent, expanded reward, pooled over the other half-life, γ = {config.ref_gamma:g}"
        if np.unique(c[x]).size < 2:
            out.append(Finding(claim, f"the sweep has fewer than two {label} values", NOT_TESTABLE, setting))
            continue

        def rho(t: Columns, x: str = x) -> float:
            return _spearman(*by(t, x, "policy_steps"))

        lo, hi = bootstrap(c, rho)
        keys, medians = by(c, x, "policy_steps")
        _, loss = by(c, x, "policy_loss", np.median)
        _, share = by(c, x, "optimal_action_share", np.median)
        text = ", ".join(
            f"{k:g}: {_steps(v, config.steps)} steps, loss {lv:.3f}, {sv:.0%} optimal"
            for k, v, lv, sv in zip(keys, medians, loss, share, strict=True)
        )
        ours = f"median by {label}: {text}; Spearman ρ(half-life, steps) = {rho(c):.2f} ({_ci(lo, hi)})"
        loss_rho = _spearman(keys, loss)
        depends = (
            f"fewer steps at short {label} come with worse policies (ρ(half-life, loss) = {loss_rho:.2f}): "
            "those runs stop changing because α or T reached its floor, not because they learned"
            if loss_rho < 0
            else f"policy loss does not grow at short {label} (ρ(half-life, loss) = {loss_rho:.2f})"
        )
        out.append(Finding(claim, ours, REPRODUCED if lo > 0 else NOT_REPRODUCED, setting, depends))
    return out


def _agent_drops(c: Columns) -> tuple[float, float, np.ndarray, np.ndarray]:
    """(drop from the fewest agents to ~20, drop from ~20 to the most, agent counts, censored medians)."""
    keys, medians = by(c, "agents", "policy_steps")
    if keys.size < 3:
        return float("nan"), float("nan"), keys, medians
    knee = int(np.argmin(np.abs(keys - KNEE_AGENTS)))
    first, mid, last = medians[0], medians[knee], medians[-1]
    with np.errstate(invalid="ignore", divide="ignore"):
        early = 1.0 - mid / first if np.isfinite(first) else (1.0 if np.isfinite(mid) else float("nan"))
        late = 1.0 - last / mid if np.isfinite(mid) else (1.0 if np.isfinite(last) else float("nan"))
    return float(early), float(late), keys, medians


def _f3_verdict(c: Columns, steps: int) -> tuple[str, str]:
    """F3's verdict and numbers on one set of runs at the reference half-lives."""
    early, late, keys, medians = _agent_drops(c)
    if keys.size < 3:
        return NOT_TESTABLE, "fewer than three agent counts"
    lo, _ = bootstrap(c, lambda s: _agent_drops(s)[0])
    text = ", ".join(f"{k:g}: {_steps(v, steps)}" for k, v in zip(keys, medians, strict=True))
    ok = early >= 0.5 and lo > 0 and late < early / 2
    return (
        REPRODUCED if ok else NOT_REPRODUCED,
        f"median steps by agents {text}; drop to ~{KNEE_AGENTS} agents {early:.0%} (CI low {lo:.0%}), "
        f"after {late:.0%}",
    )


def _f3_agents(table: pd.DataFrame, config: SweepOptions) -> Finding:
    """F3: steps fall sharply from 1 to ~20 agents and little after; controls: decay per update, γ = 0.99."""
    claim = "Steps to convergence fall sharply from 1 to ~20 agents and little after."
    t_ref, a_ref = config.ref_t_half, config.ref_a_half
    setting = f"tHalf = {t_ref:g}, aHalf = {a_ref:g}, expanded reward, γ = {config.ref_gamma:g}"

    def at_ref(rows: pd.DataFrame) -> Columns:
        return columns(
            rows[(rows["t_half"] == t_ref) & (rows["a_half"] == a_ref) & (rows["reward"] == "expanded")]
        )

    main = at_ref(study_rows(table, "main", config.ref_gamma))
    verdict, ours = _f3_verdict(main, config.steps)
    if "action_steps" in main and main["seed"].size:
        keys, by_action = by(main, "agents", "action_steps")
        ours += "; by the action index (flips between equal moves counted): " + ", ".join(
            f"{k:g}: {_steps(v, config.steps)}" for k, v in zip(keys, by_action, strict=True)
        )
    controls = []
    for study, label in (("decay per update", "half-lives per agent update"), ("gamma 0.99", "γ = 0.99")):
        rows = at_ref(study_rows(table, study)) if "study" in table.columns else {}
        if rows and rows["seed"].size:
            v, numbers = _f3_verdict(rows, config.steps)
            controls.append(f"with {label}: {v} ({numbers})")
    return Finding(claim, ours, verdict, setting, "; ".join(controls) or "no controls in the table")


def _f4_visits(table: pd.DataFrame, config: SweepOptions) -> Finding:
    """F4: at tHalf = aHalf = 100, one agent's visits resemble the reward more than five agents' do."""

    claim = "With one agent the visit heatmap resembles the reward heatmap more than with five."
    half = PAPER_VISITS_HALF
    setting = f"tHalf = aHalf = {half:g}, expanded reward, per run"
    rows = study_rows(table, "paper visits")
    if "study" not in table.columns:
        rows = table[(table["t_half"] == half) & (table["a_half"] == half) & (table["reward"] == "expanded")]
    rows = rows[rows["agents"].isin([1, 5])]
    if rows["agents"].nunique() < 2 or "visit_reward_tv" not in rows.columns:
        return Finding(
            claim, "the sweep has no 1- and 5-agent runs at the paper's half-lives", NOT_TESTABLE, setting
        )
    c = columns(rows)

    def gap(t: Columns, column: str) -> float:
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return float(np.nanmean(t[column][t["agents"] == 1]) - np.nanmean(t[column][t["agents"] == 5]))

    pearson, tv = gap(c, "visit_reward_corr"), gap(c, "visit_reward_tv")
    p_lo, p_hi = bootstrap(c, lambda t: gap(t, "visit_reward_corr"))
    t_lo, t_hi = bootstrap(c, lambda t: gap(t, "visit_reward_tv"))
    means = (
        rows.astype({"visit_reward_corr": float, "visit_reward_tv": float})
        .groupby("agents")[["visit_reward_corr", "visit_reward_tv"]]
        .mean()
    )
    ours = (
        f"mean Pearson r of visits and reward: 1 agent {means.loc[1, 'visit_reward_corr']:.2f}, "
        f"5 agents {means.loc[5, 'visit_reward_corr']:.2f} (difference {pearson:.2f}, {_ci(p_lo, p_hi)}); "
        f"total-variation distance of the visit and reward distributions: 1 agent "
        f"{means.loc[1, 'visit_reward_tv']:.2f}, 5 agents {means.loc[5, 'visit_reward_tv']:.2f} "
        f"(difference {tv:.2f}, {_ci(t_lo, t_hi)})"
    )
    verdict = REPRODUCED if p_lo > 0 and t_hi < 0 else NOT_REPRODUCED
    depends = (
        "both measures agree"
        if (p_lo > 0) == (t_hi < 0)
        else "the two measures disagree: Pearson follows the single most visited cell, the distance every cell"
    )
    return Finding(claim, ours, verdict, setting, depends)


def _f5_t_half_50(table: pd.DataFrame, config: SweepOptions) -> Finding:
    """F5: with one agent at aHalf = 100, tHalf = 50 does not make the top-reward cell the most visited."""

    claim = "tHalf = 50 is bad: the most visited state is not the highest-variance one."
    a_half = PAPER_VISITS_HALF
    setting = f"one agent, aHalf = {a_half:g}, expanded reward"
    main = study_rows(table, "main", config.ref_gamma)
    rows = main[(main["agents"] == 1) & (main["a_half"] == a_half) & (main["reward"] == "expanded")]
    if not ((rows["t_half"] == 50).any() and (rows["t_half"] != 50).any()):
        return Finding(
            claim,
            f"the sweep has no one-agent runs at tHalf = 50 and others at aHalf = {a_half:g}",
            NOT_TESTABLE,
            setting,
        )
    c = columns(rows.astype({"most_visited_is_top_reward": float}))

    def hits(t: Columns) -> tuple[float, float]:
        hit = t["most_visited_is_top_reward"]
        fifty = t["t_half"] == 50
        return float(hit[fifty].mean()) if fifty.any() else float("nan"), float(hit[~fifty].mean())

    hit50, other = hits(c)
    lo, hi = bootstrap(c, lambda t: hits(t)[1] - hits(t)[0])
    ours = (
        f"most visited cell is the top-reward cell in {hit50:.0%} of runs at tHalf = 50 vs {other:.0%} at the "
        f"other tHalf values (difference {other - hit50:.0%}, {_ci(lo, hi, '.0%')})"
    )
    return Finding(claim, ours, REPRODUCED if hit50 < 0.5 and lo > 0 else NOT_REPRODUCED, setting)


def _f6_pick(table: pd.DataFrame, config: SweepOptions) -> Finding:
    """The paper's pick: fewer than 10 agents, half-lives around 200."""
    claim = "The paper's pick: fewer than 10 agents, aHalf and tHalf around 200."
    setting = "one agent for the half-lives; the reference half-lives for the agents"
    main = study_rows(table, "main", config.ref_gamma)
    one = main[(main["agents"] == 1) & (main["reward"] == "expanded")]
    if one.empty:
        return Finding(claim, "the sweep has no one-agent runs", NOT_TESTABLE, setting)
    grid = one.groupby(["t_half", "a_half"])["policy_steps"].apply(censored_median)
    loss = one.groupby(["t_half", "a_half"])["policy_loss"].median() if "policy_loss" in one else None
    best_t, best_a = grid.idxmin()
    at_ref = main[
        (main["t_half"] == config.ref_t_half)
        & (main["a_half"] == config.ref_a_half)
        & (main["reward"] == "expanded")
    ]
    _, _, keys, medians = _agent_drops(columns(at_ref))
    knee = _knee(keys, medians)
    near = all(100 <= v <= 500 for v in (best_t, best_a))
    quality = "" if loss is None else f", policy loss {loss[(best_t, best_a)]:.3f}"
    ours = (
        f"fastest one-agent pair: tHalf = {best_t:g}, aHalf = {best_a:g} ({_steps(grid.min(), config.steps)} "
        f"steps{quality}); more agents stop paying (< 10 % fewer steps per step up) from {knee} agent(s)"
    )
    ok = near and knee is not None and knee < 10
    return Finding(claim, ours, REPRODUCED if ok else NOT_REPRODUCED, setting)


def findings(table: pd.DataFrame, config: SweepOptions) -> list[Finding]:
    """Evaluate every finding of the paper on the sweep's table, each at its setting with its controls."""
    return [
        _f1_expanded(table, config),
        *_f2_half_lives(table, config),
        _f3_agents(table, config),
        _f4_visits(table, config),
        _f5_t_half_50(table, config),
        _f6_pick(table, config),
    ]


def _knee(keys: np.ndarray, medians: np.ndarray) -> int | None:
    """The first agent count after which the next count saves less than 10 % of the steps."""
    for j in range(keys.size - 1):
        if not medians[j + 1] < 0.9 * medians[j]:
            return int(keys[j])
    return int(keys[-1]) if keys.size else None


def verdict_lines(found: list[Finding]) -> tuple[str, ...]:
    """One line per finding: the verdict and the claim."""
    return tuple(f"{f.verdict}: {f.claim}" for f in found)


def findings_table(found: list[Finding]) -> list[str]:
    """The findings as one Markdown table: claim, setting, our numbers, verdict, what it depends on."""
    lines = [
        "| the paper reports | tested at | on this campaign | verdict | depends on |",
        "|---|---|---|---|---|",
    ]
    for f in found:
        cells = (f.claim, f.setting, f.ours, f"**{f.verdict}**", f.depends)
        lines.append("| " + " | ".join(c.replace("|", "/") for c in cells) + " |")
    return lines


def findings_markdown(result: SweepResult, config: SweepOptions) -> str:
    """The sweep's `findings.md`: setup, the findings table, context, and the comms cost if studied."""
    table = result.table
    never = int(table["policy_steps"].isna().sum())
    gammas = ", ".join(f"{g:g}" for g in config.gamma)
    lines = [
        "# Phase 1 findings: the paper's results on this campaign",
        "",
        f"{len(table)} runs of {config.steps} steps, {config.seeds} seeds per setting, γ = {gammas}, half-lives "
        f"per {config.decay_per}, unobserved cells paid {config.unobserved}; convergence window "
        f"{config.window} steps. {never} runs never converged: medians count them as more than "
        f'{config.steps} steps (censored), and a median shown as "> {config.steps}" means most of its runs '
        "never converged. Steps count iterations (every agent acts once per step); intervals are bootstrap "
        "95 % intervals over seeds. Policy loss is the greedy policy's mean shortfall from the optimal values "
        "(value iteration on the same map), as a share of their spread.",
        "",
        *findings_table(list(result.findings)),
        "",
    ]
    for f in result.findings:
        lines += [
            f"## {f.claim}",
            "",
            f"- Tested at: {f.setting}.",
            f"- Ours: {f.ours}.",
            f"- Verdict: **{f.verdict}**.",
        ]
        lines += [f"- Depends on: {f.depends}.", ""] if f.depends else [""]
    lines += _exploration_note(result.reward_spread)
    if result.comms_table is not None:
        lines += comms_cost(result.comms_table, config)
    return "\n".join(lines)


def comms_cost(table: pd.DataFrame, config: SweepOptions) -> list[str]:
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
