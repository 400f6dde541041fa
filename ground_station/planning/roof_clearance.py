"""The altitude each leg is flown at: no lower than either end's capture altitude, and
ROOF_CLEARANCE_M over every roof the formation could pass over (the hull of both
constellations' poses, widened by CORRIDOR_M); and how far from its pose the descent
to the capture altitude may begin."""
from __future__ import annotations

import numpy as np

from protocol.scene import Scene, building_outlines

ROOF_CLEARANCE_M = 5.0
CORRIDOR_M = 3.0
MIN_DESCENT_RADIUS_M, DESCENT_STEP_M = 3.0, 2.0


class Roofs:
    """The scene's buildings, indexed for the corridor queries."""

    def __init__(self, scene: Scene) -> None:
        from shapely import STRtree
        from shapely.geometry import Polygon
        shapes = [(Polygon(ring), h) for ring, h in building_outlines(scene.cuboids, scene.polygons)]
        self.polygons = [p for p, _ in shapes]
        self.heights = np.array([h for _, h in shapes], float)
        self.tree = STRtree(self.polygons)

    def highest_under(self, points_ne: np.ndarray, radius_m: float = CORRIDOR_M) -> float:
        """The tallest roof within ``radius_m`` of the hull of ``points_ne`` (0 if none)."""
        from shapely.geometry import MultiPoint
        corridor = MultiPoint([tuple(p) for p in points_ne]).convex_hull.buffer(radius_m)
        hit = self.tree.query(corridor, predicate="intersects")
        return float(self.heights[hit].max()) if len(hit) else 0.0

    def descent_radius_m(self, to_ne: np.ndarray, to_alt_m: float, longest_m: float) -> float:
        """How far out from its pose a UAV may leave the cruise for the capture altitude:
        at most ``longest_m``, and no roof within that (and CORRIDOR_M) above the capture
        altitude less ROOF_CLEARANCE_M (the constellation's own wall is d_min away or more)."""
        r = longest_m
        while r > MIN_DESCENT_RADIUS_M and self.highest_under(to_ne, r + CORRIDOR_M) + ROOF_CLEARANCE_M > to_alt_m:
            r = max(MIN_DESCENT_RADIUS_M, r - DESCENT_STEP_M)
        return r

    def cruise_altitude_m(self, from_ne: np.ndarray, to_ne: np.ndarray, from_alt_m: float, to_alt_m: float) -> float:
        roof = self.highest_under(np.concatenate([from_ne, to_ne]))
        return max(from_alt_m, to_alt_m, roof + ROOF_CLEARANCE_M if roof > 0 else 0.0)
