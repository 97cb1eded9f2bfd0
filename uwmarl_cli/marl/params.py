"""Phase-1 parameters: the paper's decay schedules, the documented defaults, one run's settings."""

from __future__ import annotations

import math
from dataclasses import dataclass

from uwmarl_cli.errors import ConfigError

#: Action indices, in the order every Q-table column uses (grid orientation: row 0 is north).
ACTIONS = ("Left", "Right", "Up", "Down")
#: Row and column offsets of each action: Up = north = row − 1, Left = west = col − 1.
ACTION_DROW = (0, 0, -1, 1)
ACTION_DCOL = (-1, 1, 0, 0)

#: The paper's temperature range (Boltzmann exploration) and learning-rate range.
T_MIN, T_MAX = 0.01, 1000.0
A_MIN, A_MAX = 0.001, 1.0

#: Discount factor. The paper gives none. 0.9 looks about ten cells ahead, longer than the
#: 6-move diameter of the paper's 4 × 4 grid, so a distant high-variance cell still pulls an
#: agent towards it, while Q stays bounded by 10 × the largest reward.
GAMMA = 0.9

#: Policy/value convergence needs this many consecutive steps without a change.
WINDOW = 100
#: Value convergence: every |ΔQ| of a step below this fraction of the largest |reward|.
VALUE_TOL = 1e-4

#: Reward of a cell with too few samples: it is still traversable but pays nothing, so agents
#: learn to cross it without lingering (its NaN reward would otherwise poison every Q-value).
UNOBSERVED_REWARD = 0.0

REWARD_KINDS = ("raw", "expanded")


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
    random from the run's seed (see `engine.random_starts`).
    """

    agents: int
    t_half: float
    a_half: float
    seed: int
    reward: str = "expanded"
    gamma: float = GAMMA
    starts: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        """Reject settings the engine cannot run, naming the parameter."""
        if not 1 <= self.agents <= MAX_AGENTS:
            raise ConfigError(f"agents = {self.agents}: need 1 to {MAX_AGENTS:,} agents")
        if not (self.t_half > 0 and self.a_half > 0):
            raise ConfigError(f"t_half = {self.t_half}, a_half = {self.a_half}: half-lives must be > 0")
        if not 0.0 <= self.gamma < 1.0:
            raise ConfigError(f"gamma = {self.gamma}: need 0 <= gamma < 1")
        if self.reward not in REWARD_KINDS:
            raise ConfigError(f"reward = {self.reward!r}: choose one of {', '.join(REWARD_KINDS)}")
        if self.seed < 0:
            raise ConfigError(f"seed = {self.seed}: seeds are non-negative integers")
        if self.starts is not None and len(self.starts) != self.agents:
            raise ConfigError(f"{len(self.starts)} start cells given for {self.agents} agents")
