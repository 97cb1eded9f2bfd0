"""Phase 1: the paper's distributed Q-learning — batch engine, `train` and `sweep` stages."""

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from uwmarl_cli.marl.engine import BatchResult, random_starts, run_batch
    from uwmarl_cli.marl.options import COMMS_MODES, Comms, CommsMode, SweepOptions, TrainOptions
    from uwmarl_cli.marl.params import ACTIONS, GAMMA, VALUE_TOL, WINDOW, RunSpec, Schedule, radioactive_decay
else:
    from uwmarl_cli._lazy import exports

    __getattr__, __dir__ = exports(__name__, __file__)

__all__ = [
    "ACTIONS",
    "COMMS_MODES",
    "GAMMA",
    "VALUE_TOL",
    "WINDOW",
    "BatchResult",
    "Comms",
    "CommsMode",
    "RunSpec",
    "Schedule",
    "SweepOptions",
    "TrainOptions",
    "radioactive_decay",
    "random_starts",
    "run_batch",
]
