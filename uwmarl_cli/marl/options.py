"""What the user chooses for Phase 1: how the agents share updates, one `train` run, a `sweep` study."""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from uwmarl_cli.errors import ArtifactError, Choice, ConfigError, OptionError, check_choice, parse_choices
from uwmarl_cli.marl.params import (
    DECAY_UNITS,
    GAMMA,
    MAX_AGENTS,
    REWARD_KINDS,
    UNOBSERVED,
    UNOBSERVED_FILLS,
    VALUE_TOL,
    WINDOW,
    DecayUnit,
    RewardKind,
    RunSpec,
    Schedule,
    UnobservedFill,
    check_gamma,
    check_seed,
    check_steps,
    check_work,
    radioactive_decay,
)

if TYPE_CHECKING:
    from uwmarl_cli.cluster import Scheduler

class CommsMode(Choice):
    """The three ways of sharing Q-updates (`marl/comms.py` says how each one steps): one table
    all see at once, a slotted surface radio, or local tables merged at each surfacing."""

    IDEAL = "ideal"
    SURFACE = "surface"
    UNDERWATER = "underwater"


COMMS_MODES = tuple(CommsMode)
#: Ascent plus descent from a survey depth of about 1-2 m at a BlueROV2's ~0.3 m/s vertical
#: speed, plus the few seconds a surface radio takes to link again.
SURFACING_S = 10.0
#: One radio slot: a half-duplex surface modem's turnaround plus one short frame.
SLOT_S = 0.5
#: Back-off after a message's first collision: uniform over 1 … BACKOFF_SLOTS slots (then doubling).
BACKOFF_SLOTS = 8
_YEAR_S = 365.0 * 86_400.0


def to_ms(seconds: float) -> int:
    """Return `seconds` as whole milliseconds (the clock's unit, so sums are exact)."""
    return round(seconds * 1000.0)


@dataclass(frozen=True)
class Comms:
    """How vehicles share updates and what surfacing and the radio cost (`None` interval: one slot)."""

    mode: CommsMode = CommsMode.IDEAL
    surface_every_s: float | None = None
    surfacing_s: float = SURFACING_S
    slot_s: float = SLOT_S
    backoff_slots: int = BACKOFF_SLOTS

    def __post_init__(self) -> None:
        """Reject settings the simulation cannot use, naming the option (the mode as `comms`, as the
        configurations that hold it call it)."""
        object.__setattr__(self, "mode", check_choice("comms", self.mode, COMMS_MODES))
        # The clock counts whole milliseconds in 64 bits: a year bounds every interval it can use.
        if self.surface_every_s is not None and not (0 < self.surface_every_s <= _YEAR_S):
            raise OptionError(
                "surface_every_s",
                str(self.surface_every_s),
                "need a number of seconds > 0 and at most a year",
            )
        if not 0 <= self.surfacing_s <= _YEAR_S:
            raise OptionError("surfacing_s", str(self.surfacing_s), "need seconds >= 0 and at most a year")
        if not (0 < self.slot_s <= _YEAR_S and to_ms(self.slot_s) >= 1):
            raise OptionError(
                "slot_s", str(self.slot_s), "need a radio slot of at least 0.001 s and at most a year"
            )
        if self.backoff_slots < 1:
            raise OptionError("backoff_slots", str(self.backoff_slots), "need at least 1")

    def period_steps(self, survey_slot_s: float) -> int:
        """Cells between surfacings: ⌊surface_every / slot⌋, at least 1 (the default interval is one slot)."""
        if self.surface_every_s is None:
            return 1
        # A hair of tolerance so that "3 slots" typed as seconds is not read as 2.999… slots.
        return max(1, math.floor(self.surface_every_s / survey_slot_s + 1e-9))

    def parameters(self) -> dict[str, object]:
        """The settings as manifest parameters."""
        return {
            "comms": self.mode,
            "surface_every_s": self.surface_every_s,
            "surfacing_s": self.surfacing_s,
            "slot_s": self.slot_s,
            "backoff_slots": self.backoff_slots,
        }


#: One run records every agent's action at every step (a byte each): beyond this many
#: agent-steps that table alone takes hundreds of MB, and the run minutes.
TRAIN_WORK_LIMIT = 2e8


