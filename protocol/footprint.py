"""A building footprint of any shape, and the check that makes it one (a simple polygon
of some area), shared by the scene file and the map data (GeoJSON)."""
from __future__ import annotations

from dataclasses import dataclass

from .document import Reader


@dataclass(frozen=True)
class Footprint:
    """A building footprint of any shape: its outline (north, east), closed implicitly."""
    points: tuple[tuple[float, float], ...]
    height_m: float


def check_outline(points: tuple[tuple[float, float], ...], key: str, reader: Reader) -> None:
    """A footprint must be a simple polygon of some area: no crossing or touching edges."""
    from shapely.geometry import Polygon
    from shapely.validation import explain_validity
    if len(points) < 3:
        reader.fail(key, f"a footprint needs at least 3 distinct points, got {len(points)}")
    poly = Polygon(points)
    if not poly.is_valid:
        reader.fail(key, f"not a simple polygon: {explain_validity(poly)}")
    if poly.area < 1e-6:
        reader.fail(key, "the footprint has no area")
