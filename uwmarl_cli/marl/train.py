"""The `train` stage: one Phase-1 run on the campaign's reward map, written to `CAMPAIGN/train/`."""

from __future__ import annotations

import io
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from uwmarl_cli import layout, manifest
from uwmarl_cli._atomic import replace_dir, write_bytes, write_text
from uwmarl_cli._fields import decode_record, read_fields
from uwmarl_cli.errors import ArtifactError, ConfigError, InputError, OptionError
from uwmarl_cli.marl.comms import PARTS, Survey
from uwmarl_cli.marl.engine import BatchResult, random_starts, run_batch
from uwmarl_cli.marl.options import TrainOptions
from uwmarl_cli.marl.params import (
    ACTIONS,
    RunSpec,
)

if TYPE_CHECKING:
    from uwmarl_cli.grid import GridMaps, GridSpec

Q_TABLE = "q_table.npy"
ACTIONS_FILE = "actions.npy"
CELLS = "cells.parquet"
CONVERGENCE = "convergence.json"
HINT = "rerun `uwmarl train`"
CURVE = "learning_curve.csv"


@dataclass(frozen=True)
class TrainResult:
    """One learned run on a reward map, in grid shape (row 0 north, column 0 west)."""

    config: TrainOptions
    maps: GridMaps
    run: BatchResult
    snapshot_step: int  # the early policy snapshot: after a tenth of the run
    snapshot_q: np.ndarray  # (rows, cols, 4) Q after `snapshot_step` steps
    curve: np.ndarray  # (steps,) mean reward collected per agent
    actions: np.ndarray  # (steps, agents) int8 action of each agent at each step

    @property
    def q(self) -> np.ndarray:
        """Q after the last step, (rows, cols, 4) in action order Left, Right, Up, Down."""
        return self.run.q[0].reshape(self.maps.spec.rows, self.maps.spec.cols, 4)

    @property
    def policy(self) -> np.ndarray:
        """The greedy action per cell after the last step (ties to the lowest index)."""
        return self.run.policy[0].reshape(self.maps.spec.rows, self.maps.spec.cols)

    @property
    def visits(self) -> np.ndarray:
        """Visits per cell, all agents together."""
        return self.run.visits[0].reshape(self.maps.spec.rows, self.maps.spec.cols)

    @property
    def reward(self) -> np.ndarray:
        """The reward map the run learned on (NaN where unobserved)."""
        return reward_map(self.maps, self.config.reward)

    @property
    def visit_reward_correlation(self) -> float | None:
        """Pearson correlation of visit share and reward over observed cells (None if undefined)."""
        return correlation(self.visits, self.reward)

    @property
    def visit_reward_rank_correlation(self) -> float | None:
        """Spearman (rank) correlation of visits and reward over observed cells (None if undefined)."""
        return correlation(self.visits, self.reward, rank=True)

    @property
    def visit_reward_distance(self) -> float | None:
        """Total-variation distance of the visit and reward distributions over observed cells."""
        return tv_distance(self.visits, self.reward)


def reward_map(maps: GridMaps, kind: str) -> np.ndarray:
    """Return the raw (variance) or expanded (100 ** sqrt variance) reward grid of `maps`."""
    return np.asarray(maps.reward_raw if kind == "raw" else maps.reward_expanded, dtype=np.float64)


def correlation(visits: np.ndarray, reward: np.ndarray, rank: bool = False) -> float | None:
    """Pearson r (of ranks, i.e. Spearman, if `rank`) of visits and reward over cells with a finite
    reward; None when either is flat.

    Pearson is dominated by the single most visited cell; ranks say whether the order of the
    cells by visits follows their order by reward (the paper's "resembles").
    """
    from uwmarl_cli.marl.findings import average_ranks

    mask = np.isfinite(reward)
    v, r = visits[mask].astype(np.float64), reward[mask]
    if v.size < 2 or np.ptp(v) == 0 or np.ptp(r) == 0:
        return None
    if rank:
        v, r = average_ranks(v), average_ranks(r)
    return float(np.corrcoef(v, r)[0, 1])


def tv_distance(visits: np.ndarray, reward: np.ndarray) -> float | None:
    """Half the L1 distance between visit shares and reward shares over cells with a finite reward.

    0 when agents spend their time exactly in proportion to what cells pay, 1 when they spend
    it all where nothing is paid; None when nothing was visited or nothing pays.
    """
    mask = np.isfinite(reward)
    v, r = visits[mask].astype(np.float64), np.clip(reward[mask], 0.0, None)
    if v.sum() == 0 or r.sum() == 0:
        return None
    return float(0.5 * np.abs(v / v.sum() - r / r.sum()).sum())


