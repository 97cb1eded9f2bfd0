"""Phase-1 learning on a grid's reward map: one run (`learn`) from its start cells, and the
measures that compare where its agents went with what the cells pay. The stage that writes it is `stage`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from uwmarl_cli.errors import ConfigError, InputError, OptionError
from uwmarl_cli.marl.comms import Survey
from uwmarl_cli.marl.engine import BatchResult, random_starts, run_batch
from uwmarl_cli.marl.options import TrainOptions
from uwmarl_cli.marl.params import RunSpec

if TYPE_CHECKING:
    from uwmarl_cli.grid import GridMaps, GridSpec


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


def grid_survey(spec: GridSpec) -> Survey:
    """The mission clock's survey of a grid: its cell size at BlueROV2 speed, ~6 s per cell."""
    return Survey(spec.cell_width_m, spec.cell_height_m)
