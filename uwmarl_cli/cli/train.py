"""`uwmarl train` and `uwmarl sweep`: Phase-1 Q-learning on the campaign's reward map."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from uwmarl_cli import layout
from uwmarl_cli.cli._common import (
    CommsOption,
    SchedulerOption,
    SurfaceEveryOption,
    listed,
    numbers,
)
from uwmarl_cli.errors import ConfigError, check_choice
from uwmarl_cli.marl.options import COMMS_MODES, SweepOptions, TrainOptions
from uwmarl_cli.marl.params import ACTIONS, DECAY_UNITS, REWARD_KINDS, UNOBSERVED_FILLS

#: The defaults the flags below show and fall back to: the library's own.
_TRAIN = TrainOptions()
_SWEEP = SweepOptions()

_Campaign = Annotated[Path, typer.Argument(help="Campaign folder holding grid/ (run `uwmarl grid` first).")]
_Reward = Annotated[str, typer.Option(help="raw (the cell variance) or expanded (100 ** sqrt variance).")]
_Gamma = Annotated[
    float, typer.Option(help="Discount factor γ (the paper gives none; 0.9 looks ~10 cells ahead).")
]
_Window = Annotated[
    int, typer.Option(help="Steps the greedy policy must stay unchanged to count as converged.")
]
_DecayPer = Annotated[
    str,
    typer.Option(
        help="Count half-lives in steps, or in agent updates (n per step for n agents).",
    ),
]
_Unobserved = Annotated[
    str,
    typer.Option(
        help="What cells without enough samples pay: zero, or the mean or max of the observed rewards.",
    ),
]
_AllowLong = Annotated[
    bool,
    typer.Option(
        "--allow-long",
        help="Run work estimated above the limit anyway (train: 2e8 agent-steps; sweep: 1e10, ~8 min).",
    ),
]


def train(
    campaign: _Campaign,
    agents: Annotated[int, typer.Option(help="Number of agents sharing one Q-table.")] = _TRAIN.agents,
    t_half: Annotated[float, typer.Option(help="Half-life of the temperature, in steps.")] = _TRAIN.t_half,
    a_half: Annotated[float, typer.Option(help="Half-life of the learning rate, in steps.")] = _TRAIN.a_half,
    steps: Annotated[int, typer.Option(help="Steps to run (every agent acts once per step).")] = _TRAIN.steps,
    seed: Annotated[int, typer.Option(help="Seed of the run's random numbers.")] = _TRAIN.seed,
    reward: _Reward = _TRAIN.reward,
    gamma: _Gamma = _TRAIN.gamma,
    start: Annotated[
        str, typer.Option(help="random, logs (vehicles' last positions) or cells R,C;R,C (row 0 north).")
    ] = _TRAIN.start,
    window: _Window = _TRAIN.window,
    layer: Annotated[int, typer.Option(help="Depth layer of the grid to learn on.")] = _TRAIN.layer,
    comms: CommsOption = _TRAIN.comms,
    surface_every: SurfaceEveryOption = _TRAIN.surface_every_s,
    decay_per: _DecayPer = _TRAIN.decay_per,
    unobserved: _Unobserved = _TRAIN.unobserved,
    allow_long: _AllowLong = _TRAIN.allow_long,
) -> None:
    """Learn where sampling pays with the paper's multi-agent Q-learning; write train/."""
    from uwmarl_cli.marl.stage import train as train_stage

    config = TrainOptions(
        agents=agents,
        t_half=t_half,
        a_half=a_half,
        steps=steps,
        seed=seed,
        reward=check_choice("reward", reward, REWARD_KINDS),
        gamma=gamma,
        start=start,
        window=window,
        layer=layer,
        comms=check_choice("comms", comms, COMMS_MODES),
        surface_every_s=surface_every,
        decay_per=check_choice("decay_per", decay_per, DECAY_UNITS),
        unobserved=check_choice("unobserved", unobserved, UNOBSERVED_FILLS),
        allow_long=allow_long,
    )
    result = train_stage(campaign, config)
    run = result.run
    converged, value, action = run.policy_steps[0], run.value_steps[0], run.action_steps[0]
    assert run.policy_loss is not None and run.optimal_action_share is not None
    typer.echo(
        f"policy: {'converged after ' + str(converged) + ' steps' if converged is not None else 'did not converge'}"
        f" (window {window}); values: {'converged after ' + str(value) if value is not None else 'not converged'}; "
        f"action index: {'converged after ' + str(action) if action is not None else 'not converged'}"
    )
    typer.echo(
        f"policy quality: loss {run.policy_loss[0]:.3f} of the optimal values' spread, "
        f"{run.optimal_action_share[0]:.0%} of cells on an optimal move (value iteration, γ = {gamma:g})"
    )
    best = int(result.visits.argmax())
    cols = result.maps.spec.cols
    r = result.visit_reward_correlation
    typer.echo(
        f"most visited cell: row {best // cols}, col {best % cols} "
        f"(greedy action there: {ACTIONS[int(result.policy.flat[best])]}); "
        f"visits vs reward r = {'n/a' if r is None else f'{r:.2f}'}"
    )
    clock = result.run.clock
    at = clock.policy_s(0)
    typer.echo(
        f"mission ({comms} comms): {clock.mission_s(0) / 60:.1f} min, policy converged at "
        f"{'n/a' if at is None else f'{at / 60:.1f} min'}; {int(clock.surfacings[0])} surfacings, "
        f"{int(clock.collisions[0])} collisions"
    )
    typer.echo(f"wrote {campaign / layout.TRAIN_DIR}")


