"""Phase-1 figures: Q/policy maps (paper Fig. 4a/b), visits vs reward (Fig. 6), parameter studies."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from uwmarl_cli.figures import new_figure
from uwmarl_cli.marl.params import ACTION_DCOL, ACTION_DROW

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

    from uwmarl_cli.grid import GridMaps, GridSpec
    from uwmarl_cli.marl.engine import BatchResult
    from uwmarl_cli.marl.options import SweepOptions
    from uwmarl_cli.marl.sweep import SweepResult
    from uwmarl_cli.marl.train import TrainResult


#: Unobserved cells: light grey and hatched, so they read as "no data" in greyscale too.
_UNOBSERVED = "#d9d9d9"


def cell_map(
    fig: Figure,
    ax: Axes,
    data: np.ndarray,
    spec: GridSpec,
    title: str,
    label: str,
    limits: tuple[float, float] | None = None,
    colorbar: bool = True,
) -> None:
    """Draw a (rows, cols) map on metre axes (row 0 at the north edge) with a labelled colour bar.

    NaN cells are unobserved: hatched grey. Compared panels pass the same `limits` so one colour
    means one value in all of them.
    """
    from matplotlib.patches import Rectangle

    width, height = spec.cols * spec.cell_width_m, spec.rows * spec.cell_height_m
    vmin, vmax = limits if limits is not None else (None, None)
    image = ax.imshow(
        np.ma.masked_invalid(data),
        extent=(0.0, width, 0.0, height),
        origin="upper",
        cmap="viridis",
        interpolation="nearest",
        vmin=vmin,
        vmax=vmax,
    )
    for row, col in zip(*np.nonzero(~np.isfinite(data)), strict=True):
        y = height - (row + 1) * spec.cell_height_m
        ax.add_patch(
            Rectangle(
                (col * spec.cell_width_m, y),
                spec.cell_width_m,
                spec.cell_height_m,
                facecolor=_UNOBSERVED,
                edgecolor="#808080",
                hatch="///",
                linewidth=0.0,
            )
        )
    if colorbar:
        fig.colorbar(image, ax=ax, label=label, shrink=0.8)
    ax.set_xlabel("east of the west edge (m)")
    ax.set_ylabel("north of the south edge (m)")
    ax.set_title(title)


def shared_limits(*maps: np.ndarray) -> tuple[float, float]:
    """One colour range covering every finite value of `maps` (0 … 1 if none)."""
    values = np.concatenate([m[np.isfinite(m)].ravel() for m in maps])
    if not values.size:
        return 0.0, 1.0
    lo, hi = float(values.min()), float(values.max())
    return (lo, hi) if hi > lo else (lo - 0.5, hi + 0.5)


def _policy_arrows(ax: Axes, policy: np.ndarray, spec: GridSpec, observed: np.ndarray) -> None:
    """Arrows of the greedy moves on observed cells; a dot where the greedy move runs into the edge (stay)."""
    rows, cols = np.indices(policy.shape)
    x = np.asarray((cols + 0.5) * spec.cell_width_m, dtype=np.float64)
    y = np.asarray((spec.rows - rows - 0.5) * spec.cell_height_m, dtype=np.float64)
    d_row, d_col = np.array(ACTION_DROW)[policy], np.array(ACTION_DCOL)[policy]
    stays = ~(
        (rows + d_row >= 0) & (rows + d_row < spec.rows) & (cols + d_col >= 0) & (cols + d_col < spec.cols)
    )
    moves = observed & ~stays
    dx = d_col * spec.cell_width_m * 0.35
    dy = -d_row * spec.cell_height_m * 0.35  # row − 1 is north, up the page
    ax.quiver(
        (x - dx / 2)[moves],
        (y - dy / 2)[moves],
        dx[moves],
        dy[moves],
        angles="xy",
        scale_units="xy",
        scale=1,
        color="white",
        edgecolor="black",
        linewidth=0.6,
        width=0.012,
        label="greedy move",
    )
    ax.scatter(
        x[observed & stays],
        y[observed & stays],
        s=40,
        c="white",
        edgecolors="black",
        zorder=3,
        label="stays put",
    )


def policy_figure(result: TrainResult) -> Figure:
    """max_a Q per cell with the greedy policy's arrows, at two moments, on one colour scale."""

    spec, config = result.maps.spec, result.config
    observed = np.asarray(result.maps.observed, dtype=bool)
    fig = new_figure(12.0, 5.6)
    snapshots = [(result.snapshot_step, result.snapshot_q), (config.steps, result.q)]
    values = [np.where(observed, q.max(axis=2), np.nan) for _, q in snapshots]
    limits = shared_limits(*values)
    axes = []
    for i, ((n, q), value) in enumerate(zip(snapshots, values, strict=True)):
        temperature, alpha = config.schedule_at(n - 1)
        ax = fig.add_subplot(1, 2, i + 1)
        axes.append(ax)
        cell_map(
            fig,
            ax,
            value,
            spec,
            f"after N = {n} steps\ntemperature T = {temperature:.3g}, learning rate α = {alpha:.3g}",
            "",
            limits,
            colorbar=False,
        )
        _policy_arrows(ax, q.argmax(axis=2), spec, observed)
    fig.colorbar(
        axes[-1].images[0], ax=axes, label=f"max Q over actions ({config.reward} reward units)", shrink=0.8
    )
    handles, labels = axes[-1].get_legend_handles_labels()
    fig.legend(
        handles, [*labels[:2]], loc="outside lower center", ncols=3, title="hatched: unobserved (no arrow)"
    )
    fig.suptitle(
        f"Greedy policy early and at the end: {config.agents} agent(s), tHalf = {config.t_half:g}, "
        f"aHalf = {config.a_half:g}, γ = {config.gamma:g}"
    )
    return fig


