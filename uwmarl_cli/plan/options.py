"""What the user chooses for Phase 2: the planner, the region criterion, the weights, refinement and comms."""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass
from typing import Any, Literal

from uwmarl_cli.errors import Choice, ConfigError, OptionError, parse_choices
from uwmarl_cli.marl.options import COMMS_MODES, Comms, CommsMode
from uwmarl_cli.marl.params import REWARD_KINDS, RewardKind, check_seed


class PlannerName(Choice):
    """`plan --planner`: the paper's Phase 1 + Phase 2, or one of the survey planners."""

    PAPER = "paper"
    INFORMATIVE = "informative"
    GREEDY = "greedy"
    LAWNMOWER = "lawnmower"
    RANDOM = "random"


PLANNER_NAMES = tuple(PlannerName)


class AssignMode(Choice):
    """How vehicles are matched to regions: the paper's greedy rule, or the optimal matching."""

    PAPER = "paper"
    OPTIMAL = "optimal"


ASSIGN_MODES = tuple(AssignMode)

#: The criterion text of the significance test.
SIGNIFICANT = "significant"
_CRITERION = re.compile(
    r"\s*(?P<stat>variance|mean)\s*(?P<op>[<>])\s*"
    r"(?:p(?P<pct>\d+(?:\.\d*)?)|(?P<value>[-+]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][-+]?\d+)?))\s*"
)


@dataclass(frozen=True)
class RoiCriterion:
    """Which cells belong to a region: `statistic op value`, value maybe a percentile."""

    statistic: Literal["variance", "mean"]
    op: Literal[">", "<"]
    value: float
    percentile: bool  # value is a percentile (0-100) of the observed cells' statistic

    def __str__(self) -> str:
        return f"{self.statistic}{self.op}{'p' if self.percentile else ''}{self.value:g}"


@dataclass(frozen=True)
class Significant:
    """Which cells belong to a region: those whose variance is significantly above the noise floor."""

    def __str__(self) -> str:
        return SIGNIFICANT


Criterion = RoiCriterion | Significant


def parse_criterion(text: str) -> Criterion:
    """Parse `significant`, `variance>p75`, `variance>0.02`, `mean>29.0` or `mean<28.5`.

    Raises:
        OptionError: the text is not one of those forms or the percentile is outside 0-100.
    """
    if text.strip() == SIGNIFICANT:
        return Significant()
    match = _CRITERION.fullmatch(text)
    if match is None:
        raise OptionError(
            "roi",
            repr(text),
            "expected significant, or STAT OP VALUE with STAT variance or mean, OP > or <, and VALUE a number "
            "or a percentile pNN (e.g. variance>p75, mean>29.0, mean<28.5)",
        )
    percentile = match["pct"] is not None
    value = float(match["pct"] if percentile else match["value"])
    if not math.isfinite(value):
        raise OptionError("roi", repr(text), "the value must be a finite number")
    if percentile and not 0.0 <= value <= 100.0:
        raise OptionError("roi", repr(text), "percentile must be between p0 and p100")
    stat: Literal["variance", "mean"] = "variance" if match["stat"] == "variance" else "mean"
    op: Literal[">", "<"] = ">" if match["op"] == ">" else "<"
    return RoiCriterion(statistic=stat, op=op, value=value, percentile=percentile)


#: The paper's pick for both half-lives (docs/design.md §6).
HALF_LIFE = 200.0
#: Bounds of the weights: a weight beyond them is a typo (the scaled terms lie in [0, 1]).
MAX_WEIGHT = 1000.0
#: Phase-1 steps the plan accepts: beyond this a run takes hours.
MAX_STEPS = 10_000_000
#: The planner `plan` uses unless told otherwise: the evaluation's best on `river-200m` and
#: `lake-500m` at equal mission time (README, plan section). `paper` reproduces the paper.
DEFAULT_PLANNER = PlannerName.INFORMATIVE


