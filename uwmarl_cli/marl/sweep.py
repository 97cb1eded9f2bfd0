"""The `sweep` stage: the paper's parameter studies over seeds, written to `CAMPAIGN/sweep/`.

Runs planned (both rewards, seeds 0 … N−1, random seeded start cells): with one agent every
(tHalf, aHalf) pair (Fig. 4c, 5a); with every other agent count the aHalf values at the
reference tHalf and the tHalf values at the reference aHalf (Fig. 5b, 5c). The reference is
the listed value closest to the paper's pick, 200.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from uwmarl_cli import layout, manifest
from uwmarl_cli._atomic import replace_dir, write_bytes, write_text
from uwmarl_cli.errors import ArtifactError, ConfigError
from uwmarl_cli.marl.comms import Comms
from uwmarl_cli.marl.engine import BatchResult, run_batch
from uwmarl_cli.marl.params import GAMMA, REWARD_KINDS, VALUE_TOL, WINDOW, RunSpec
from uwmarl_cli.marl.train import correlation, grid_inputs, grid_survey, require_current_grid, reward_map

if TYPE_CHECKING:
    import pandas as pd

    from uwmarl_cli.grid import GridMaps

TABLE = "runs"
COMMS_TABLE = "comms_runs"
VISITS = "visits.npy"
FINDINGS = "findings.md"
PAPER_PICK = 200.0


@dataclass(frozen=True)
class SweepConfig:
    """The grid of parameters and seeds a sweep runs (defaults: the paper's study, ≤ 60 s on 4 × 4)."""

    agents: tuple[int, ...] = (1, 2, 5, 10, 20, 50)
    a_half: tuple[float, ...] = (50.0, 100.0, 200.0, 500.0, 1000.0)
    t_half: tuple[float, ...] = (50.0, 100.0, 200.0, 500.0, 1000.0)
    seeds: int = 20
    steps: int = 5000
    gamma: float = GAMMA
    window: int = WINDOW
    value_tol: float = VALUE_TOL
    layer: int = 0
    jobs: int | None = None
    comms: str = "ideal"
    surface_every: tuple[float, ...] = ()  # underwater study, seconds; () = 1, 2, 5, 10, 20 survey slots

    def __post_init__(self) -> None:
        """Reject empty lists and counts, naming the parameter."""
        if not (self.agents and self.a_half and self.t_half):
            raise ConfigError("sweep: agents, a_half and t_half each need at least one value")
        if self.seeds < 1 or self.steps < 1:
            raise ConfigError(f"seeds = {self.seeds}, steps = {self.steps}: both must be >= 1")
        for every in self.surface_every or (None,):
            Comms(self.comms, every)

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, Any]) -> SweepConfig:
        """Rebuild the config a sweep recorded in its manifest's `parameters` (JSON lists → tuples)."""
        try:
            return cls(
                agents=tuple(int(v) for v in parameters["agents"]),
                a_half=tuple(float(v) for v in parameters["a_half"]),
                t_half=tuple(float(v) for v in parameters["t_half"]),
                seeds=int(parameters["seeds"]),
                steps=int(parameters["steps"]),
                gamma=float(parameters["gamma"]),
                window=int(parameters["window"]),
                value_tol=float(parameters["value_tol"]),
                layer=int(parameters["layer"]),
                comms=str(parameters.get("comms", "ideal")),
                surface_every=tuple(float(v) for v in parameters.get("surface_every", ())),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(
                f"sweep manifest parameters unreadable ({exc!r}); rerun `uwmarl sweep`"
            ) from None

    @property
    def ref_t_half(self) -> float:
        """The tHalf held fixed while other parameters vary."""
        return _closest(self.t_half, PAPER_PICK)

    @property
    def ref_a_half(self) -> float:
        """The aHalf held fixed while other parameters vary."""
        return _closest(self.a_half, PAPER_PICK)


@dataclass(frozen=True)
class SweepResult:
    """The tidy table (one row per run) and the verdict lines of `findings.md`."""

    table: pd.DataFrame
    visits: np.ndarray  # (runs, rows, cols), in table order
    verdicts: tuple[str, ...]
    reward_spread: dict[str, float]  # per reward kind: highest − lowest observed reward
    comms_table: pd.DataFrame | None  # the comms study (None for ideal): one row per run
    example: BatchResult | None  # one comms run (most agents ≤ 5, seed 0) for the time breakdown


def _closest(values: tuple[float, ...], target: float) -> float:
    return min(values, key=lambda v: (abs(v - target), v))


def planned_runs(config: SweepConfig) -> list[RunSpec]:
    """Every run of the sweep, in table order."""
    combos = []
    for agents in sorted(set(config.agents)):
        for t_half in sorted(set(config.t_half)):
            for a_half in sorted(set(config.a_half)):
                if agents == 1 or t_half == config.ref_t_half or a_half == config.ref_a_half:
                    combos.append((agents, t_half, a_half))
    return [
        RunSpec(agents=k, t_half=t, a_half=a, seed=seed, reward=kind, gamma=config.gamma)
        for kind in REWARD_KINDS
        for k, t, a in combos
        for seed in range(config.seeds)
    ]


def run_sweep(
    maps: GridMaps, config: SweepConfig, progress: Callable[[int], None] | None = None
) -> SweepResult:
    """Run every planned run on `maps` and tabulate steps to convergence and visit measures."""
    from uwmarl_cli.marl.findings import verdicts

    runs = planned_runs(config)
    rewards = {kind: reward_map(maps, kind) for kind in REWARD_KINDS}
    common: dict[str, Any] = {
        "window": config.window,
        "value_tol": config.value_tol,
        "jobs": config.jobs,
        "survey": grid_survey(maps.spec),
    }
    batch = run_batch(rewards, runs, config.steps, progress=progress, comms=Comms(config.comms), **common)
    table = _table(batch, rewards, config)
    visits = batch.visits.reshape(len(runs), maps.spec.rows, maps.spec.cols)
    spread = {
        kind: float(np.nanmax(r) - np.nanmin(r)) if np.isfinite(r).any() else 0.0
        for kind, r in rewards.items()
    }
    comms_table, example = (None, None) if config.comms == "ideal" else _comms_study(rewards, config, common)
    return SweepResult(table, visits, verdicts(table, config), spread, comms_table, example)


def study_intervals(config: SweepConfig, slot_s: float) -> tuple[float | None, ...]:
    """The surfacing intervals of the comms study (None: the mode has none)."""
    if config.comms != "underwater":
        return (None,)
    return config.surface_every or tuple(k * slot_s for k in (1, 2, 5, 10, 20))


def _comms_study(
    rewards: dict[str, np.ndarray], config: SweepConfig, common: dict[str, Any]
) -> tuple[pd.DataFrame, BatchResult]:
    """At the reference half-lives and expanded reward: every agent count and seed, ideal and each interval."""
    import pandas as pd

    runs = [
        RunSpec(agents=k, t_half=config.ref_t_half, a_half=config.ref_a_half, seed=seed, gamma=config.gamma)
        for k in sorted(set(config.agents))
        for seed in range(config.seeds)
    ]
    settings: list[Comms] = [Comms("ideal")]
    settings += [Comms(config.comms, every) for every in study_intervals(config, common["survey"].slot_s)]
    frames, example = [], None
    for comms in settings:
        batch = run_batch({"expanded": rewards["expanded"]}, runs, config.steps, comms=comms, **common)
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


def _table(batch: BatchResult, rewards: dict[str, np.ndarray], config: SweepConfig) -> pd.DataFrame:
    import pandas as pd

    top_reward = {k: int(np.nanargmax(r)) if np.isfinite(r).any() else -1 for k, r in rewards.items()}
    records = []
    for i, spec in enumerate(batch.runs):
        visits = batch.visits[i]
        reward = rewards[spec.reward].ravel()
        records.append(
            {
                "reward": spec.reward,
                "agents": spec.agents,
                "t_half": spec.t_half,
                "a_half": spec.a_half,
                "gamma": spec.gamma,
                "seed": spec.seed,
                "steps": config.steps,
                "policy_steps": batch.policy_steps[i],
                "value_steps": batch.value_steps[i],
                "policy_last_change": batch.policy_last_change[i],
                "mission_s": batch.clock.mission_s(i),
                "policy_s": batch.clock.policy_s(i),
                "most_visited_cell": int(visits.argmax()),
                "most_visited_is_top_reward": int(visits.argmax()) == top_reward[spec.reward],
                "visit_reward_corr": correlation(visits, reward),
                "visit_reward_rank_corr": correlation(visits, reward, rank=True),
            }
        )
    table = pd.DataFrame.from_records(records)
    for column in ("policy_steps", "value_steps"):
        table[column] = table[column].astype("Int64")  # NA where a run never converged
    for column in ("visit_reward_corr", "visit_reward_rank_corr", "policy_s"):
        table[column] = table[column].astype("Float64")  # NA where flat, or (time) never converged
    return table


def expected_manifest(campaign: Path, config: SweepConfig) -> dict[str, Any]:
    """The manifest `sweep` records for `config` on the campaign's current grid.

    A run reuses `CAMPAIGN/sweep/` exactly when its manifest equals this.
    """
    params = {k: v for k, v in asdict(config).items() if k != "jobs"}  # threads do not change results
    return manifest.build("sweep", params, grid_inputs(campaign), base=campaign)


def sweep(campaign: Path, config: SweepConfig, progress: Callable[[int], None] | None = None) -> SweepResult:
    """Sweep on `CAMPAIGN/grid/` and write `CAMPAIGN/sweep/` (runs table, figures, findings.md)."""
    from uwmarl_cli.figures import save_png
    from uwmarl_cli.grid import load_grid
    from uwmarl_cli.marl.figures import sweep_figures
    from uwmarl_cli.marl.findings import findings_markdown

    maps = load_grid(campaign, config.layer)
    require_current_grid(campaign)
    result = run_sweep(maps, config, progress)
    stage = expected_manifest(campaign, config)
    with replace_dir(campaign / layout.SWEEP_DIR) as out:
        buf = io.BytesIO()
        result.table.to_parquet(buf, index=False)
        write_bytes(out / f"{TABLE}.parquet", buf.getvalue())
        write_text(out / f"{TABLE}.csv", result.table.to_csv(index=False, na_rep="NA"))
        buf = io.BytesIO()
        np.save(buf, result.visits, allow_pickle=False)
        write_bytes(out / VISITS, buf.getvalue())
        for name, fig in sweep_figures(result, maps, config):
            save_png(fig, out / name)
        if result.comms_table is not None:
            buf = io.BytesIO()
            result.comms_table.to_parquet(buf, index=False)
            write_bytes(out / f"{COMMS_TABLE}.parquet", buf.getvalue())
            write_text(out / f"{COMMS_TABLE}.csv", result.comms_table.to_csv(index=False, na_rep="NA"))
        write_text(out / FINDINGS, findings_markdown(result, config))
        manifest.seal(out, stage)
    return result
