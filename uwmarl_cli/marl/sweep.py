"""The `sweep` stage: the paper's parameter studies over seeds, written to `CAMPAIGN/sweep/`.

Runs planned (seeds 0 … N−1, random seeded start cells), study "main", at every listed γ and
both rewards: with one agent every (tHalf, aHalf) pair (Fig. 4c, 5a); with every other agent
count the aHalf values at the reference tHalf and the tHalf values at the reference aHalf
(Fig. 5b, 5c). The reference is the listed value closest to the paper's pick, 200. Then the
controls the findings need, at the first γ and expanded reward unless said: the one-agent pairs
on the raw variance rescaled to the expanded span (`RESCALED`); every agent count at the
reference half-lives with half-lives counted in agent updates, and at γ = 0.99; one and five
agents at the paper's tHalf = aHalf = 100.
"""

from __future__ import annotations

import functools
import io
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from uwmarl_cli import layout, manifest
from uwmarl_cli._atomic import replace_dir, write_bytes, write_text
from uwmarl_cli.cluster import Cluster, connect, map_chunks, split_chunks
from uwmarl_cli.manifest import Manifest
from uwmarl_cli.marl.engine import BatchResult, concat_batches, run_batch
from uwmarl_cli.marl.options import (
    CONTROL_GAMMA,
    GAMMA_CONTROL,
    MAIN,
    PAPER_VISITS,
    RESCALED_CONTROL,
    UPDATE_CONTROL,
    Comms,
    CommsMode,
    SweepOptions,
)
from uwmarl_cli.marl.params import (
    PAPER_VISITS_HALF,
    RESCALED,
    REWARD_KINDS,
    DecayUnit,
    RunSpec,
)
from uwmarl_cli.marl.train import (
    correlation,
    grid_survey,
    reward_map,
    tv_distance,
)

if TYPE_CHECKING:
    import pandas as pd

    from uwmarl_cli.grid import GridMaps
    from uwmarl_cli.marl.findings import Finding

TABLE = "runs"
COMMS_TABLE = "comms_runs"
VISITS = "visits.npy"
FINDINGS = "findings.md"
#: What one agent-step of the engine takes on one core, to size a cluster's chunks of runs.
AGENT_STEP_S = 1.5e-7


@dataclass(frozen=True)
class SweepResult:
    """The tidy table (one row per run), the findings and their verdict lines."""

    table: pd.DataFrame
    visits: np.ndarray  # (runs, rows, cols), in table order
    verdicts: tuple[str, ...]
    reward_spread: dict[str, float]  # per reward kind: highest − lowest observed reward
    comms_table: pd.DataFrame | None  # the comms study (None for ideal): one row per run
    example: BatchResult | None  # one comms run (most agents ≤ 5, seed 0) for the time breakdown
    findings: tuple[Finding, ...] = ()


def planned_runs(config: SweepOptions) -> list[RunSpec]:
    """Every run of the sweep, in table order (`planned_studies` names each one's study)."""
    return [spec for spec, _ in _planned(config)]


def planned_studies(config: SweepOptions) -> list[str]:
    """The study of every planned run, in table order."""
    return [study for _, study in _planned(config)]