def sweep(
    campaign: _Campaign,
    agents: Annotated[str, typer.Option(help="Agent counts, comma-separated.")] = listed(_SWEEP.agents),
    a_half: Annotated[str, typer.Option(help="Learning-rate half-lives, comma-separated.")] = listed(
        _SWEEP.a_half
    ),
    t_half: Annotated[str, typer.Option(help="Temperature half-lives, comma-separated.")] = listed(
        _SWEEP.t_half
    ),
    seeds: Annotated[int, typer.Option(help="Seeds per parameter combination (0 .. N-1).")] = _SWEEP.seeds,
    steps: Annotated[int, typer.Option(help="Steps per run.")] = _SWEEP.steps,
    jobs: Annotated[
        int | None, typer.Option(help="Threads for the compiled engine (default: all cores).")
    ] = _SWEEP.jobs,
    gamma: Annotated[
        str,
        typer.Option(
            help="Discount factors γ, comma-separated: the whole study runs at each.", metavar="G,G…"
        ),
    ] = listed(_SWEEP.gamma),
    window: _Window = _SWEEP.window,
    layer: Annotated[int, typer.Option(help="Depth layer of the grid to learn on.")] = _SWEEP.layer,
    comms: CommsOption = _SWEEP.comms,
    surface_every: Annotated[
        str,
        typer.Option(
            help="underwater study: surfacing intervals in s, comma-separated (default: 1, 2, 5, 10 and 20 "
            "survey slots)."
        ),
    ] = listed(_SWEEP.surface_every),
    decay_per: _DecayPer = _SWEEP.decay_per,
    unobserved: _Unobserved = _SWEEP.unobserved,
    allow_long: _AllowLong = _SWEEP.allow_long,
    scheduler: SchedulerOption = None,
) -> None:
    """Run the paper's parameter study over seeds; write sweep/ (table, figures, findings.md)."""
    from rich.progress import Progress

    from uwmarl_cli.cluster import parse_scheduler
    from uwmarl_cli.marl.sweep import planned_runs
    from uwmarl_cli.marl.sweep import sweep as sweep_stage

    config = SweepOptions(
        agents=_counts(agents, "--agents"),
        a_half=_positive(a_half, "--a-half"),
        t_half=_positive(t_half, "--t-half"),
        seeds=seeds,
        steps=steps,
        gamma=numbers(gamma, "--gamma"),
        window=window,
        layer=layer,
        jobs=jobs,
        comms=check_choice("comms", comms, COMMS_MODES),
        surface_every=_positive(surface_every, "--surface-every") if surface_every else (),
        decay_per=check_choice("decay_per", decay_per, DECAY_UNITS),
        unobserved=check_choice("unobserved", unobserved, UNOBSERVED_FILLS),
        allow_long=allow_long,
        scheduler=parse_scheduler(scheduler),
    )
    with Progress(transient=True) as progress:
        task = progress.add_task("runs", total=len(planned_runs(config)))
        result = sweep_stage(campaign, config, progress=lambda n: progress.advance(task, n))
    table = result.table
    typer.echo(
        f"{len(table)} runs of {steps} steps; {int(table['policy_steps'].isna().sum())} never converged"
    )
    for line in result.verdicts:
        typer.echo(line)
    typer.echo(f"wrote {campaign / layout.SWEEP_DIR}")


def _positive(text: str, option: str) -> tuple[float, ...]:
    """Parse a comma-separated list of positive numbers given to `option`."""
    values = numbers(text, option)
    if min(values) <= 0:
        raise ConfigError(f"{option} {text!r}: every value must be > 0")
    return values


def _counts(text: str, option: str) -> tuple[int, ...]:
    """Parse a comma-separated list of positive whole numbers given to `option`."""
    values = _positive(text, option)
    if any(v != int(v) for v in values):
        raise ConfigError(f"{option} {text!r}: expected whole numbers")
    return tuple(int(v) for v in values)