def parse_cells(text: str, spec: GridSpec) -> tuple[int, ...]:
    """Parse "R,C;R,C" into flat cell indices of `spec`, refusing cells off the grid."""
    cells = []
    for part in text.split(";"):
        try:
            row, col = (int(v) for v in part.split(","))
        except ValueError:
            raise ConfigError(f"start {text!r}: write cells as R,C;R,C (e.g. 0,0;3,3)") from None
        if not (0 <= row < spec.rows and 0 <= col < spec.cols):
            raise ConfigError(f"start cell {row},{col} is off the {spec.rows} × {spec.cols} grid")
        cells.append(row * spec.cols + col)
    return tuple(cells)


def log_starts(samples_path: Path, spec: GridSpec) -> dict[str, int]:
    """Return each vehicle's last logged position as a flat cell of `spec`, by vehicle name."""
    from uwmarl_cli.ingest import read_samples

    samples = read_samples(samples_path.parent, ["time_ns", "vehicle", "lat_deg", "lon_deg"])
    samples = samples.dropna(subset=["lat_deg", "lon_deg"])
    if samples.empty:
        raise InputError(samples_path, "no sample has a position to start from")
    last = samples.sort_values(["vehicle", "time_ns"]).groupby("vehicle", sort=True).tail(1)
    rows, cols = spec.cell_of(*spec.to_xy(last["lat_deg"].to_numpy(), last["lon_deg"].to_numpy()))
    cells = {}
    for vehicle, row, col in zip(last["vehicle"], rows, cols, strict=True):
        if row < 0 or col < 0:
            raise ConfigError(f"{samples_path}: vehicle {vehicle}'s last position is outside the grid")
        cells[str(vehicle)] = int(row) * spec.cols + int(col)
    return cells


def resolve_starts(config: TrainOptions, spec: GridSpec, samples_path: Path | None) -> tuple[int, ...]:
    """Return one start cell per agent: random (seeded), each vehicle's last logged cell, or given cells.

    With "logs", agent i starts where vehicle i (in name order, cycling) was last logged.
    """
    if config.start == "random":
        return random_starts(config.seed, config.agents, spec.rows * spec.cols)
    if config.start == "logs":
        if samples_path is None:
            raise OptionError("start", "'logs'", "needs the campaign's samples table")
        by_vehicle = list(log_starts(samples_path, spec).values())
        return tuple(by_vehicle[i % len(by_vehicle)] for i in range(config.agents))
    cells = parse_cells(config.start, spec)
    if len(cells) != config.agents:
        raise ConfigError(f"start {config.start!r}: {len(cells)} cells given for {config.agents} agents")
    return cells