@dataclass(frozen=True)
class TrainOptions:
    """The parameters of one `train` run (the paper's pick by default: aHalf = tHalf = 200)."""

    agents: int = 5
    t_half: float = 200.0
    a_half: float = 200.0
    steps: int = 3000
    seed: int = 0
    reward: RewardKind = RewardKind.EXPANDED
    gamma: float = GAMMA
    start: str = "random"  # "random", "logs", or cells "R,C;R,C" (row 0 north, col 0 west)
    window: int = WINDOW
    value_tol: float = VALUE_TOL
    layer: int = 0
    comms: CommsMode = CommsMode.IDEAL
    surface_every_s: float | None = None  # underwater: None = one survey slot
    decay_per: DecayUnit = DecayUnit.STEP
    unobserved: UnobservedFill = UNOBSERVED
    allow_long: bool = field(default=False, compare=False)  # permission, not a parameter of the result

    @functools.cached_property
    def sharing(self) -> Comms:
        """How the agents share updates: `comms` and `surface_every_s` parsed."""
        return Comms(self.comms, self.surface_every_s)

    def schedule_at(self, t: int) -> tuple[float, float]:
        """Return (temperature, learning rate) at step index `t` (0 = first step)."""
        s = Schedule()
        u = t * self.agents if self.decay_per == DecayUnit.UPDATE else t
        return (
            radioactive_decay(s.t_min, s.t_max, self.t_half, u),
            radioactive_decay(s.a_min, s.a_max, self.a_half, u),
        )

    def __post_init__(self) -> None:
        """Reject values the run cannot use, naming the field."""
        check_steps(self.steps, self.window)
        check_seed(self.seed)
        if not 1 <= self.agents <= MAX_AGENTS:
            raise OptionError("agents", str(self.agents), f"need 1 to {MAX_AGENTS:,} agents")
        for name in ("t_half", "a_half"):
            half = getattr(self, name)
            if not (math.isfinite(half) and half > 0):
                raise OptionError(name, str(half), "half-lives must be finite and > 0")
        check_gamma(self.gamma)
        if not (math.isfinite(self.value_tol) and self.value_tol > 0):
            raise OptionError("value_tol", str(self.value_tol), "need a finite tolerance > 0")
        parse_choices(
            self,
            {"comms": COMMS_MODES, "reward": REWARD_KINDS, "decay_per": DECAY_UNITS, "unobserved": UNOBSERVED_FILLS},
        )
        self.sharing  # noqa: B018  # parsed once here: a bad interval is refused at once
        check_work(
            self.agents * self.steps,
            TRAIN_WORK_LIMIT,
            self.allow_long,
            f"agents × steps = {self.agents} × {self.steps}",
        )


PAPER_PICK = 200.0
#: The discount of the γ control: far-sighted, ten times the default horizon.
CONTROL_GAMMA = 0.99
#: A default sweep is ~2 × 10^8 agent-steps; this is ~8 minutes of the engine on two threads.
SWEEP_WORK_LIMIT = 1e10
MAIN, RESCALED_CONTROL, UPDATE_CONTROL, GAMMA_CONTROL, PAPER_VISITS = (
    "main",
    "rescaled raw",
    "decay per update",
    "gamma 0.99",
    "paper visits",
)