def _planned(config: SweepOptions) -> list[tuple[RunSpec, str]]:
    """Every run of the sweep with the study it belongs to: the main one first, then the controls."""
    g0, decay = config.ref_gamma, config.decay_per
    seeds = range(config.seeds)
    out = [
        (RunSpec(agents=k, t_half=t, a_half=a, seed=seed, reward=kind, gamma=g, decay_per=decay), MAIN)
        for g in config.gamma
        for kind in REWARD_KINDS
        for k, t, a in config.main_combos()
        for seed in seeds
    ]
    out += [
        (
            RunSpec(agents=1, t_half=t, a_half=a, seed=seed, reward=RESCALED, gamma=g0, decay_per=decay),
            RESCALED_CONTROL,
        )
        for t in sorted(set(config.t_half))
        for a in sorted(set(config.a_half))
        for seed in seeds
    ]
    t_ref, a_ref = config.ref_t_half, config.ref_a_half
    controls: tuple[tuple[str, float, DecayUnit], ...] = (
        (UPDATE_CONTROL, g0, DecayUnit.UPDATE),
        (GAMMA_CONTROL, CONTROL_GAMMA, decay),
    )
    for study, gamma, per in controls:
        out += [
            (RunSpec(agents=k, t_half=t_ref, a_half=a_ref, seed=seed, gamma=gamma, decay_per=per), study)
            for k in sorted(set(config.agents))
            for seed in seeds
        ]
    half = PAPER_VISITS_HALF
    out += [
        (RunSpec(agents=k, t_half=half, a_half=half, seed=seed, gamma=g0, decay_per=decay), PAPER_VISITS)
        for k in (1, 5)
        for seed in seeds
    ]
    return out


def rescaled_raw(raw: np.ndarray, expanded: np.ndarray) -> np.ndarray:
    """The raw reward mapped linearly onto the expanded reward's observed range (NaN stays NaN)."""
    if not np.isfinite(raw).any():
        return raw
    lo, hi = float(np.nanmin(raw)), float(np.nanmax(raw))
    e_lo, e_hi = float(np.nanmin(expanded)), float(np.nanmax(expanded))
    if hi == lo:
        return np.where(np.isfinite(raw), e_lo, np.nan)
    return e_lo + (raw - lo) * ((e_hi - e_lo) / (hi - lo))


def run_sweep(
    maps: GridMaps, config: SweepOptions, progress: Callable[[int], None] | None = None
) -> SweepResult:
    """Run every planned run on `maps` (here, or in chunks on `config.scheduler`) and tabulate convergence and visits."""
    with connect(config.scheduler) as cluster:
        return _run_sweep(maps, config, progress, cluster)


def _run_sweep(
    maps: GridMaps, config: SweepOptions, progress: Callable[[int], None] | None, cluster: Cluster | None
) -> SweepResult:
    from uwmarl_cli.marl.findings import findings, verdict_lines

    planned = _planned(config)
    runs = [spec for spec, _ in planned]
    rewards: dict[str, np.ndarray] = {kind: reward_map(maps, kind) for kind in REWARD_KINDS}
    rewards[RESCALED] = rescaled_raw(rewards["raw"], rewards["expanded"])
    common: dict[str, Any] = {
        "window": config.window,
        "value_tol": config.value_tol,
        "survey": grid_survey(maps.spec),
        "unobserved": config.unobserved,
    }
    batch = _batch(rewards, runs, config, common, Comms(config.comms), cluster, progress)
    table = _table(batch, rewards, config, [study for _, study in planned])
    visits = batch.visits.reshape(len(runs), maps.spec.rows, maps.spec.cols)
    spread = {
        kind: float(np.nanmax(r) - np.nanmin(r)) if np.isfinite(r).any() else 0.0
        for kind, r in rewards.items()
    }
    comms_table, example = (
        (None, None) if config.comms == "ideal" else _comms_study(rewards, config, common, cluster)
    )
    found = findings(table, config)
    return SweepResult(table, visits, verdict_lines(found), spread, comms_table, example, tuple(found))


def _batch(
    rewards: dict[str, np.ndarray],
    runs: list[RunSpec],
    config: SweepOptions,
    common: dict[str, Any],
    comms: Comms,
    cluster: Cluster | None,
    progress: Callable[[int], None] | None = None,
) -> BatchResult:
    """One batch of `runs` here on `config.jobs` threads, or chunks of it on `cluster` joined in order."""
    if cluster is None:
        return run_batch(
            rewards, runs, config.steps, jobs=config.jobs, progress=progress, comms=comms, **common
        )
    run_s = AGENT_STEP_S * config.steps * sum(spec.agents for spec in runs) / len(runs)
    chunks = split_chunks(runs, cluster.cores, run_s)
    # No `jobs`: a chunk runs on its worker's one core.
    learn = functools.partial(run_batch, rewards, steps=config.steps, comms=comms, **common)

    def finished(index: int) -> None:
        if progress is not None:
            progress(len(chunks[index]))

    return concat_batches(map_chunks(learn, chunks, cluster=cluster, progress=finished))