def learn(maps: GridMaps, config: TrainOptions, starts: tuple[int, ...]) -> TrainResult:
    """Run Phase-1 Q-learning once on `maps` from `starts` (one flat cell per agent)."""
    spec = RunSpec(
        agents=config.agents,
        t_half=config.t_half,
        a_half=config.a_half,
        seed=config.seed,
        reward=config.reward,
        gamma=config.gamma,
        starts=starts,
        decay_per=config.decay_per,
    )
    rewards: dict[str, np.ndarray] = {config.reward: reward_map(maps, config.reward)}
    common: dict[str, Any] = {
        "window": config.window,
        "value_tol": config.value_tol,
        "comms": config.sharing,
        "survey": grid_survey(maps.spec),
        "unobserved": config.unobserved,
    }
    snapshot_step = max(1, config.steps // 10)
    run = run_batch(
        rewards,
        [spec],
        config.steps,
        record_curve=True,
        record_actions=True,
        snapshot_at=snapshot_step,
        **common,
    )
    grid = (maps.spec.rows, maps.spec.cols, 4)
    if run.curve is None or run.actions is None or run.snapshot_q is None:
        raise AssertionError("run_batch dropped the recorded curve, actions or snapshot")
    return TrainResult(
        config,
        maps,
        run,
        snapshot_step,
        run.snapshot_q[0].reshape(grid),
        run.curve[0],
        run.actions[0, :, : config.agents],
    )


def agent_names(config: TrainOptions, campaign: Path) -> list[str]:
    """Agents by number, and by the vehicle whose last logged cell each starts from when starting from logs."""
    if config.start != "logs":
        return [f"agent {k + 1}" for k in range(config.agents)]
    from uwmarl_cli.grid import load_grid

    vehicles = list(log_starts(campaign / layout.SAMPLES, load_grid(campaign, config.layer).spec))
    return [f"agent {k + 1} ({vehicles[k % len(vehicles)].split('@')[0]})" for k in range(config.agents)]


def grid_survey(spec: GridSpec) -> Survey:
    """The mission clock's survey of a grid: its cell size at BlueROV2 speed, ~6 s per cell."""
    return Survey(spec.cell_width_m, spec.cell_height_m)


def clock_summary(run: BatchResult, index: int, vehicles: list[str]) -> dict[str, Any]:
    """Run `index`'s mission clock as JSON-ready seconds: per vehicle parts and total, the team's times."""
    clock = run.clock
    return {
        **clock.comms.parameters(),
        "cells_between_surfacings": clock.period,
        "mission_s": clock.mission_s(index),
        "policy_converged_at_s": clock.policy_s(index),
        "surfacings": int(clock.surfacings[index]),
        "collisions": int(clock.collisions[index]),
        "vehicles": {
            name: {
                **{f"{part}_s": int(clock.parts[index, k, p]) / 1000.0 for p, part in enumerate(PARTS)},
                "total_s": int(clock.total_ms[index, k]) / 1000.0,
            }
            for k, name in enumerate(vehicles)
        },
    }


def expected_manifest(campaign: Path, config: TrainOptions) -> dict[str, Any]:
    """The manifest `train` records for `config` on the campaign's current inputs.

    A run reuses `CAMPAIGN/train/` exactly when its manifest equals this.
    """
    from uwmarl_cli.grid import load_grid

    spec = load_grid(campaign, config.layer).spec
    return _manifest(campaign, config, resolve_starts(config, spec, campaign / layout.SAMPLES))


def _manifest(campaign: Path, config: TrainOptions, starts: tuple[int, ...]) -> dict[str, Any]:
    """The train manifest once the start cells are known: the grid, and the samples when starting from them."""
    from uwmarl_cli.grid import grid_inputs

    inputs = grid_inputs(campaign)
    if config.start == "logs":
        inputs.append(campaign / layout.SAMPLES)
    params = {k: v for k, v in asdict(config).items() if k != "allow_long"}
    return manifest.build("train", {**params, "starts": list(starts)}, inputs, base=campaign)


def train(campaign: Path, config: TrainOptions) -> TrainResult:
    """Learn on `CAMPAIGN/grid/` and write `CAMPAIGN/train/` (tables, convergence, figures, manifest): `compute`, then `write`."""
    computed = compute(campaign, config)
    write(campaign / layout.TRAIN_DIR, computed)
    return computed.result


@dataclass(frozen=True, eq=False)
class TrainComputed:
    """What the train stage computed, ready to write: the run, its manifest and the agents' names."""

    result: TrainResult
    manifest: dict[str, Any]
    agents: list[str]


def compute(campaign: Path, config: TrainOptions) -> TrainComputed:
    """Learn on the campaign's current grid, writing nothing."""
    from uwmarl_cli.grid import load_grid, require_current_grid

    maps = load_grid(campaign, config.layer)
    require_current_grid(campaign)
    starts = resolve_starts(config, maps.spec, campaign / layout.SAMPLES)
    result = learn(maps, config, starts)
    return TrainComputed(result, _manifest(campaign, config, starts), agent_names(config, campaign))


def write(folder: Path, computed: TrainComputed) -> None:
    """Write `computed` into `folder` (replaced whole): Q-table, actions, cells, curve, convergence, figures."""
    from uwmarl_cli.figures import save_png
    from uwmarl_cli.marl.figures import (
        learning_curve_figure,
        policy_figure,
        time_breakdown_figure,
        visits_figure,
    )

    result, config = computed.result, computed.result.config
    with replace_dir(folder) as out:
        write_bytes(out / Q_TABLE, _npy(result.q))
        write_bytes(out / ACTIONS_FILE, _npy(result.actions))
        write_bytes(out / CELLS, _cells_parquet(result))
        write_text(out / CURVE, _curve_csv(result))
        write_text(out / CONVERGENCE, convergence_record(result, computed.manifest).to_json())
        save_png(policy_figure(result), out / "q_policy.png")
        save_png(visits_figure(result), out / "visits_vs_reward.png")
        save_png(learning_curve_figure(result), out / "learning_curve.png")
        save_png(
            time_breakdown_figure(
                result.run, 0, f"{config.agents} agent(s), {config.steps} steps", computed.agents
            ),
            out / "time_breakdown.png",
        )
        manifest.seal(out, computed.manifest)


@dataclass(frozen=True)
class Convergence:
    """`train/convergence.json`: the run's convergence and policy-quality measures (None = never converged).

    The policy converges when the cell each greedy action leads to stops changing; the action
    index measure counts flips between actions that lead to the same cell too.
    """

    steps: int
    window: int
    value_tol: float
    policy_converged_at_step: int | None
    value_converged_at_step: int | None
    policy_last_changed_at_step: int
    visit_reward_correlation: float | None
    visit_reward_rank_correlation: float | None
    start_cells: list[list[int]]
    final_temperature: float
    final_learning_rate: float
    mission_clock: dict[str, Any]
    manifest: dict[str, Any]
    action_converged_at_step: int | None = None
    action_last_changed_at_step: int | None = None
    policy_loss: float | None = None
    optimal_action_share: float | None = None
    visit_reward_distance: float | None = None

    def to_json(self) -> str:
        """Serialise the way every artifact is: sorted keys, two-space indent."""
        return manifest.dumps(asdict(self))

    @classmethod
    def from_json(cls, text: str, source: Path) -> Convergence:
        """Read a `convergence.json` (older files lack the newer measures: None), naming `source` and the key if damaged."""
        try:
            doc = json.loads(text)
        except ValueError as exc:
            raise ArtifactError(f"{source}: unreadable ({exc}); {HINT}") from None
        return decode_record(cls, doc, source, HINT)

    @classmethod
    def read(cls, path: Path) -> Convergence:
        """Read `train/convergence.json` at `path`."""
        return decode_record(cls, read_fields(path, HINT).value, path, HINT)


def convergence_summary(result: TrainResult) -> dict[str, Any]:
    """The run's convergence measures as JSON-ready values (null = never converged), without a manifest."""
    return {k: v for k, v in asdict(convergence_record(result, {})).items() if k != "manifest"}


def convergence_record(result: TrainResult, stage: dict[str, Any]) -> Convergence:
    """The run's convergence measures and the manifest `stage` it was made under."""
    run, config = result.run, result.config
    spec = result.maps.spec
    final = config.schedule_at(config.steps - 1)
    assert run.policy_loss is not None and run.optimal_action_share is not None
    return Convergence(
        steps=config.steps,
        window=config.window,
        value_tol=config.value_tol,
        policy_converged_at_step=run.policy_steps[0],
        value_converged_at_step=run.value_steps[0],
        policy_last_changed_at_step=run.policy_last_change[0],
        visit_reward_correlation=result.visit_reward_correlation,
        visit_reward_rank_correlation=result.visit_reward_rank_correlation,
        start_cells=[[s // spec.cols, s % spec.cols] for s in run.starts[0]],
        final_temperature=final[0],
        final_learning_rate=final[1],
        mission_clock=clock_summary(run, 0, [f"agent {k}" for k in range(config.agents)]),
        manifest=stage,
        action_converged_at_step=run.action_steps[0],
        action_last_changed_at_step=run.action_last_change[0],
        policy_loss=float(run.policy_loss[0]),
        optimal_action_share=float(run.optimal_action_share[0]),
        visit_reward_distance=result.visit_reward_distance,
    )


def _npy(array: np.ndarray) -> bytes:
    buf = io.BytesIO()
    np.save(buf, array, allow_pickle=False)
    return buf.getvalue()


def _cells_parquet(result: TrainResult) -> bytes:
    """One row per cell: reward, Q per action, greedy action, visits and visit share."""
    import pandas as pd

    spec = result.maps.spec
    rows, cols = np.divmod(np.arange(spec.rows * spec.cols), spec.cols)
    q = result.q.reshape(-1, 4)
    visits = result.visits.ravel()
    table = pd.DataFrame(
        {
            "row": rows.astype(np.int64),
            "col": cols.astype(np.int64),
            "observed": np.asarray(result.maps.observed).ravel(),
            "reward": result.reward.ravel(),
            **{f"q_{name.lower()}": q[:, a] for a, name in enumerate(ACTIONS)},
            "policy": [ACTIONS[a] for a in result.policy.ravel()],
            "visits": visits,
            "visit_share": visits / visits.sum(),
        }
    )
    buf = io.BytesIO()
    table.to_parquet(buf, index=False)
    return buf.getvalue()


def _curve_csv(result: TrainResult) -> str:
    """Per step: temperature, learning rate and the mean reward collected per agent."""
    lines = ["step,temperature,learning_rate,mean_reward"]
    for t, value in enumerate(result.curve):
        temperature, alpha = result.config.schedule_at(t)
        lines.append(f"{t + 1},{temperature!r},{alpha!r},{float(value)!r}")
    return "\n".join(lines) + "\n"