def visits_figure(result: TrainResult) -> Figure:
    """The visit-percentage heatmap beside the reward heatmap, with how alike they are and what the numbers mean."""
    spec, config = result.maps.spec, result.config
    fig = new_figure(12.0, 5.6)
    observed = np.isfinite(result.reward)
    share = np.where(observed, 100.0 * result.visits / result.visits.sum(), np.nan)
    cell_map(fig, fig.add_subplot(1, 2, 1), share, spec, "Visits (all agents)", "visits (% of all)")
    cell_map(
        fig,
        fig.add_subplot(1, 2, 2),
        result.reward,
        spec,
        f"{config.reward} reward",
        f"{config.reward} reward ({result.maps.variable} variance based)",
    )
    r, rho, tv = (
        result.visit_reward_correlation,
        result.visit_reward_rank_correlation,
        result.visit_reward_distance,
    )
    fig.suptitle(f"Where {config.agents} agent(s) spent {config.steps} steps, beside what each cell pays")
    fig.text(
        0.5,
        0.01,
        "Pearson r (linear; led by the most visited cells) = "
        + ("undefined" if r is None else f"{r:.2f}")
        + "; Spearman ρ (do cells rank alike by visits and reward?) = "
        + ("undefined" if rho is None else f"{rho:.2f}")
        + "; total-variation distance of the two distributions (0 = same, 1 = disjoint) = "
        + ("undefined" if tv is None else f"{tv:.2f}"),
        ha="center",
        va="bottom",
        fontsize="small",
        wrap=True,
    )
    fig.get_layout_engine().set(rect=(0.0, 0.06, 1.0, 0.94))  # type: ignore[union-attr, call-arg]
    return fig


def learning_curve_figure(result: TrainResult) -> Figure:
    """Mean reward collected per agent and step, smoothed, with the temperature and both convergence marks."""

    run, config = result.run, result.config
    curve = result.curve
    steps = np.arange(1, curve.size + 1)
    width = min(config.window, curve.size)
    smooth = np.convolve(curve, np.ones(width) / width, mode="valid")
    fig = new_figure(9.0, 5.0)
    ax = fig.add_subplot()
    ax.plot(steps, curve, linewidth=0.5, alpha=0.4, color="tab:blue", label="per step")
    ax.plot(steps[width - 1 :], smooth, linewidth=1.5, color="tab:blue", label=f"mean over {width} steps")
    marks = (
        (run.policy_steps[0], "k", "--", "policy converged: its last change of where a cell leads"),
        (run.action_steps[0], "tab:gray", ":", "action index converged (equal moves counted as changes)"),
    )
    for step, colour, style, label in marks:
        if step is not None:
            ax.axvline(step, color=colour, linestyle=style, linewidth=1, label=f"{label} (N = {step})")
    temp = ax.twinx()
    temp.plot(steps, [config.schedule_at(t)[0] for t in range(curve.size)], color="tab:red", linewidth=1)
    temp.set_yscale("log")
    temp.set_ylabel("temperature T (log scale)", color="tab:red")
    ax.set_xlabel("step (iteration)")
    ax.set_ylabel(f"mean {config.reward} reward per agent (reward units)")
    assert run.policy_loss is not None and run.optimal_action_share is not None
    ax.set_title(
        f"Learning curve, {config.agents} agent(s): final policy loss {run.policy_loss[0]:.3f}, "
        f"{run.optimal_action_share[0]:.0%} of cells on an optimal move"
    )
    fig.legend(loc="outside lower center", ncols=2, fontsize="small")
    fig.text(
        0.01,
        0.99,
        "After the policy converges it no longer changes where it leads, but the reward collected can still "
        "climb: T keeps falling, so the agents follow that policy more and more often.",
        ha="left",
        va="top",
        fontsize="x-small",
        wrap=True,
    )
    fig.get_layout_engine().set(rect=(0.0, 0.0, 1.0, 0.95))  # type: ignore[union-attr, call-arg]
    return fig