@dataclass(frozen=True)
class PlanOptions:
    """How to plan: the planner, the region criterion, priority and cost weights, refinement, mode and seed."""

    # `paper`: Phase 1 + Phase 2; else a survey planner of the whole grid, whose fixed routes
    # exchange nothing under way, so `comms` changes nothing for it.
    planner: PlannerName = DEFAULT_PLANNER
    roi: str = "significant"
    roi_level: float = 0.05  # `significant`: the false-discovery rate allowed across cells
    noise_std: float | None = None  # `significant`: the sensor's stated noise; None: from the data
    mu: float = 0.5
    beta: float = 0.5
    psi: float = -0.5  # < 0: prefer vehicles with more energy
    refine: int = 2
    assign: AssignMode = AssignMode.PAPER
    seed: int = 0
    connectivity: Literal[4, 8] = 4
    reward: RewardKind = RewardKind.EXPANDED
    steps: int = 3000  # Phase-1 steps per run
    layer: int = 0
    comms: CommsMode = CommsMode.IDEAL
    surface_every_s: float | None = None  # underwater: None = one survey slot of the region's grid

    def __post_init__(self) -> None:
        """Reject options that cannot plan, naming the field."""
        parse_choices(
            self, {"planner": PLANNER_NAMES, "assign": ASSIGN_MODES, "reward": REWARD_KINDS, "comms": COMMS_MODES}
        )
        self.criterion  # noqa: B018  # parsed once here: a bad criterion is refused at once
        if not (math.isfinite(self.roi_level) and 0.0 < self.roi_level < 1.0):
            raise OptionError("roi_level", str(self.roi_level), "need a false-discovery rate between 0 and 1")
        if self.noise_std is not None and not (math.isfinite(self.noise_std) and self.noise_std > 0.0):
            raise OptionError("noise_std", str(self.noise_std), "need a finite standard deviation > 0")
        for name in ("mu", "beta", "psi"):
            value = getattr(self, name)
            if not (math.isfinite(value) and abs(value) <= MAX_WEIGHT):
                raise OptionError(name, str(value), f"need a finite number within ±{MAX_WEIGHT:g}")
        if self.mu < 0 or self.beta < 0 or self.mu + self.beta == 0:
            raise ConfigError(f"mu = {self.mu}, beta = {self.beta}: need both >= 0 and not both 0")
        if not 1 <= self.refine <= 16:
            raise OptionError("refine", str(self.refine), "split each cell into k x k with 1 <= k <= 16")
        if self.connectivity not in (4, 8):
            raise OptionError("connectivity", str(self.connectivity), "choose 4 or 8")
        check_seed(self.seed)
        if not 1 <= self.steps <= MAX_STEPS:
            raise OptionError("steps", str(self.steps), f"need 1 to {MAX_STEPS:,} Phase-1 steps")
        if self.layer < 0:
            raise OptionError("layer", str(self.layer), "layers count from 0")
        self.sharing  # noqa: B018  # likewise the comms mode

    @functools.cached_property
    def criterion(self) -> Criterion:
        """`roi` parsed (a frozen dataclass keeps the parsed value beside the text it came from)."""
        return parse_criterion(self.roi)

    @functools.cached_property
    def sharing(self) -> Comms:
        """How the vehicles share updates: `comms` and `surface_every_s` parsed."""
        return Comms(self.comms, self.surface_every_s)

    def parameters(self) -> dict[str, Any]:
        """The options as manifest parameters."""
        return {
            "planner": self.planner,
            "roi": self.roi,
            "roi_level": self.roi_level,
            "noise_std": self.noise_std,
            "mu": self.mu,
            "beta": self.beta,
            "psi": self.psi,
            "refine": self.refine,
            "assign": self.assign,
            "seed": self.seed,
            "connectivity": self.connectivity,
            "reward": self.reward,
            "steps": self.steps,
            "layer": self.layer,
            "half_life": HALF_LIFE,
            **self.sharing.parameters(),
        }
