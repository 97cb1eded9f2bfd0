"""Local coordinates: metres east and north of a point, and back, on the WGS84 ellipsoid."""

from __future__ import annotations

import math

import numpy as np

_WGS84_A_M = 6_378_137.0
_WGS84_E2 = 6.694379990141316e-3


def local_to_latlon(
    lat0_deg: float, lon0_deg: float, east_m: np.ndarray, north_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Return lat/lon of points given in metres east/north of (lat0, lon0), on the WGS84 ellipsoid.

    A local tangent plane with the ellipsoid's radii of curvature at lat0: within a few tens of
    metres it agrees with an azimuthal equidistant projection to micrometres, and being plain
    arithmetic it gives the same bits on every machine, which byte-identical datasets need.
    """
    meridian_m, normal_m = _radii_m(lat0_deg)
    lat = lat0_deg + np.degrees(np.asarray(north_m) / meridian_m)
    lon = lon0_deg + np.degrees(np.asarray(east_m) / (normal_m * math.cos(math.radians(lat0_deg))))
    return lat, lon


def latlon_to_local(
    lat0_deg: float, lon0_deg: float, lat_deg: np.ndarray, lon_deg: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of `local_to_latlon`: metres east and north of (lat0, lon0)."""
    meridian_m, normal_m = _radii_m(lat0_deg)
    north = np.radians(np.asarray(lat_deg) - lat0_deg) * meridian_m
    east = np.radians(np.asarray(lon_deg) - lon0_deg) * normal_m * math.cos(math.radians(lat0_deg))
    return east, north


def _radii_m(lat_deg: float) -> tuple[float, float]:
    s2 = math.sin(math.radians(lat_deg)) ** 2
    w = math.sqrt(1.0 - _WGS84_E2 * s2)
    return _WGS84_A_M * (1.0 - _WGS84_E2) / w**3, _WGS84_A_M / w
