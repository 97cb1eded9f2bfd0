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
    from uwmarl_cli.marl.sweep import SweepConfig, SweepResult
    from uwmarl_cli.marl.train import TrainResult


def cell_map(fig: Figure, ax: Axes, data: np.ndarray, spec: GridSpec, title: str, label: str) -> None:
    """Draw a (rows, cols) map on metre axes (row 0 at the north edge) with a labelled colour bar."""
    width, height = spec.cols * spec.cell_width_m, spec.rows * spec.cell_height_m
    ax.set_facecolor("#d9d9d9")  # unobserved (NaN) cells show as grey
    image = ax.imshow(
        np.ma.masked_invalid(data),
        extent=(0.0, width, 0.0, height),
        origin="upper",
        cmap="magma",
        interpolation="nearest",
    )
    fig.colorbar(image, ax=ax, label=label, shrink=0.8)
    ax.set_xlabel("east of the west edge (m)")
    ax.set_ylabel("north of the south edge (m)")
    ax.set_title(title)


def _policy_arrows(ax: Axes, policy: np.ndarray, spec: GridSpec) -> None:
    rows, cols = np.indices(policy.shape)
    x = (cols + 0.5) * spec.cell_width_m
    y = (spec.rows - rows - 0.5) * spec.cell_height_m
    dx = np.array(ACTION_DCOL)[policy] * spec.cell_width_m * 0.35
    dy = -np.array(ACTION_DROW)[policy] * spec.cell_height_m * 0.35  # row − 1 is north, up the page
    ax.quiver(
        x - dx / 2, y - dy / 2, dx, dy, angles="xy", scale_units="xy", scale=1, color="#00c0ff", width=0.012
    )


def policy_figure(result: TrainResult) -> Figure:
    """max_a Q per cell with the greedy policy's arrows, at two moments, annotated with N, T and A."""
    from uwmarl_cli.marl.train import schedule_at

    spec, config = result.maps.spec, result.config
    fig = new_figure(12.0, 5.0)
    snapshots = [(result.snapshot_step, result.snapshot_q), (config.steps, result.q)]
    for i, (n, q) in enumerate(snapshots):
        temperature, alpha = schedule_at(config, n - 1)
        ax = fig.add_subplot(1, 2, i + 1)
        cell_map(
            fig,
            ax,
            q.max(axis=2),
            spec,
            f"N = {n}, T = {temperature:.3g}, A = {alpha:.3g}",
            f"max Q ({config.reward} reward units)",
        )
        _policy_arrows(ax, q.argmax(axis=2), spec)
    fig.suptitle(
        f"Greedy policy, {config.agents} agent(s), tHalf = {config.t_half:g}, aHalf = {config.a_half:g}, "
        f"γ = {config.gamma:g}"
    )
    return fig


def visits_figure(result: TrainResult) -> Figure:
    """The visit-percentage heatmap beside the reward heatmap, with their correlation."""
    spec, config = result.maps.spec, result.config
    fig = new_figure(12.0, 5.0)
    share = 100.0 * result.visits / result.visits.sum()
    cell_map(fig, fig.add_subplot(1, 2, 1), share, spec, "Visits (all agents)", "visits (% of all)")
    cell_map(
        fig,
        fig.add_subplot(1, 2, 2),
        result.reward,
        spec,
        f"{config.reward} reward",
        f"{config.reward} reward ({result.maps.variable} variance based)",
    )
    r, rho = result.visit_reward_correlation, result.visit_reward_rank_correlation
    fig.suptitle(
        f"{config.agents} agent(s), {config.steps} steps: correlation of visits and reward "
        + ("undefined" if r is None or rho is None else f"Pearson r = {r:.2f}, Spearman ρ = {rho:.2f}")
    )
    return fig


def learning_curve_figure(result: TrainResult) -> Figure:
    """Mean reward collected per agent and step, raw and smoothed over the convergence window."""
    curve = result.curve
    steps = np.arange(1, curve.size + 1)
    width = min(result.config.window, curve.size)
    smooth = np.convolve(curve, np.ones(width) / width, mode="valid")
    fig = new_figure(8.0, 4.5)
    ax = fig.add_subplot()
    ax.plot(steps, curve, linewidth=0.5, alpha=0.4, label="per step")
    ax.plot(steps[width - 1 :], smooth, linewidth=1.5, label=f"mean over {width} steps")
    converged = result.run.policy_steps[0]
    if converged is not None:
        ax.axvline(
            converged, color="k", linestyle="--", linewidth=1, label=f"policy converged (N = {converged})"
        )
    ax.set_xlabel("step (iteration)")
    ax.set_ylabel(f"mean {result.config.reward} reward per agent (reward units)")
    ax.set_title(f"Learning curve, {result.config.agents} agent(s)")
    ax.legend(loc="best")
    return fig


