"""The train stage: `compute` learns on `CAMPAIGN/grid/` (`train.learn`), `write` writes `CAMPAIGN/train/`;
`Convergence` is its `convergence.json`, which the report and `run` read back."""

from __future__ import annotations

import io
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uwmarl_cli import layout, manifest
from uwmarl_cli._atomic import replace_dir, write_bytes, write_text
from uwmarl_cli._fields import decode_record, encode_record, read_fields
from uwmarl_cli.errors import ArtifactError
from uwmarl_cli.manifest import Manifest
from uwmarl_cli.marl.comms import PARTS
from uwmarl_cli.marl.engine import BatchResult
from uwmarl_cli.marl.options import TrainOptions
from uwmarl_cli.marl.params import ACTIONS
from uwmarl_cli.marl.train import TrainResult, learn, log_starts, resolve_starts

Q_TABLE = "q_table.npy"
ACTIONS_FILE = "actions.npy"
CELLS = "cells.parquet"
CONVERGENCE = "convergence.json"
HINT = "rerun `uwmarl train`"
CURVE = "learning_curve.csv"


def agent_names(config: TrainOptions, campaign: Path) -> list[str]:
    """Agents by number, and by the vehicle whose last logged cell each starts from when starting from logs."""
    if config.start != "logs":
        return [f"agent {k + 1}" for k in range(config.agents)]
    from uwmarl_cli.grid import load_grid

    vehicles = list(log_starts(campaign / layout.SAMPLES, load_grid(campaign, config.layer).spec))
    return [f"agent {k + 1} ({vehicles[k % len(vehicles)].split('@')[0]})" for k in range(config.agents)]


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


def expected_manifest(campaign: Path, config: TrainOptions) -> Manifest:
    """The manifest `train` records for `config` on the campaign's current inputs.

    A run reuses `CAMPAIGN/train/` exactly when its manifest equals this.
    """
    from uwmarl_cli.grid import load_grid

    spec = load_grid(campaign, config.layer).spec
    return _manifest(campaign, config, resolve_starts(config, spec, campaign / layout.SAMPLES))


def _manifest(campaign: Path, config: TrainOptions, starts: tuple[int, ...]) -> Manifest:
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
    manifest: Manifest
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
    manifest: Manifest
    action_converged_at_step: int | None = None
    action_last_changed_at_step: int | None = None
    policy_loss: float | None = None
    optimal_action_share: float | None = None
    visit_reward_distance: float | None = None

    def to_json(self) -> str:
        """Serialise the way every artifact is: sorted keys, two-space indent."""
        return manifest.dumps(encode_record(self))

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
    return {k: v for k, v in asdict(convergence_record(result, Manifest("train"))).items() if k != "manifest"}


def convergence_record(result: TrainResult, stage: Manifest) -> Convergence:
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
