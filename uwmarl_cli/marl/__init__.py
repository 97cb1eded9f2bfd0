"""Phase 1: the paper's distributed Q-learning — batch engine, `train` and `sweep` stages."""

from uwmarl_cli.marl.engine import BatchResult, random_starts, run_batch
from uwmarl_cli.marl.params import ACTIONS, GAMMA, VALUE_TOL, WINDOW, RunSpec, Schedule, radioactive_decay

__all__ = [
    "ACTIONS",
    "GAMMA",
    "VALUE_TOL",
    "WINDOW",
    "BatchResult",
    "RunSpec",
    "Schedule",
    "radioactive_decay",
    "random_starts",
    "run_batch",
]
