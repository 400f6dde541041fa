"""The altitude each leg is flown at: no lower than either end's capture altitude, and
ROOF_CLEARANCE_M over every roof the formation could pass over (the hull of both
constellations' poses, widened by CORRIDOR_M)."""
from __future__ import annotations

import numpy as np

from protocol.scene import Scene

ROOF_CLEARANCE_M = 5.0
CORRIDOR_M = 3.0


class Roofs:
    """The scene's buildings, indexed for the corridor queries."""

    def __init__(self, scene: Scene) -> None:
        from shapely import STRtree
        from shapely.geometry import Polygon
        shapes = [(Polygon(c.corners()), c.height_m) for c in scene.cuboids] + \
                 [(Polygon(f.points), f.height_m) for f in scene.polygons]
        self.polygons = [p for p, _ in shapes]
        self.heights = np.array([h for _, h in shapes], float)
        self.tree = STRtree(self.polygons)

    def highest_under(self, points_ne: np.ndarray) -> float:
        """The tallest roof within CORRIDOR_M of the hull of ``points_ne`` (0 if none)."""
        from shapely.geometry import MultiPoint
        corridor = MultiPoint([tuple(p) for p in points_ne]).convex_hull.buffer(CORRIDOR_M)
        hit = self.tree.query(corridor, predicate="intersects")
        return float(self.heights[hit].max()) if len(hit) else 0.0

    def cruise_altitude_m(self, from_ne: np.ndarray, to_ne: np.ndarray, from_alt_m: float, to_alt_m: float) -> float:
        roof = self.highest_under(np.concatenate([from_ne, to_ne]))
        return max(from_alt_m, to_alt_m, roof + ROOF_CLEARANCE_M if roof > 0 else 0.0)
