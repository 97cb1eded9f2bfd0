"""The surveyed region: a latitude/longitude box or a GeoJSON (Multi)Polygon (RFC 7946)."""

from __future__ import annotations

import itertools
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uwmarl_cli.errors import InputError, OptionError, reading

#: A ring as an (n, 2) array of (lon, lat) in degrees, closed (first vertex == last).
Ring = np.ndarray
#: One polygon: its exterior ring followed by its holes.
Polygon = tuple[Ring, ...]


@dataclass(frozen=True)
class Region:
    """A region in WGS 84: a latitude/longitude box, optionally cut to polygons inside it."""

    south_deg: float
    west_deg: float
    north_deg: float
    east_deg: float
    polygons: tuple[Polygon, ...] = ()  # empty: the whole box

    @property
    def center_latlon(self) -> tuple[float, float]:
        """The centre of the latitude/longitude box."""
        return (self.south_deg + self.north_deg) / 2.0, (self.west_deg + self.east_deg) / 2.0

    def contains(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> np.ndarray:
        """Return which points lie inside the region (polygons: even-odd rule, holes excluded)."""
        lat = np.asarray(lat_deg, dtype=np.float64)
        lon = np.asarray(lon_deg, dtype=np.float64)
        if not self.polygons:
            return (
                (lat >= self.south_deg)
                & (lat <= self.north_deg)
                & (lon >= self.west_deg)
                & (lon <= self.east_deg)
            )
        inside = np.zeros(lat.shape, dtype=bool)
        for polygon in self.polygons:
            in_polygon = _in_ring(polygon[0], lon, lat)
            for hole in polygon[1:]:
                in_polygon &= ~_in_ring(hole, lon, lat)
            inside |= in_polygon
        return inside


def bbox_region(bbox: tuple[float, float, float, float]) -> Region:
    """Make a box region from two opposite corners (LAT1, LON1, LAT2, LON2) in degrees."""
    lat1, lon1, lat2, lon2 = bbox
    text = ",".join(f"{v:g}" for v in bbox)
    for lat in (lat1, lat2):
        if not -90.0 <= lat <= 90.0:
            raise OptionError("bbox", text, f"latitude {lat:g} is outside [-90, 90]")
    for lon in (lon1, lon2):
        if not -180.0 <= lon <= 180.0:
            raise OptionError("bbox", text, f"longitude {lon:g} is outside [-180, 180]")
    if lat1 == lat2 or lon1 == lon2:
        raise OptionError("bbox", text, "empty region (zero height or width)")
    return Region(min(lat1, lat2), min(lon1, lon2), max(lat1, lat2), max(lon1, lon2))


def read_region_geojson(path: Path) -> Region:
    """Read a Polygon or MultiPolygon (bare, in a Feature, or the one Feature of a collection)."""
    with reading(path):
        text = path.read_text(encoding="utf-8")
    try:
        doc = json.loads(text)
    except ValueError as exc:
        raise InputError(path, f"invalid GeoJSON: not readable JSON ({exc})") from None
    geometry = _geometry(path, doc)
    kind = geometry.get("type")
    coords = geometry.get("coordinates")
    polygons: tuple[Polygon, ...]
    if kind == "Polygon":
        polygons = (_polygon(path, coords, "coordinates"),)
    elif kind == "MultiPolygon":
        if not isinstance(coords, list) or not coords:
            raise InputError(path, "invalid GeoJSON: MultiPolygon 'coordinates' must be a non-empty list")
        polygons = tuple(_polygon(path, p, f"coordinates[{i}]") for i, p in enumerate(coords))
    else:
        raise InputError(path, f"invalid GeoJSON: geometry type {kind!r}; expected Polygon or MultiPolygon")
    exteriors = np.concatenate([p[0] for p in polygons])
    west, south = exteriors.min(axis=0)
    east, north = exteriors.max(axis=0)
    if west == east or south == north:
        raise InputError(path, "empty region: the polygon has zero width or height")
    return Region(float(south), float(west), float(north), float(east), polygons)


def _geometry(path: Path, doc: Any) -> dict[str, Any]:
    """Find the one geometry of a GeoJSON document."""
    if not isinstance(doc, dict):
        raise InputError(path, "invalid GeoJSON: the top level is not an object")
    if doc.get("type") == "FeatureCollection":
        features = doc.get("features")
        if not isinstance(features, list) or len(features) != 1:
            count = len(features) if isinstance(features, list) else "no"
            raise InputError(
                path, f"invalid GeoJSON: FeatureCollection has {count} features; expected exactly 1"
            )
        doc = features[0]
    if isinstance(doc, dict) and doc.get("type") == "Feature":
        doc = doc.get("geometry")
    if not isinstance(doc, dict) or "type" not in doc:
        raise InputError(path, "invalid GeoJSON: no geometry object with a 'type'")
    return doc


def _polygon(path: Path, rings: Any, where: str) -> Polygon:
    """Validate one polygon's rings: positions of (lon, lat) in range, at least 4, closed."""
    if not isinstance(rings, list) or not rings:
        raise InputError(path, f"invalid GeoJSON: {where} must be a non-empty list of rings")
    out = []
    for i, ring in enumerate(rings):
        try:
            arr = np.array([[float(p[0]), float(p[1])] for p in ring], dtype=np.float64)
        except (TypeError, ValueError, IndexError):
            raise InputError(
                path, f"invalid GeoJSON: {where}[{i}] is not a list of [lon, lat] positions"
            ) from None
        if len(arr) < 4:
            raise InputError(
                path, f"invalid GeoJSON: {where}[{i}] has {len(arr)} positions; a ring needs at least 4"
            )
        if not np.array_equal(arr[0], arr[-1]):
            raise InputError(path, f"invalid GeoJSON: {where}[{i}] is not closed (first position != last)")
        if not (
            np.isfinite(arr).all() and (np.abs(arr[:, 0]) <= 180).all() and (np.abs(arr[:, 1]) <= 90).all()
        ):
            raise InputError(
                path, f"invalid GeoJSON: {where}[{i}] has a position outside lon [-180, 180], lat [-90, 90]"
            )
        out.append(arr)
    return tuple(out)


def _in_ring(ring: Ring, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Even-odd ray casting: is each (x, y) inside the closed ring?"""
    inside = np.zeros(x.shape, dtype=bool)
    for (x0, y0), (x1, y1) in itertools.pairwise(ring):
        if y0 == y1:
            continue  # a horizontal edge never crosses the horizontal ray
        crosses = (y0 > y) != (y1 > y)
        x_cross = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (x < x_cross)
    return inside
