"""The water: a temperature field with a gradient and patches of small-scale variability."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Patch:
    """A shaded patch filling one grid cell: cooler on average, rippled, and turbulent."""

    row: int
    col: int
    cooling_c: float  # mean cooling at the cell centre
    ripple_c: float  # amplitude of the spatial ripple at the centre
    ripple_wavelength_m: float
    turbulence_c: float  # std of the fast random fluctuation at the centre


@dataclass(frozen=True)
class TemperatureField:
    """Water temperature over a square region: a gentle linear gradient plus shaded patches.

    The water is taken as vertically mixed over the vehicles' depths (0–2 m), so the field
    depends on position only. Each patch is weighted by sin(πu)·sin(πv) over its cell (u, v in
    0..1), so it vanishes at the cell's edges and its extra variance stays inside the cell.
    """

    centre_c: float
    east_gradient_c_per_m: float
    north_gradient_c_per_m: float
    patches: tuple[Patch, ...]
    region_size_m: float = 8.0
    cells_per_side: int = 4
    sensor_noise_c: float = 0.01
    range_c: tuple[float, float] = (28.3, 29.4)

    @property
    def cell_size_m(self) -> float:
        """Side of one grid cell."""
        return self.region_size_m / self.cells_per_side

    def cell_of(self, east_m: np.ndarray, north_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return (row, col) of each point; -1 outside the region."""
        half = self.region_size_m / 2
        col = np.floor((np.asarray(east_m) + half) / self.cell_size_m).astype(np.int64)
        row = np.floor((half - np.asarray(north_m)) / self.cell_size_m).astype(np.int64)
        outside = (col < 0) | (col >= self.cells_per_side) | (row < 0) | (row >= self.cells_per_side)
        return np.where(outside, -1, row), np.where(outside, -1, col)

    def _weight(self, patch: Patch, east_m: np.ndarray, north_m: np.ndarray) -> np.ndarray:
        half = self.region_size_m / 2
        u = (east_m + half) / self.cell_size_m - patch.col
        v = (half - north_m) / self.cell_size_m - patch.row
        inside = (u >= 0) & (u <= 1) & (v >= 0) & (v <= 1)
        return np.where(inside, np.sin(np.pi * u) * np.sin(np.pi * v), 0.0)

    def mean_c(self, east_m: np.ndarray, north_m: np.ndarray) -> np.ndarray:
        """Return the field without its turbulence (°C)."""
        east_m, north_m = np.asarray(east_m, float), np.asarray(north_m, float)
        t = self.centre_c + self.east_gradient_c_per_m * east_m + self.north_gradient_c_per_m * north_m
        for p in self.patches:
            ripple = np.sin(2 * np.pi * (east_m + north_m) / p.ripple_wavelength_m)
            t = t + self._weight(p, east_m, north_m) * (p.ripple_c * ripple - p.cooling_c)
        return t

    def turbulence_std_c(self, east_m: np.ndarray, north_m: np.ndarray) -> np.ndarray:
        """Return the standard deviation of the water's fast fluctuation at each point (°C)."""
        east_m, north_m = np.asarray(east_m, float), np.asarray(north_m, float)
        std = np.zeros(np.broadcast(east_m, north_m).shape)
        for p in self.patches:
            std = std + self._weight(p, east_m, north_m) * p.turbulence_c
        return std

    def measure_c(self, east_m: np.ndarray, north_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Return what a Bar30 reads at each point: the field, its turbulence and sensor noise (°C)."""
        mean = self.mean_c(east_m, north_m)
        std = np.hypot(self.turbulence_std_c(east_m, north_m), self.sensor_noise_c)
        return mean + std * rng.standard_normal(mean.shape)