def steps_figure(
    table: pd.DataFrame,
    x: str,
    series: str,
    title: str,
    x_label: str,
    series_label: str,
    value: str = "policy_steps",
    y_label: str = "steps to policy convergence (censored median, IQR over seeds)",
    limit: float | None = None,
) -> Figure:
    """Censored median `value` vs `x`, one line per `series` value, IQR as whiskers, never-converged runs shown.

    A run that never converged counts as more than `limit` (the runs' steps; default the largest
    value seen); a median or quartile beyond it is drawn at the limit as an open triangle ▲, and
    each series' legend entry says how many of its runs never converged.
    """
    from uwmarl_cli.marl.findings import censored

    fig = new_figure(7.5, 5.6)
    ax = fig.add_subplot()
    if limit is not None:
        top = float(limit)
    else:
        seen = table[value].to_numpy(float)
        top = float(seen[~np.isnan(seen)].max(initial=1.0))
    keys = sorted(set(table[series]), key=lambda k: (isinstance(k, str), k))
    xs = sorted(set(table[x]))
    log = x != "agents" or max(xs) > 10
    for j, key in enumerate(keys):
        part = table[table[series] == key]
        at, med, q1, q3 = [], [], [], []
        for v in xs:
            c = censored(part.loc[part[x] == v, value])
            if c.size:
                at.append(v)
                lo, mid, hi = np.quantile(c, [0.25, 0.5, 0.75], method="inverted_cdf")
                med.append(min(mid, top))
                q1.append(min(lo, top))
                q3.append(min(hi, top))
        # Dodge the series sideways so their whiskers do not overlap.
        shift = (j - (len(keys) - 1) / 2) * 0.04
        xpos = np.array(at, dtype=float) * (10**shift if log else 1.0) + (0.0 if log else shift * 10)
        med_a = np.array(med)
        never = int(part[value].isna().sum())
        name = (
            f"{series_label} = {key:g}" if isinstance(key, int | float) else f"{key} {series_label}".strip()
        )
        label = f"{name} ({never} of {len(part)} run{'s' if len(part) != 1 else ''} never converged)"
        (line,) = ax.plot(xpos, med_a, marker="o", label=label)
        ax.vlines(xpos, q1, q3, color=line.get_color(), linewidth=1.5, alpha=0.8)
        over = med_a >= top
        if over.any():
            ax.plot(xpos[over], med_a[over], linestyle="none", marker="^", markersize=10, markerfacecolor="white",
                    markeredgecolor=line.get_color())  # fmt: skip
    ax.axhline(
        top,
        color="k",
        linewidth=0.8,
        linestyle=":",
        label=f"run length ({top:g} steps): ▲ = median never converged",
    )
    if log:
        ax.set_xscale("log")
    ax.set_xticks(xs, [f"{v:g}" for v in xs])
    ax.minorticks_off()
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.set_title(title)
    fig.legend(loc="outside lower center", ncols=2, fontsize="small")
    return fig