def study_intervals(config: SweepOptions, slot_s: float) -> tuple[float | None, ...]:
    """The surfacing intervals of the comms study (None: the mode has none)."""
    if config.comms != "underwater":
        return (None,)
    return config.surface_every or tuple(k * slot_s for k in (1, 2, 5, 10, 20))


def _comms_study(
    rewards: dict[str, np.ndarray], config: SweepOptions, common: dict[str, Any], cluster: Cluster | None
) -> tuple[pd.DataFrame, BatchResult]:
    """At the reference half-lives and expanded reward: every agent count and seed, ideal and each interval."""
    import pandas as pd

    runs = [
        RunSpec(
            agents=k,
            t_half=config.ref_t_half,
            a_half=config.ref_a_half,
            seed=seed,
            gamma=config.ref_gamma,
            decay_per=config.decay_per,
        )
        for k in sorted(set(config.agents))
        for seed in range(config.seeds)
    ]
    settings: list[Comms] = [Comms(CommsMode.IDEAL)]
    settings += [Comms(config.comms, every) for every in study_intervals(config, common["survey"].slot_s)]
    frames, example = [], None
    for comms in settings:
        batch = _batch({"expanded": rewards["expanded"]}, runs, config, common, comms, cluster)
        clock = batch.clock
        frames.append(
            pd.DataFrame(
                {
                    "comms": comms.mode,
                    "surface_every_s": np.nan
                    if comms.mode != "underwater"
                    else common["survey"].slot_s * clock.period,
                    "agents": [spec.agents for spec in runs],
                    "seed": [spec.seed for spec in runs],
                    "policy_steps": pd.array(batch.policy_steps, dtype="Int64"),
                    "mission_s": [clock.mission_s(i) for i in range(len(runs))],
                    "policy_s": pd.array([clock.policy_s(i) for i in range(len(runs))], dtype="Float64"),
                    "channel_share": [
                        float(clock.parts[i, :, 2:].sum() / clock.parts[i].sum()) for i in range(len(runs))
                    ],
                    "surfacings": clock.surfacings,
                    "collisions": clock.collisions,
                }
            )
        )
        if example is None and comms.mode != "ideal":
            example = batch
    assert example is not None
    return pd.concat(frames, ignore_index=True), example


def _table(
    batch: BatchResult, rewards: dict[str, np.ndarray], config: SweepOptions, studies: list[str]
) -> pd.DataFrame:
    import pandas as pd

    top_reward = {k: int(np.nanargmax(r)) if np.isfinite(r).any() else -1 for k, r in rewards.items()}
    assert batch.policy_loss is not None and batch.optimal_action_share is not None
    records = []
    for i, spec in enumerate(batch.runs):
        visits = batch.visits[i]
        reward = rewards[spec.reward].ravel()
        records.append(
            {
                "study": studies[i],
                "reward": spec.reward,
                "agents": spec.agents,
                "t_half": spec.t_half,
                "a_half": spec.a_half,
                "gamma": spec.gamma,
                "decay_per": spec.decay_per,
                "seed": spec.seed,
                "steps": config.steps,
                "policy_steps": batch.policy_steps[i],
                "value_steps": batch.value_steps[i],
                "action_steps": batch.action_steps[i],
                "policy_last_change": batch.policy_last_change[i],
                "action_last_change": batch.action_last_change[i],
                "policy_loss": float(batch.policy_loss[i]),
                "optimal_action_share": float(batch.optimal_action_share[i]),
                "mission_s": batch.clock.mission_s(i),
                "policy_s": batch.clock.policy_s(i),
                "most_visited_cell": int(visits.argmax()),
                "most_visited_is_top_reward": int(visits.argmax()) == top_reward[spec.reward],
                "visit_reward_corr": correlation(visits, reward),
                "visit_reward_rank_corr": correlation(visits, reward, rank=True),
                "visit_reward_tv": tv_distance(visits, reward),
            }
        )
    table = pd.DataFrame.from_records(records)
    for column in ("policy_steps", "value_steps", "action_steps"):
        table[column] = table[column].astype("Int64")  # NA where a run never converged
    for column in ("visit_reward_corr", "visit_reward_rank_corr", "visit_reward_tv", "policy_s"):
        table[column] = table[column].astype("Float64")  # NA where flat, or (time) never converged
    return table


