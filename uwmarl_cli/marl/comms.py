"""Communications and the mission clock (docs/design.md §8, the paper's Algorithm 2): the time model.

Three ways for vehicles to share Q-updates:

- `ideal`: one table read and written synchronously (the Phase-1 engine as it always was).
- `underwater`: radio does not work submerged. Vehicles learn on local copies and surface
  together every P cells, P = max(1, ⌊surface_every / slot⌋) where the slot is the longest time
  to survey a cell (the default interval, so P = 1). At the surface they exchange in ID-token
  order, one radio slot each, and dive with the shared table as their new local copy.
- `surface`: an asynchronous slotted channel. After each cell a vehicle sends ⟨ID, request⟩ in
  the next slot; alone in that slot it sends ⟨ID, data⟩ in the one after and the update is
  delivered at its end; two or more requests in one slot collide and each sender waits a random
  back-off (seeded) before requesting again: 1 … B slots after a message's first collision,
  the window doubling with each further one (binary exponential back-off, as in slotted ALOHA). A vehicle waits at its cell until its
  update is delivered; updates reach the others only on delivery.

The clock counts integer milliseconds, so every vehicle's total is exactly the sum of its
moving, sampling, surfacing (ascent + descent) and channel time (at the surface waiting for the
others, for the token, for a free slot, back-off, and its own slots). See `docs/comms.md`. The
settings, `Comms`, are options and live in `marl/options.py`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from uwmarl_cli.errors import ConfigError
from uwmarl_cli.marl.options import Comms, to_ms

#: Column order of `MissionClock.parts`.
PARTS = ("moving", "sampling", "surfacing", "channel")

#: The paper's ~6 s per cell (search it) and a BlueROV2 survey speed (see `plan.fleet`).
SAMPLE_S = 6.0
SPEED_M_S = 0.5

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


@dataclass(frozen=True)
class Survey:
    """How long a vehicle takes per cell: sampling time and the move to a neighbour at survey speed."""

    cell_width_m: float
    cell_height_m: float
    speed_m_s: float = SPEED_M_S
    sample_s: float = SAMPLE_S

    def __post_init__(self) -> None:
        """Reject a survey the clock cannot time."""
        if not (
            self.cell_width_m > 0 and self.cell_height_m > 0 and self.speed_m_s > 0 and self.sample_s >= 0
        ):
            raise ConfigError(
                f"survey: cell {self.cell_width_m} × {self.cell_height_m} m, speed {self.speed_m_s} m/s, "
                f"sampling {self.sample_s} s: need sizes and speed > 0, sampling >= 0"
            )

    @property
    def slot_s(self) -> float:
        """The longest time to survey a cell: sample it, then move across the longer cell side."""
        return self.sample_s + max(self.cell_width_m, self.cell_height_m) / self.speed_m_s

    def move_ms(self) -> np.ndarray:
        """Milliseconds of one move by each action (Left, Right cross a width; Up, Down a height)."""
        w, h = to_ms(self.cell_width_m / self.speed_m_s), to_ms(self.cell_height_m / self.speed_m_s)
        return np.array([w, w, h, h], dtype=np.int64)


@dataclass(frozen=True)
class MissionClock:
    """Per run and vehicle: where the time went (integer ms); `total_ms` == `parts.sum(-1)` exactly."""

    comms: Comms
    period: int  # cells between surfacings (underwater)
    parts: np.ndarray  # (runs, max agents, 4) int64 ms in PARTS order; 0 past a run's agents
    total_ms: np.ndarray  # (runs, max agents) int64: each vehicle's own finishing time
    surfacings: np.ndarray  # (runs,) int64
    collisions: np.ndarray  # (runs,) int64 request slots with two or more senders
    policy_ms: np.ndarray  # (runs,) int64 mission time when the policy converged; −1 never

    def mission_s(self, run: int) -> float:
        """Mission time of a run: when its last vehicle finished."""
        return float(self.total_ms[run].max()) / 1000.0

    def policy_s(self, run: int) -> float | None:
        """Mission time at policy convergence (None: never converged)."""
        ms = int(self.policy_ms[run])
        return None if ms < 0 else ms / 1000.0


def backoff_key(seed: int) -> np.uint64:
    """The key of a run's back-off stream, from a numpy generator seeded with [seed, 2].

    Exploration uses [seed] and start cells [seed, 1], so back-offs never shift either.
    """
    return np.uint64(np.random.default_rng([seed, 2]).integers(0, 2**63))


@njit(cache=True, error_model="numpy")
def backoff_uniform(key: np.uint64, n: np.uint64) -> float:
    """Return the `n`-th uniform in [0, 1) of the stream `key` (SplitMix64, counter-based).

    A counter-based stream lets the kernel draw as many back-offs as collisions happen, which
    no block of uniforms drawn up front can know.
    """
    z = key + (n + np.uint64(1)) * _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True, error_model="numpy")
def underwater_clock(
    legs: np.ndarray,
    n_steps: np.ndarray,
    sample_ms: np.ndarray,
    lead_ms: np.ndarray,
    period: int,
    surfacing_ms: int,
    slot_ms: int,
    parts: np.ndarray,
    total: np.ndarray,
    team_ms: np.ndarray,
) -> int:
    """Time a synchronous underwater mission; return the number of surfacings.

    Vehicle k first travels `lead_ms[k]`, then for each of its `n_steps[k]` cells samples for
    `sample_ms[k]`, after every `period`-th cell surfaces with the others still working (when
    there are two or more), and moves for `legs[k, t]`. At a surfacing the exchange starts when
    the last vehicle is up and takes one slot per vehicle in ID order; all dive together.
    `parts` (K, 4) and `total` (K,) are filled; `team_ms[t]` is the latest clock after step t.
    """
    k_all = n_steps.size
    ascent = surfacing_ms // 2
    descent = surfacing_ms - ascent
    clock = lead_ms.copy()
    for k in range(k_all):
        parts[k, 0] += lead_ms[k]
    surfacings = 0
    for t in range(legs.shape[1]):
        active = 0
        for k in range(k_all):
            if t < n_steps[k]:
                active += 1
                clock[k] += sample_ms[k]
                parts[k, 1] += sample_ms[k]
        if active >= 2 and (t + 1) % period == 0:
            surfacings += 1
            start = 0
            for k in range(k_all):
                if t < n_steps[k]:
                    start = max(start, clock[k] + ascent)
            end = start + active * slot_ms
            for k in range(k_all):
                if t < n_steps[k]:
                    parts[k, 3] += end - (clock[k] + ascent)
                    parts[k, 2] += surfacing_ms
                    clock[k] = end + descent
        latest = 0
        for k in range(k_all):
            if t < n_steps[k]:
                clock[k] += legs[k, t]
                parts[k, 0] += legs[k, t]
            latest = max(latest, clock[k])
        if t < team_ms.size:
            team_ms[t] = latest
    for k in range(k_all):
        total[k] = clock[k]
    return surfacings