def visit_maps_figure(
    panels: Sequence[tuple[str, np.ndarray]], spec: GridSpec, title: str, reward: tuple[str, np.ndarray]
) -> Figure:
    """Visit-percentage heatmaps (mean over seeds) on one colour scale, then the reward map for comparison."""
    fig = new_figure(5.0 * (len(panels) + 1), 5.0)
    shares = [100.0 * visits / np.nansum(visits) for _, visits in panels]
    limits = shared_limits(*shares)
    axes = []
    for i, ((name, _), share) in enumerate(zip(panels, shares, strict=True)):
        ax = fig.add_subplot(1, len(panels) + 1, i + 1)
        axes.append(ax)
        cell_map(fig, ax, share, spec, name, "", limits, colorbar=False)
    if axes:
        fig.colorbar(
            axes[0].images[0], ax=axes, label="visits (% of all, one scale for every panel)", shrink=0.8
        )
    cell_map(
        fig,
        fig.add_subplot(1, len(panels) + 1, len(panels) + 1),
        reward[1],
        spec,
        reward[0],
        f"{reward[0]} (reward units)",
    )
    fig.suptitle(title)
    return fig


def sweep_figures(result: SweepResult, maps: GridMaps, config: SweepOptions) -> list[tuple[str, Figure]]:
    """The paper's parameter-study figures (Fig. 4c, 5a, 5b, 5c), raw vs expanded, visit heatmaps (main study)."""
    from uwmarl_cli.marl.findings import study_rows

    main = study_rows(result.table, "main", config.ref_gamma)
    visits_all = result.visits[main.index.to_numpy()]
    table = main.reset_index(drop=True)
    t_ref, a_ref = config.ref_t_half, config.ref_a_half
    expanded = table[table["reward"] == "expanded"]
    one = expanded[expanded["agents"] == 1]
    at_t = expanded[expanded["t_half"] == t_ref]
    at_a = expanded[expanded["a_half"] == a_ref]
    figures = [
        (
            "steps_vs_t_half_1_agent.png",
            steps_figure(
                one,
                "t_half",
                "a_half",
                "1 agent, expanded reward (Fig. 4c)",
                "tHalf (steps)",
                "aHalf",
                limit=config.steps,
            ),
        ),
        (
            "steps_vs_a_half_1_agent.png",
            steps_figure(
                one,
                "a_half",
                "t_half",
                "1 agent, expanded reward (Fig. 5a)",
                "aHalf (steps)",
                "tHalf",
                limit=config.steps,
            ),
        ),
        (
            "steps_vs_agents_by_a_half.png",
            steps_figure(
                at_t,
                "agents",
                "a_half",
                f"tHalf = {t_ref:g}, expanded reward (Fig. 5b)",
                "number of agents",
                "aHalf",
                limit=config.steps,
            ),
        ),
        (
            "steps_vs_agents_by_t_half.png",
            steps_figure(
                at_a,
                "agents",
                "t_half",
                f"aHalf = {a_ref:g}, expanded reward (Fig. 5c)",
                "number of agents",
                "tHalf",
                limit=config.steps,
            ),
        ),
    ]
    both = table[(table["t_half"] == t_ref) & (table["a_half"] == a_ref)]
    fig = steps_figure(
        both,
        "agents",
        "reward",
        f"Raw vs expanded reward, tHalf = {t_ref:g}, aHalf = {a_ref:g}",
        "number of agents",
        "reward",
        limit=config.steps,
    )
    figures.append(("steps_raw_vs_expanded.png", fig))

    def mean_visits(mask: pd.Series) -> np.ndarray:
        picked = visits_all[mask.to_numpy()]
        return picked.mean(axis=0) if len(picked) else np.full(visits_all.shape[1:], np.nan)

    ref = (table["reward"] == "expanded") & (table["t_half"] == t_ref)
    agents_panels = [
        (f"{k} agent(s)", mean_visits(ref & (table["a_half"] == a_ref) & (table["agents"] == k)))
        for k in (1, 5)
        if k in set(table["agents"])
    ]
    agents_title = f"Visits, tHalf = {t_ref:g}, aHalf = {a_ref:g} (mean over seeds)"
    paper = study_rows(result.table, "paper visits")
    if len(paper):  # the setting the visit finding is tested at
        agents_panels = [
            (f"{k} agent(s)", result.visits[paper.index[paper["agents"] == k].to_numpy()].mean(axis=0))
            for k in (1, 5)
        ]
        half = float(paper["t_half"].iloc[0])
        agents_title = f"Visits, tHalf = aHalf = {half:g}, the visit finding's setting (mean over seeds)"
    a_low = min(config.a_half)
    a_panels = [
        (f"aHalf = {a:g}", mean_visits(ref & (table["agents"] == 1) & (table["a_half"] == a)))
        for a in dict.fromkeys((a_low, a_ref))
    ]
    reward_panel = ("expanded reward", np.asarray(maps.reward_expanded, dtype=np.float64))
    figures.append(
        (
            "visits_1_vs_5_agents.png",
            visit_maps_figure(
                agents_panels,
                maps.spec,
                agents_title,
                reward_panel,
            ),
        )
    )
    figures.append(
        (
            "visits_low_vs_medium_a_half.png",
            visit_maps_figure(
                a_panels, maps.spec, f"Visits, 1 agent, tHalf = {t_ref:g} (mean over seeds)", reward_panel
            ),
        )
    )
    if result.comms_table is not None and result.example is not None:
        figures += comms_figures(result.comms_table, result.example, config)
    return figures


