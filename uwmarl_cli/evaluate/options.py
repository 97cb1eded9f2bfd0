"""What the user chooses for the evaluation: scenarios, methods, budgets and seeds."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from uwmarl_cli.errors import OptionError
from uwmarl_cli.marl.params import check_seed

if TYPE_CHECKING:
    from uwmarl_cli.cluster import Scheduler

#: Every method, in the order tables and figures list them; `lawnmower` is the reference.
METHODS = ("lawnmower", "random", "greedy", "informative", "uwmarl", "oracle")
REFERENCE = "lawnmower"

DEFAULT_SCENARIOS = ("paper-8m", "river-200m", "lake-500m")
DEFAULT_BUDGETS = (0.25, 0.5, 1.0, 2.0)
DEFAULT_SEEDS = 20


@dataclass(frozen=True)
class EvaluateOptions:
    """What to evaluate: scenarios (bundled names or files), methods, budgets (× the Phase-0 time), seeds; and where."""

    scenarios: tuple[str, ...] = DEFAULT_SCENARIOS
    methods: tuple[str, ...] = METHODS
    budgets: tuple[float, ...] = DEFAULT_BUDGETS
    seeds: int = DEFAULT_SEEDS
    seed: int = 0  # the first seed; seeds are seed, seed + 1, ...
    jobs: int = 1
    scheduler: Scheduler | None = field(default=None, compare=False)  # run the pairs on this Dask cluster

    def __post_init__(self) -> None:
        """Reject options that cannot run, naming the option."""
        if not self.scenarios:
            raise OptionError("scenarios", "()", "give at least one scenario")
        methods = ",".join(self.methods)
        if not self.methods or any(m not in METHODS for m in self.methods):
            raise OptionError("methods", methods, f"choose from {', '.join(METHODS)}")
        if len(set(self.methods)) != len(self.methods):
            raise OptionError("methods", methods, "a method is named twice")
        if REFERENCE not in self.methods:
            raise OptionError("methods", methods, f"{REFERENCE} is the reference; keep it")
        budgets = ",".join(f"{b:g}" for b in self.budgets)
        if not self.budgets or any(not (math.isfinite(b) and 0 < b <= 16) for b in self.budgets):
            raise OptionError("budgets", budgets, "give factors in (0, 16]")
        if len(set(self.budgets)) != len(self.budgets):
            raise OptionError("budgets", budgets, "a budget is named twice")
        if self.seeds < 1:
            raise OptionError("seeds", str(self.seeds), "at least 1")
        check_seed(self.seed)
        if self.jobs < 1:
            raise OptionError("jobs", str(self.jobs), "at least 1")

    def parameters(self) -> dict[str, Any]:
        """The options as manifest parameters (`jobs` and `scheduler` change no result and are left out)."""
        return {
            "scenarios": list(self.scenarios),
            "methods": list(self.methods),
            "budgets": list(self.budgets),
            "seeds": self.seeds,
            "seed": self.seed,
        }