def steps_figure(
    table: pd.DataFrame,
    x: str,
    series: str,
    title: str,
    x_label: str,
    series_label: str,
    value: str = "policy_steps",
    y_label: str = "steps to policy convergence (median, IQR over seeds)",
) -> Figure:
    """Median `value` (steps to policy convergence) vs `x`, one line per `series` value, IQR shaded over seeds.

    Runs that never converged are left out of the median and counted in the legend.
    """
    fig = new_figure(7.5, 5.0)
    ax = fig.add_subplot()
    for key, part in table.groupby(series, sort=True):
        stats = _spread(part, x, value)
        never = int(part[value].isna().sum())
        name = f"{series_label} = {key:g}" if isinstance(key, int | float) else f"{key} {series_label}"
        label = name + (f" ({never} runs never converged)" if never else "")
        (line,) = ax.plot(stats.index, stats["median"], marker="o", label=label)
        ax.fill_between(stats.index, stats["q1"], stats["q3"], color=line.get_color(), alpha=0.2)
    if table[value].notna().any():
        ax.set_xscale("log" if x != "agents" or table[x].max() > 10 else "linear")
        ticks = sorted(set(table[x]))
        ax.set_xticks(ticks, [f"{v:g}" for v in ticks])
        ax.minorticks_off()
    else:
        ax.text(0.5, 0.5, "no run converged", transform=ax.transAxes, ha="center")
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.set_title(title)
    ax.legend(fontsize="small")
    return fig


def _spread(part: pd.DataFrame, x: str, value: str) -> pd.DataFrame:
    kept = part.dropna(subset=[value])
    grouped = kept[value].astype(float).groupby(kept[x])
    return grouped.agg(median="median", q1=lambda v: v.quantile(0.25), q3=lambda v: v.quantile(0.75))


def visit_maps_figure(
    panels: Sequence[tuple[str, np.ndarray]], spec: GridSpec, title: str, reward: tuple[str, np.ndarray]
) -> Figure:
    """Visit-percentage heatmaps (mean over seeds), one per panel, then the reward map for comparison."""
    fig = new_figure(5.5 * (len(panels) + 1), 5.0)
    for i, (name, visits) in enumerate(panels):
        share = 100.0 * visits / np.nansum(visits)
        cell_map(fig, fig.add_subplot(1, len(panels) + 1, i + 1), share, spec, name, "visits (% of all)")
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


def sweep_figures(result: SweepResult, maps: GridMaps, config: SweepConfig) -> list[tuple[str, Figure]]:
    """The paper's parameter-study figures (Fig. 4c, 5a, 5b, 5c), raw vs expanded, visit heatmaps."""
    table = result.table
    t_ref, a_ref = config.ref_t_half, config.ref_a_half
    expanded = table[table["reward"] == "expanded"]
    one = expanded[expanded["agents"] == 1]
    at_t = expanded[expanded["t_half"] == t_ref]
    at_a = expanded[expanded["a_half"] == a_ref]
    figures = [
        (
            "steps_vs_t_half_1_agent.png",
            steps_figure(
                one, "t_half", "a_half", "1 agent, expanded reward (Fig. 4c)", "tHalf (steps)", "aHalf"
            ),
        ),
        (
            "steps_vs_a_half_1_agent.png",
            steps_figure(
                one, "a_half", "t_half", "1 agent, expanded reward (Fig. 5a)", "aHalf (steps)", "tHalf"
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
    )
    figures.append(("steps_raw_vs_expanded.png", fig))

    def mean_visits(mask: pd.Series) -> np.ndarray:
        picked = result.visits[mask.to_numpy()]
        return picked.mean(axis=0) if len(picked) else np.full(result.visits.shape[1:], np.nan)

    ref = (table["reward"] == "expanded") & (table["t_half"] == t_ref)
    agents_panels = [
        (f"{k} agent(s)", mean_visits(ref & (table["a_half"] == a_ref) & (table["agents"] == k)))
        for k in (1, 5)
        if k in set(table["agents"])
    ]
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
                f"Visits, tHalf = {t_ref:g}, aHalf = {a_ref:g} (mean over seeds)",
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


def comms_figures(table: pd.DataFrame, example: BatchResult, config: SweepConfig) -> list[tuple[str, Figure]]:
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
    labels = list(names) if names is not None else [f"agent {k}" for k in range(agents)]
    minutes = clock.parts[index, :agents].astype(np.float64) / 60_000.0
    fig = new_figure(8.0, 1.5 + 0.45 * agents)
    ax = fig.add_subplot()
    left = np.zeros(agents)
    for p, part in enumerate(PARTS):
        ax.barh(labels, minutes[:, p], left=left, label=part)
        left += minutes[:, p]
    ax.invert_yaxis()
    ax.set_xlabel("mission time (min)")
    ax.set_ylabel("vehicle")
    comms = clock.comms
    detail = f", surfacing every {clock.period} cell(s)" if comms.mode == "underwater" else ""
    ax.set_title(f"Where the time goes: {comms.mode} comms{detail}; {title}")
    ax.legend(loc="lower right", fontsize="small")
    return fig