def comms_figures(table: pd.DataFrame, example: BatchResult, config: SweepOptions) -> list[tuple[str, Figure]]:
    """Steps and mission time to convergence vs surfacing interval and vs vehicles; one time breakdown."""
    where = f"tHalf = {config.ref_t_half:g}, aHalf = {config.ref_a_half:g}, expanded reward"
    minutes = table.assign(
        policy_min=table["policy_s"] / 60.0,
        setting=[
            "ideal" if c == "ideal" else (f"underwater every {e:g} s" if c == "underwater" else c)
            for c, e in zip(table["comms"], table["surface_every_s"], strict=True)
        ],
    )
    time_label = "mission time to policy convergence (min; median, IQR over seeds)"
    figures = [
        (
            "comms_steps_vs_agents.png",
            steps_figure(
                minutes, "agents", "setting", f"Comms: steps vs vehicles, {where}", "number of vehicles", ""
            ),
        ),
        (
            "comms_time_vs_agents.png",
            steps_figure(
                minutes,
                "agents",
                "setting",
                f"Comms: time vs vehicles, {where}",
                "number of vehicles",
                "",
                "policy_min",
                time_label,
            ),
        ),
    ]
    under = minutes[minutes["comms"] == "underwater"]
    if len(under):
        figures += [
            (
                "comms_steps_vs_interval.png",
                steps_figure(
                    under,
                    "surface_every_s",
                    "agents",
                    f"Underwater: steps vs surfacing interval, {where}",
                    "surfacing interval (s)",
                    "vehicles",
                ),
            ),
            (
                "comms_time_vs_interval.png",
                steps_figure(
                    under,
                    "surface_every_s",
                    "agents",
                    f"Underwater: time vs surfacing interval, {where}",
                    "surfacing interval (s)",
                    "vehicles",
                    "policy_min",
                    time_label,
                ),
            ),
        ]
    index = max(
        range(len(example.runs)),
        key=lambda i: (
            min(example.runs[i].agents, 5) == example.runs[i].agents,
            example.runs[i].agents,
            -example.runs[i].seed,
        ),
    )
    spec = example.runs[index]
    figures.append(
        (
            "time_breakdown.png",
            time_breakdown_figure(
                example, index, f"{spec.agents} vehicle(s), seed {spec.seed}, {example.steps} steps"
            ),
        )
    )
    return figures


def time_breakdown_figure(
    run: BatchResult, index: int, title: str, names: Sequence[str] | None = None
) -> Figure:
    """Per vehicle, stacked bars of moving, sampling, surfacing and channel time (minutes) of one run."""
    from uwmarl_cli.marl.comms import PARTS

    clock = run.clock
    agents = run.runs[index].agents
    labels = list(names) if names is not None else [f"agent {k + 1}" for k in range(agents)]
    minutes = clock.parts[index, :agents].astype(np.float64) / 60_000.0
    fig = new_figure(8.0, 2.2 + 0.4 * agents)
    ax = fig.add_subplot()
    left = np.zeros(agents)
    for p, part in enumerate(PARTS):
        ax.barh(labels, minutes[:, p], left=left, label=part)
        left += minutes[:, p]
    ax.set_xlim(0.0, max(float(left.max()), 1e-9) * 1.02)
    ax.invert_yaxis()
    ax.set_xlabel("mission time (min)")
    ax.set_ylabel("vehicle")
    comms = clock.comms
    detail = f", surfacing every {clock.period} cell(s)" if comms.mode == "underwater" else ""
    ax.set_title(f"Where the time goes: {comms.mode} comms{detail}\n{title}", fontsize="medium")
    fig.legend(loc="outside lower center", ncols=len(PARTS), fontsize="small")
    return fig
