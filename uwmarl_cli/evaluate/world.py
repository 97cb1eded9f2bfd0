"""Truth worlds: a scenario's water for one seed, known at every point and time.

Local frame: metres east (x) and north (y) of the region's centre, time in seconds since the
Phase-0 survey began. The mean field is the base temperature, a linear gradient, a slow drift
and each patch's mean anomaly; the local variability is the standard deviation of the water's
small-scale fluctuation, which only patches have. A patch is a smooth bump
(1 − (d/r)²)² of radius r centred anywhere in the region (drawn uniformly, so never aligned to
the planning grid); overlapping patches add their anomalies and their variances.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uwmarl_cli.evaluate.scenario import Range, Scenario

#: Readings are written as the Bar30's MAVLink field stores them: whole hundredths of a °C.
QUANTUM_C = 0.01


@dataclass(frozen=True)
class TruePatch:
    """One patch of strong small-scale variability."""

    x_m: float
    y_m: float
    radius_m: float
    std_c: float  # fluctuation std at the centre
    anomaly_c: float  # mean offset at the centre


@dataclass(frozen=True)
class World:
    """The water of one scenario and seed."""

    scenario: Scenario
    patches: tuple[TruePatch, ...]

    def _bumps(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """(patches, points) weight of each patch at each point: 1 at its centre, 0 from its radius on."""
        out = np.zeros((len(self.patches), np.size(x_m)))
        for k, p in enumerate(self.patches):
            d2 = ((np.ravel(x_m) - p.x_m) ** 2 + (np.ravel(y_m) - p.y_m) ** 2) / p.radius_m**2
            out[k] = np.where(d2 < 1.0, (1.0 - d2) ** 2, 0.0)
        return out

    def mean_c(self, x_m: np.ndarray, y_m: np.ndarray, t_s: float | np.ndarray) -> np.ndarray:
        """The mean temperature (°C) at each point and time."""
        s = self.scenario
        x, y = np.ravel(x_m), np.ravel(y_m)
        t = s.base_c + s.east_gradient_c_per_m * x + s.north_gradient_c_per_m * y
        t = t + s.drift_c_per_h * np.ravel(np.broadcast_to(t_s, np.shape(x_m))) / 3600.0
        anomalies = np.array([p.anomaly_c for p in self.patches])
        return t + anomalies @ self._bumps(x, y) if self.patches else t

    def std_c(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """The local variability: std (°C) of the water's small-scale fluctuation at each point."""
        if not self.patches:
            return np.zeros(np.size(x_m))
        stds = np.array([p.std_c for p in self.patches])
        return np.sqrt((stds[:, None] ** 2 * self._bumps(x_m, y_m) ** 2).sum(axis=0))

    def measure_c(
        self, x_m: np.ndarray, y_m: np.ndarray, t_s: np.ndarray, rng: np.random.Generator
    ) -> np.ndarray:
        """What the sensor reads: mean, fluctuation and sensor noise, in whole hundredths of a °C."""
        std = np.hypot(self.std_c(x_m, y_m), self.scenario.sensor_noise_c)
        value = self.mean_c(x_m, y_m, t_s) + std * rng.standard_normal(np.size(x_m))
        return np.round(value / QUANTUM_C) * QUANTUM_C

    def in_patch(self, x_m: np.ndarray, y_m: np.ndarray, which: int | None = None) -> np.ndarray:
        """Whether each point lies inside any patch (or inside patch `which`)."""
        bumps = self._bumps(x_m, y_m) > 0
        return np.asarray(bumps[which] if which is not None else bumps.any(axis=0), dtype=bool)

    @property
    def top_patch(self) -> int:
        """Index of the patch of highest variability (the first among equals)."""
        return int(np.argmax([p.std_c for p in self.patches]))


def draw_world(scenario: Scenario, seed: int) -> World:
    """Draw the patches of `scenario` for `seed`: count, radius, strength and an off-grid centre each."""
    rng = np.random.default_rng([seed, 0x7EA7])
    low, high = scenario.patch_count
    n = int(rng.integers(low, high + 1))
    patches = []
    for _ in range(n):
        r = _draw(rng, scenario.patch_radius_m)
        half_w, half_h = scenario.width_m / 2 - r, scenario.height_m / 2 - r
        patches.append(
            TruePatch(
                x_m=float(rng.uniform(-half_w, half_w)),
                y_m=float(rng.uniform(-half_h, half_h)),
                radius_m=r,
                std_c=_draw(rng, scenario.patch_std_c),
                anomaly_c=_draw(rng, scenario.patch_anomaly_c),
            )
        )
    return World(scenario, tuple(patches))


def _draw(rng: np.random.Generator, r: Range) -> float:
    return float(rng.uniform(r.low, r.high))


def truth_grid(scenario: Scenario) -> tuple[np.ndarray, np.ndarray, tuple[int, int]]:
    """Cell centres (x, y flattened row-major from the south-west) of the truth grid and its (rows, cols)."""
    longer = max(scenario.width_m, scenario.height_m)
    step = longer / scenario.truth_cells
    cols = max(1, round(scenario.width_m / step))
    rows = max(1, round(scenario.height_m / step))
    xs = -scenario.width_m / 2 + (np.arange(cols) + 0.5) * scenario.width_m / cols
    ys = -scenario.height_m / 2 + (np.arange(rows) + 0.5) * scenario.height_m / rows
    gx, gy = np.meshgrid(xs, ys)
    return gx.ravel(), gy.ravel(), (rows, cols)