@dataclass(frozen=True)
class SweepOptions:
    """The grid of parameters and seeds a sweep runs (defaults: the paper's study, ≤ 60 s on 4 × 4)."""

    agents: tuple[int, ...] = (1, 2, 5, 10, 20, 50)
    a_half: tuple[float, ...] = (50.0, 100.0, 200.0, 500.0, 1000.0)
    t_half: tuple[float, ...] = (50.0, 100.0, 200.0, 500.0, 1000.0)
    seeds: int = 20
    steps: int = 5000
    gamma: tuple[float, ...] = (GAMMA,)  # one number is taken as a one-value list
    window: int = WINDOW
    value_tol: float = VALUE_TOL
    layer: int = 0
    jobs: int | None = None
    comms: CommsMode = CommsMode.IDEAL
    surface_every: tuple[float, ...] = ()  # underwater study, seconds; () = 1, 2, 5, 10, 20 survey slots
    decay_per: DecayUnit = DecayUnit.STEP
    unobserved: UnobservedFill = UNOBSERVED
    allow_long: bool = field(default=False, compare=False)  # permission, not a parameter of the result
    scheduler: Scheduler | None = field(default=None, compare=False)  # where the runs run; None: here

    def __post_init__(self) -> None:
        """Reject empty lists, values the runs cannot use and hours of work, naming the field."""
        if isinstance(self.gamma, int | float):
            object.__setattr__(self, "gamma", (float(self.gamma),))
        if not (self.agents and self.a_half and self.t_half and self.gamma):
            raise ConfigError("sweep: agents, a_half, t_half and gamma each need at least one value")
        if self.seeds < 1:
            raise OptionError("seeds", str(self.seeds), "need at least 1")
        check_steps(self.steps, self.window)
        for g in self.gamma:
            check_gamma(g)
        if not (math.isfinite(self.value_tol) and self.value_tol > 0):
            raise OptionError("value_tol", str(self.value_tol), "need a finite tolerance > 0")
        parse_choices(self, {"comms": COMMS_MODES, "decay_per": DECAY_UNITS, "unobserved": UNOBSERVED_FILLS})
        for every in self.surface_every or (None,):
            Comms(self.comms, every)
        # Count the work before planning it: 10^5 seeds would build millions of run records first.
        per_seed = len(self.gamma) * len(REWARD_KINDS) * sum(k for k, _, _ in self.main_combos()) + sum(
            k for k, _ in self.control_agents()
        )
        check_work(
            float(per_seed) * self.seeds * self.steps,
            SWEEP_WORK_LIMIT,
            self.allow_long,
            f"seeds × steps = {self.seeds} × {self.steps}",
        )
        for k, t, a in self.main_combos():  # every setting a run can refuse, once
            for g in (*self.gamma, CONTROL_GAMMA):
                RunSpec(agents=k, t_half=t, a_half=a, seed=0, gamma=g, decay_per=self.decay_per)

    @classmethod
    def from_parameters(cls, parameters: Mapping[str, Any]) -> SweepOptions:
        """Rebuild the config a sweep recorded in its manifest's `parameters` (JSON lists → tuples)."""
        try:
            return cls(
                agents=tuple(int(v) for v in parameters["agents"]),
                a_half=tuple(float(v) for v in parameters["a_half"]),
                t_half=tuple(float(v) for v in parameters["t_half"]),
                seeds=int(parameters["seeds"]),
                steps=int(parameters["steps"]),
                gamma=_floats(parameters["gamma"]),
                window=int(parameters["window"]),
                value_tol=float(parameters["value_tol"]),
                layer=int(parameters["layer"]),
                comms=check_choice("comms", parameters.get("comms", "ideal"), COMMS_MODES),
                surface_every=tuple(float(v) for v in parameters.get("surface_every", ())),
                decay_per=check_choice("decay_per", parameters.get("decay_per", "step"), DECAY_UNITS),
                unobserved=check_choice("unobserved", parameters.get("unobserved", "zero"), UNOBSERVED_FILLS),
                allow_long=True,  # it ran: never refuse to read it back
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise ArtifactError(
                f"sweep manifest parameters unreadable ({exc!r}); rerun `uwmarl sweep`"
            ) from None

    @property
    def ref_t_half(self) -> float:
        """The tHalf held fixed while other parameters vary."""
        return _closest(self.t_half, PAPER_PICK)

    @property
    def ref_a_half(self) -> float:
        """The aHalf held fixed while other parameters vary."""
        return _closest(self.a_half, PAPER_PICK)

    @property
    def ref_gamma(self) -> float:
        """The γ of the findings and of every control but the γ control."""
        return self.gamma[0]

    def main_combos(self) -> list[tuple[int, float, float]]:
        """(agents, tHalf, aHalf) of the main study: every count alone, each half-life varied against the other's pick."""
        return [
            (agents, t_half, a_half)
            for agents in sorted(set(self.agents))
            for t_half in sorted(set(self.t_half))
            for a_half in sorted(set(self.a_half))
            if agents == 1 or t_half == self.ref_t_half or a_half == self.ref_a_half
        ]

    def control_agents(self) -> list[tuple[int, str]]:
        """(agents, study) of the control runs, per seed."""
        ones = [(1, RESCALED_CONTROL) for _ in itertools.product(set(self.t_half), set(self.a_half))]
        counts = sorted(set(self.agents))
        return [
            *ones,
            *((k, UPDATE_CONTROL) for k in counts),
            *((k, GAMMA_CONTROL) for k in counts),
            (1, PAPER_VISITS),
            (5, PAPER_VISITS),
        ]


def _closest(values: tuple[float, ...], target: float) -> float:
    return min(values, key=lambda v: (abs(v - target), v))


def _floats(value: Any) -> tuple[float, ...]:
    """A recorded number or list of numbers, as a tuple of floats."""
    return tuple(float(v) for v in (value if isinstance(value, list | tuple) else (value,)))
