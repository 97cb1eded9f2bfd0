"""Phase-1 parameters: the paper's decay schedules, the documented defaults, one run's settings."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from uwmarl_cli.errors import Choice, ConfigError, OptionError, parse_choices

#: Action indices, in the order every Q-table column uses (grid orientation: row 0 is north).
ACTIONS = ("Left", "Right", "Up", "Down")
#: Row and column offsets of each action: Up = north = row − 1, Left = west = col − 1.
ACTION_DROW = (0, 0, -1, 1)
ACTION_DCOL = (-1, 1, 0, 0)

#: The paper's temperature range (Boltzmann exploration) and learning-rate range.
T_MIN, T_MAX = 0.01, 1000.0
#: The half-lives the paper's visit-map findings use.
PAPER_VISITS_HALF = 100.0
A_MIN, A_MAX = 0.001, 1.0

#: Discount factor. The paper gives none. 0.9 looks about ten cells ahead, longer than the
#: 6-move diameter of the paper's 4 × 4 grid, so a distant high-variance cell still pulls an
#: agent towards it, while Q stays bounded by 10 × the largest reward.
GAMMA = 0.9

#: Policy/value convergence needs this many consecutive steps without a change.
WINDOW = 100
#: Value convergence: every |ΔQ| of a step below this fraction of the largest |reward|.
VALUE_TOL = 1e-4

class UnobservedFill(Choice):
    """What a cell with too few samples pays (its NaN reward would otherwise poison every Q-value):
    nothing, or the mean or the max of the observed cells' rewards.

    The mean is the default: every observed cell pays >= 1 under the expanded reward, so 0 makes
    unknown water a wall agents learn to avoid, and the max makes it a goal they settle in; at the
    mean it is neither, and the map's observed structure decides where the agents go.
    """

    ZERO = "zero"
    MEAN = "mean"
    MAX = "max"


UNOBSERVED_FILLS = tuple(UnobservedFill)
UNOBSERVED = UnobservedFill.MEAN


class DecayUnit(Choice):
    """What the half-lives count: steps (every agent acts once per step) or agent updates (n per step)."""

    STEP = "step"
    UPDATE = "update"


DECAY_UNITS = tuple(DecayUnit)


class RewardKind(Choice):
    """What a cell pays: its variance, or the paper's expansion of it, 100 ** sqrt(variance)."""

    RAW = "raw"
    EXPANDED = "expanded"


REWARD_KINDS = tuple(RewardKind)
#: The raw variance mapped linearly onto the expanded reward's span: a control that separates the
#: expansion's scale from its √-exponential shape.
RESCALED: Literal["rescaled"] = "rescaled"

#: The engine's speed on two threads, for estimates of how long asked-for work takes.
AGENT_STEPS_PER_S = 20e6
#: Longest run a stage takes (every agent acts once per step).
MAX_STEPS = 10_000_000


def radioactive_decay(v_min: float, v_max: float, half: float, t: float) -> float:
    """Return v_min + (v_max − v_min)·exp(−ln2·t/half): the value after `t` steps with half-life `half`."""
    return v_min + (v_max - v_min) * math.exp(-math.log(2.0) * t / half)


@dataclass(frozen=True)
class Schedule:
    """The decay ranges shared by every run of a batch (the paper's values by default)."""

    t_min: float = T_MIN
    t_max: float = T_MAX
    a_min: float = A_MIN
    a_max: float = A_MAX

    def __post_init__(self) -> None:
        """Reject ranges the softmax or the update cannot use."""
        if not 0.0 < self.t_min <= self.t_max:
            raise ConfigError(f"temperature range {self.t_min}…{self.t_max}: need 0 < T_min <= T_max")
        if not 0.0 <= self.a_min <= self.a_max <= 1.0:
            raise ConfigError(f"learning-rate range {self.a_min}…{self.a_max}: need 0 <= α_min <= α_max <= 1")


#: More agents than any fleet has; the engine's memory grows with agents × steps.
MAX_AGENTS = 10_000


@dataclass(frozen=True)
class RunSpec:
    """One run: agent count, half-lives, discount, seed, reward kind and start cells.

    `starts` holds one flat cell index (row · cols + col) per agent; `None` draws them at
    random from the run's seed (see `engine.random_starts`). With `decay_per = "update"` the
    temperature and learning rate of step t are those after the t · agents updates before it.
    """

    agents: int
    t_half: float
    a_half: float
    seed: int
    reward: RewardKind | Literal["rescaled"] = RewardKind.EXPANDED
    gamma: float = GAMMA
    starts: tuple[int, ...] | None = None
    decay_per: DecayUnit = DecayUnit.STEP

    def __post_init__(self) -> None:
        """Reject settings the engine cannot run, naming the parameter."""
        if not 1 <= self.agents <= MAX_AGENTS:
            raise OptionError("agents", str(self.agents), f"need 1 to {MAX_AGENTS:,} agents")
        for name, half in (("t_half", self.t_half), ("a_half", self.a_half)):
            if not (math.isfinite(half) and half > 0):
                raise OptionError(name, str(half), "half-lives must be finite and > 0")
        parse_choices(self, {"decay_per": DECAY_UNITS})
        check_gamma(self.gamma)
        if self.reward != RESCALED:
            parse_choices(self, {"reward": REWARD_KINDS})
        check_seed(self.seed)
        if self.starts is not None and len(self.starts) != self.agents:
            raise ConfigError(f"{len(self.starts)} start cells given for {self.agents} agents")

    @property
    def decay_scale(self) -> int:
        """Updates the half-lives count per step: 1 per step, or one per agent."""
        return self.agents if self.decay_per == DecayUnit.UPDATE else 1


def check_steps(steps: int, window: int) -> None:
    """Reject step counts and windows the engine cannot use, naming the field."""
    if not 1 <= steps <= MAX_STEPS:
        raise OptionError("steps", str(steps), f"need 1 to {MAX_STEPS:,} steps")
    if not 1 <= window <= MAX_STEPS:
        raise OptionError("window", str(window), f"need 1 to {MAX_STEPS:,} steps")


def check_seed(seed: int) -> None:
    """Reject a seed numpy's generators cannot take."""
    if seed < 0:
        raise OptionError("seed", str(seed), "seeds are non-negative integers")


def check_gamma(gamma: float) -> None:
    """Reject a discount the update cannot use (NaN fails every comparison)."""
    if not 0.0 <= gamma < 1.0:
        raise OptionError("gamma", str(gamma), "need 0 <= gamma < 1")


def check_work(agent_steps: float, limit: float, allow_long: bool, field: str) -> None:
    """Refuse work of more than `limit` agent-steps unless `allow_long`, with an estimate of its time."""
    if agent_steps > limit and not allow_long:
        hours = agent_steps / AGENT_STEPS_PER_S / 3600.0
        raise ConfigError(
            f"{field}: {agent_steps:.3g} agent-steps, about {hours:.2g} h at {AGENT_STEPS_PER_S / 1e6:g} M "
            f"agent-steps/s, above the limit of {limit:.3g}; give `allow_long` to run it anyway"
        )