def expected_manifest(campaign: Path, config: SweepOptions) -> Manifest:
    """The manifest `sweep` records for `config` on the campaign's current grid.

    A run reuses `CAMPAIGN/sweep/` exactly when its manifest equals this.
    """
    from uwmarl_cli.grid import grid_inputs

    # Threads do not change results, and allowing long work is no part of what was computed.
    params = {k: v for k, v in asdict(config).items() if k not in ("jobs", "allow_long", "scheduler")}
    return manifest.build("sweep", params, grid_inputs(campaign), base=campaign)


@dataclass(frozen=True)
class SweepComputed:
    """What the sweep stage computed, ready to write: the study, its configuration, the maps it ran on
    and its manifest."""

    result: SweepResult
    config: SweepOptions
    maps: GridMaps
    manifest: Manifest


def compute(campaign: Path, config: SweepOptions, progress: Callable[[int], None] | None = None) -> SweepComputed:
    """Sweep on `CAMPAIGN/grid/` (here, or on `config.scheduler`), writing nothing.

    Where the runs ran is no part of the result: the scheduler is recorded nowhere, like `jobs`.
    """
    from uwmarl_cli.grid import load_grid, require_current_grid

    maps = load_grid(campaign, config.layer)
    require_current_grid(campaign)
    result = run_sweep(maps, config, progress)
    return SweepComputed(result, config, maps, expected_manifest(campaign, config))


def write(folder: Path, computed: SweepComputed) -> None:
    """Write `computed` into `folder` (replaced whole): the runs' table, visits, figures and findings.md."""
    from uwmarl_cli.figures import save_png
    from uwmarl_cli.marl.figures import sweep_figures
    from uwmarl_cli.marl.findings import findings_markdown

    result = computed.result
    with replace_dir(folder) as out:
        buf = io.BytesIO()
        result.table.to_parquet(buf, index=False)
        write_bytes(out / f"{TABLE}.parquet", buf.getvalue())
        write_text(out / f"{TABLE}.csv", result.table.to_csv(index=False, na_rep="NA"))
        buf = io.BytesIO()
        np.save(buf, result.visits, allow_pickle=False)
        write_bytes(out / VISITS, buf.getvalue())
        for name, fig in sweep_figures(result, computed.maps, computed.config):
            save_png(fig, out / name)
        if result.comms_table is not None:
            buf = io.BytesIO()
            result.comms_table.to_parquet(buf, index=False)
            write_bytes(out / f"{COMMS_TABLE}.parquet", buf.getvalue())
            write_text(out / f"{COMMS_TABLE}.csv", result.comms_table.to_csv(index=False, na_rep="NA"))
        write_text(out / FINDINGS, findings_markdown(result, computed.config))
        manifest.seal(out, computed.manifest)


def sweep(
    campaign: Path,
    config: SweepOptions,
    progress: Callable[[int], None] | None = None,
) -> SweepResult:
    """Sweep on `CAMPAIGN/grid/` and write `CAMPAIGN/sweep/` (table, figures, findings.md): `compute`, then `write`."""
    computed = compute(campaign, config, progress)
    write(campaign / layout.SWEEP_DIR, computed)
    return computed.result
