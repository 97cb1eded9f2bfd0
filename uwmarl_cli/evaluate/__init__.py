"""Evaluation: truth worlds, one Phase-0 survey, every method at equal mission time, one estimator, verdicts."""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from uwmarl_cli.evaluate.options import (
        DEFAULT_BUDGETS,
        DEFAULT_SCENARIOS,
        DEFAULT_SEEDS,
        METHODS,
        REFERENCE,
        EvaluateOptions,
    )
    from uwmarl_cli.evaluate.scenario import BUNDLED, Scenario, load_scenario
    from uwmarl_cli.evaluate.stage import COLUMNS, EvaluateComputed, EvaluateResult, compute, evaluate, write
    from uwmarl_cli.evaluate.world import World, draw_world
else:
    from uwmarl_cli._lazy import exports

    __getattr__, __dir__ = exports(__name__, __file__)

__all__ = [
    "BUNDLED",
    "COLUMNS",
    "DEFAULT_BUDGETS",
    "DEFAULT_SCENARIOS",
    "DEFAULT_SEEDS",
    "METHODS",
    "REFERENCE",
    "EvaluateComputed",
    "EvaluateOptions",
    "EvaluateResult",
    "Scenario",
    "World",
    "compute",
    "draw_world",
    "evaluate",
    "load_scenario",
    "write",
]
