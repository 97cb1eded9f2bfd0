"""Evaluation: truth worlds, one Phase-0 survey, every method at equal mission time, one estimator, verdicts."""

from uwmarl_cli.evaluate.methods import METHODS, REFERENCE
from uwmarl_cli.evaluate.scenario import BUNDLED, Scenario, load_scenario
from uwmarl_cli.evaluate.stage import (
    COLUMNS,
    DEFAULT_BUDGETS,
    DEFAULT_SCENARIOS,
    DEFAULT_SEEDS,
    EvaluateOptions,
    EvaluateResult,
    evaluate,
)
from uwmarl_cli.evaluate.world import World, draw_world

__all__ = [
    "BUNDLED",
    "COLUMNS",
    "DEFAULT_BUDGETS",
    "DEFAULT_SCENARIOS",
    "DEFAULT_SEEDS",
    "METHODS",
    "REFERENCE",
    "EvaluateOptions",
    "EvaluateResult",
    "Scenario",
    "World",
    "draw_world",
    "evaluate",
    "load_scenario",
]
