"""The scene's true surface, as the plan holds it: the ground (z = 0), every
building's walls (its footprint's edges from the ground to its height) and its roof.
Distances to it and closest points on it (for the model's precision and its
alignment), and samples over the visible walls (for its recall).

Everything in the mission frame (north, east, down); heights are up.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from protocol.plan import Plan, Segment
from protocol.scene import building_outlines

CHUNK_POINTS = 500_000           # points evaluated at once
CULL_M = 3.0                     # a building's walls are measured to the points within this of its
                                 # footprint's box; a distance beyond may be reported longer (ground, roof)


@dataclass(frozen=True)
class WallRow:
    """A wall row in the mission frame: from ``a`` along ``dir`` for ``length_m``,
    heights ``bottom_m``..``top_m`` above the ground, outward ``normal`` (north, east)."""
    a: np.ndarray
    dir: np.ndarray
    normal: np.ndarray
    length_m: float
    bottom_m: float
    top_m: float

    @classmethod
    def of(cls, seg: Segment, plan: Plan) -> "WallRow":
        top = seg.top_m if seg.top_m is not None else building_height(plan, seg)
        return cls(np.asarray(seg.start, float), seg.direction, seg.normal, seg.length_m, seg.bottom_m, top)

    def cells(self, cell_m: float) -> tuple[int, int]:
        """How many cells of ``cell_m`` the row has along and up."""
        return (max(1, int(np.ceil(self.length_m / cell_m))),
                max(1, int(np.ceil((self.top_m - self.bottom_m) / cell_m))))

    def samples(self, spacing_m: float) -> np.ndarray:
        """Points every ``spacing_m`` over the row (cell centres), (N, 3) NED."""
        s = np.arange(spacing_m / 2, self.length_m, spacing_m)
        z = np.arange(self.bottom_m + spacing_m / 2, self.top_m, spacing_m)
        ss, zz = np.meshgrid(s, z, indexing="ij")
        ne = self.a + ss.reshape(-1, 1) * self.dir
        return np.column_stack([ne, -zz.reshape(-1)])


def building_height(plan: Plan, seg: Segment) -> float:
    if 0 <= seg.cuboid < len(plan.cuboids) and not plan.polygons:
        return plan.cuboids[seg.cuboid].height_m
    return max([c.height_m for c in plan.cuboids] + [f.height_m for f in plan.polygons])


@dataclass(frozen=True)
class Nearest:
    """For each point: its distance to the true surface, the closest point on it and
    that face's unit normal (NED; None where only the distances were asked for) and the
    building it belongs to (the nearest building for a point on the ground)."""
    distance_m: np.ndarray
    closest_ned_m: np.ndarray | None
    normal_ned: np.ndarray | None
    building: np.ndarray


class TrueSurface:
    """The ground, walls and roofs of a plan's buildings."""

    def __init__(self, plan: Plan) -> None:
        outlines = building_outlines(plan.cuboids, plan.polygons)
        self.footprints = [shapely.Polygon(ring) for ring, _ in outlines]
        self.heights_m = np.array([h for _, h in outlines], float)
        a, b, h, owner = [], [], [], []
        for i, (ring, height) in enumerate(outlines):
            a.append(ring)
            b.append(np.roll(ring, -1, axis=0))
            h += [height] * len(ring)
            owner += [i] * len(ring)
        self.a = np.concatenate(a) if a else np.zeros((0, 2))
        self.b = np.concatenate(b) if b else np.zeros((0, 2))
        self.edge_height_m = np.array(h, float)
        self.edge_owner = np.array(owner, int)
        self.edges_of = [np.flatnonzero(self.edge_owner == b) for b in range(len(outlines))]
        for poly in self.footprints:
            shapely.prepare(poly)
        self.boxes = [(np.array(poly.bounds[:2]) - CULL_M, np.array(poly.bounds[2:]) + CULL_M)
                      for poly in self.footprints]

    @property
    def buildings(self) -> int:
        return len(self.footprints)

    def nearest(self, ned_m: np.ndarray, closest: bool = True) -> Nearest:
        """Each point's :class:`Nearest`; with ``closest`` False its distance and building
        only (in about half the time)."""
        ned_m = np.asarray(ned_m, float).reshape(-1, 3)
        if not len(ned_m):
            empty = np.zeros((0, 3)) if closest else None
            return Nearest(np.zeros(0), empty, empty, np.zeros(0, int))
        order = np.argsort(ned_m[:, 0], kind="stable")            # by north: a building's box is one slice
        by_north = ned_m[order]
        parts = [self._nearest(by_north[i:i + CHUNK_POINTS], closest) for i in range(0, len(ned_m), CHUNK_POINTS)]
        back = np.empty_like(order)
        back[order] = np.arange(len(order))
        return Nearest(*(np.concatenate(x)[back] if x[0] is not None else None for x in zip(*parts)))

    def _nearest(self, p: np.ndarray, want_closest: bool):
        n = len(p)
        up = -p[:, 2]
        best = np.abs(up)                                       # the ground, unless inside a footprint
        closest = np.column_stack([p[:, :2], np.zeros(n)]) if want_closest else None
        normal = np.tile([0.0, 0.0, -1.0], (n, 1)) if want_closest else None
        owner = np.full(n, -1)
        near_owner = np.zeros(n, int)                            # the building of the nearest wall
        wall_best = np.full(n, np.inf)
        for i, poly in enumerate(self.footprints):              # roofs, and no ground inside a footprint
            rows = self._in_box(p, i)
            inside = rows[shapely.contains_xy(poly, p[rows, 0], p[rows, 1])]
            best[inside[owner[inside] < 0]] = np.inf
            d = np.abs(up[inside] - self.heights_m[i])
            better = inside[d < best[inside]]
            best[better] = np.abs(up[better] - self.heights_m[i])
            if want_closest:
                closest[better] = np.column_stack([p[better, :2], np.full(len(better), -self.heights_m[i])])
            owner[inside] = i
        for b in range(self.buildings):                         # walls: a building's edges, its near points only
            rows = self._in_box(p, b)
            q, zq = p[rows, :2], -p[rows, 2]
            if want_closest:
                lw, closest[rows], normal[rows] = self._closest_wall(q, zq, b, best[rows],
                                                                     wall_best[rows], closest[rows], normal[rows])
            else:
                lw = np.minimum(wall_best[rows], self._wall_distance(q, zq, b))
            nearer = lw < wall_best[rows]
            best[rows] = np.minimum(best[rows], lw)
            wall_best[rows] = lw
            near_owner[rows[nearer]] = b
        owner = np.where(owner < 0, near_owner, owner)
        return best, closest, normal, owner

    def _wall_distance(self, q: np.ndarray, zq: np.ndarray, building: int) -> np.ndarray:
        """Each point's (north, east ``q``, height ``zq``) distance to the building's walls."""
        h2 = np.full(len(q), np.inf)
        for i in self.edges_of[building]:
            rel, ab, t = self._along_edge(q, i)
            dn, de = rel[:, 0] - t * ab[0], rel[:, 1] - t * ab[1]
            h2 = np.minimum(h2, dn * dn + de * de)
        dz = zq - np.clip(zq, 0.0, self.heights_m[building])      # its walls share its height
        return np.sqrt(h2 + dz * dz)

    def _along_edge(self, q: np.ndarray, edge: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The points (north, east) from the edge's start, the edge, and where along it
        (0..1) each point's foot falls."""
        rel, ab = q - self.a[edge], self.b[edge] - self.a[edge]
        return rel, ab, np.clip((rel @ ab) / (ab @ ab), 0.0, 1.0)

    def _closest_wall(self, q, zq, building, best, lw, lc, ln):
        """As :meth:`_wall_distance` from ``lw``, and where a wall is nearer than ``best``,
        its closest point and normal in ``lc`` and ``ln``."""
        for i in self.edges_of[building]:
            _, ab, t = self._along_edge(q, i)
            c = self.a[i] + t[:, None] * ab
            zc = np.clip(zq, 0.0, self.edge_height_m[i])
            d = np.sqrt(((q - c) ** 2).sum(axis=1) + (zq - zc) ** 2)
            better = d < np.minimum(best, lw)
            lc[better] = np.column_stack([c[better], -zc[better]])
            unit = ab / np.linalg.norm(ab)
            ln[better] = [unit[1], -unit[0], 0.0]
            lw = np.minimum(lw, d)
        return lw, lc, ln

    def _in_box(self, p: np.ndarray, building: int) -> np.ndarray:
        """The indices of the points (sorted by north) within CULL_M of the building's
        footprint box."""
        lo, hi = self.boxes[building]
        a, b = np.searchsorted(p[:, 0], [lo[0], hi[0]], side="left")
        east = p[a:b, 1]
        return a + np.flatnonzero((east >= lo[1]) & (east <= hi[1]))


def visible_wall_samples(plan: Plan, spacing_m: float = 0.05,
                         segments: set[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Samples every ``spacing_m`` over the plan's visible walls, ground to roof (its
    segments, or those of ``segments``; each row of a wall once): (N, 3) NED, and each
    sample's segment id."""
    pts, seg_ids = [], []
    for seg in plan.segments:
        if segments is not None and seg.id not in segments:
            continue
        s = WallRow.of(seg, plan).samples(spacing_m)
        pts.append(s)
        seg_ids.append(np.full(len(s), seg.id))
    if not pts:
        return np.zeros((0, 3)), np.zeros(0, int)
    return np.concatenate(pts), np.concatenate(seg_ids)
