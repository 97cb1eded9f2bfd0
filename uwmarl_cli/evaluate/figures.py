"""Evaluation figures: error against budget per method with CI bands; one seed's maps side by side."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from uwmarl_cli.evaluate.statistics import median_ci
from uwmarl_cli.figures import new_figure

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from uwmarl_cli.evaluate.scenario import Scenario
    from uwmarl_cli.evaluate.stage import SeedResult


def rmse_vs_budget(results: pd.DataFrame, scenarios: Sequence[str], methods: Sequence[str]) -> Figure:
    """Median variability-map RMSE over seeds against the budget, one panel per scenario, 95 % CI bands."""
    fig = new_figure(max(6.5, 5.0 * len(scenarios)), 4.6)
    axes = fig.subplots(1, len(scenarios), squeeze=False)[0]
    for ax, name in zip(axes, scenarios, strict=True):
        rows = results[results["scenario"] == name]
        for method in methods:
            per = rows[rows["method"] == method].groupby("budget_factor")["variability_rmse"]
            factors = np.array(sorted(per.groups))
            stats = [median_ci(per.get_group(f).to_numpy(), 0) for f in factors]
            median = np.array([s.median for s in stats])
            (line,) = ax.plot(factors, median, marker="o", label=method)
            ax.fill_between(
                factors, [s.low for s in stats], [s.high for s in stats], color=line.get_color(), alpha=0.18
            )
        ax.set_xscale("log", base=2)
        ax.set_xticks(factors, [f"{f:g}×" for f in factors])
        ax.minorticks_off()
        ax.set_xlabel("mission time per vehicle (× the Phase-0 survey's)")
        ax.set_ylabel("variability-map RMSE (°C)")
        seeds = rows["seed"].nunique()
        ax.set_title(f"{name}: median over {seeds} seed(s), 95 % CI")
        ax.grid(True, alpha=0.3)
    axes[0].legend(fontsize="small")
    fig.suptitle("Variability-map error against mission time (same Phase-0 survey and estimator for all)")
    return fig


def maps_figure(scenario: Scenario, result: SeedResult, seed: int, factor: float) -> Figure:
    """The truth's variability, then each method's reconstruction with its samples, on one colour scale."""
    assert result.truth_std is not None and result.phase0_xy is not None
    panels = result.panels
    n = len(panels) + 1
    cols = min(n, 4)
    rows = -(-n // cols)
    fig = new_figure(4.2 * cols + 1.2, 3.9 * rows * max(0.5, scenario.height_m / scenario.width_m) + 1.0)
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    vmax = max(float(result.truth_std.max()), *(float(p.std_c.max()) for p in panels), 1e-9)
    extent = (-scenario.width_m / 2, scenario.width_m / 2, -scenario.height_m / 2, scenario.height_m / 2)
    images = [(result.truth_std, "truth", None)] + [(p.std_c, p.method, p) for p in panels]
    image = None
    for ax, (data, title, panel) in zip(axes, images, strict=False):
        image = ax.imshow(data, extent=extent, origin="lower", cmap="magma", vmin=0.0, vmax=vmax)
        if panel is not None:
            ax.plot(*result.phase0_xy, "o", ms=0.8, mew=0, color="#9ecae1", alpha=0.7)
            ax.plot(panel.x_m, panel.y_m, "o", ms=0.8, mew=0, color="#31a354", alpha=0.9)
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
        ax.set_title(title if panel is None else f"{title} (Phase 0 blue, mission green)")
        ax.set_xlabel("east of the centre (m)")
        ax.set_ylabel("north of the centre (m)")
    for ax in axes[n:]:
        ax.set_visible(False)
    assert image is not None
    fig.colorbar(image, ax=list(axes[:n]), label="variability: std of the fluctuation (°C)", shrink=0.8)
    fig.suptitle(f"{scenario.name}, seed {seed}, {factor:g}× the Phase-0 mission time: truth and reconstructions")
    return fig
