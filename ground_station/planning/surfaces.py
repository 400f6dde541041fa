"""Visible wall segments of a scene (paper III-A) and their partition by l_max."""
from __future__ import annotations

import math
import numpy as np

from protocol.plan import Segment
from protocol.scene import Cuboid, Scene, building_outlines

TOUCH_TOL_M = 1e-3      # walls closer than this touch
MIN_SEGMENT_M = 0.05    # shorter visible pieces are dropped as slivers
STRAIGHT_TOL_M = 0.01   # corners that bend a wall by less than this are not corners


def _inside_interval(a: np.ndarray, b: np.ndarray, cub: Cuboid, tol: float) -> tuple[float, float] | None:
    """Parameter interval [t0, t1] of segment a->b inside the footprint grown by ``tol``."""
    c, s = math.cos(math.radians(cub.yaw_deg)), math.sin(math.radians(cub.yaw_deg))
    rot = np.array([[c, s], [-s, c]])
    pa, pb = rot @ (a - cub.center), rot @ (b - cub.center)
    t0, t1 = 0.0, 1.0
    for axis in range(2):
        half = cub.size[axis] / 2 + tol
        p, d = pa[axis], pb[axis] - pa[axis]
        if abs(d) < 1e-12:
            if abs(p) > half:
                return None
            continue
        lo, hi = sorted(((-half - p) / d, (half - p) / d))
        t0, t1 = max(t0, lo), min(t1, hi)
        if t0 >= t1:
            return None
    return t0, t1


def _subtract(intervals: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The parts of [0, 1] outside every interval."""
    free, cursor = [], 0.0
    for lo, hi in sorted(intervals):
        if lo > cursor:
            free.append((cursor, lo))
        cursor = max(cursor, hi)
    if cursor < 1.0:
        free.append((cursor, 1.0))
    return free


def visible_segments(scene: Scene) -> list[Segment]:
    """The visible walls: for cuboids alone, every footprint edge less the parts touching
    or inside another footprint; with footprints of any shape, the boundary of the union
    of all footprints (:func:`union_walls`)."""
    return union_walls(scene) if scene.polygons else cuboid_walls(scene)


def union_walls(scene: Scene) -> list[Segment]:
    """The outer boundary of the union of every footprint, concave corners included, one
    segment per straight wall, counter-clockwise (outward normals). A segment's
    ``cuboid`` is the index of its block (a connected part of the union), ``face`` the
    wall's index around it. Holes (courtyards) are not walls: the formation flies outside."""
    from shapely.geometry import Polygon
    from shapely.geometry.polygon import orient
    from shapely.ops import unary_union
    shapes = [Polygon(ring) for ring, _ in building_outlines(scene.cuboids, scene.polygons)]
    union = unary_union(shapes)
    blocks = sorted(getattr(union, "geoms", [union]), key=lambda g: (g.bounds[0], g.bounds[1]))
    out: list[Segment] = []
    for bi, block in enumerate(blocks):
        ring = np.asarray(orient(Polygon(block.exterior).simplify(STRAIGHT_TOL_M), sign=1.0).exterior.coords)[:-1]
        for face in range(len(ring)):
            a, b = ring[face], ring[(face + 1) % len(ring)]
            if np.linalg.norm(b - a) >= MIN_SEGMENT_M:
                out.append(Segment(len(out), (float(a[0]), float(a[1])), (float(b[0]), float(b[1])), bi, face))
    return out


def cuboid_walls(scene: Scene) -> list[Segment]:
    """Every cuboid's footprint edge less the parts touching or inside another footprint."""
    from shapely import STRtree, box
    out: list[Segment] = []
    rings = [c.corners() for c in scene.cuboids]
    tree = STRtree([box(*r.min(axis=0), *r.max(axis=0)) for r in rings])      # only neighbours can block a wall
    for ci, cub in enumerate(scene.cuboids):
        ring = rings[ci]
        near = [int(j) for j in tree.query(box(*(ring.min(axis=0) - 1.0), *(ring.max(axis=0) + 1.0))) if j != ci]
        for face in range(4):
            a, b = ring[face], ring[(face + 1) % 4]
            blocked = [iv for oj in sorted(near)
                       if (iv := _inside_interval(a, b, scene.cuboids[oj], TOUCH_TOL_M)) is not None]
            length = float(np.linalg.norm(b - a))
            for lo, hi in _subtract(blocked):
                if (hi - lo) * length < MIN_SEGMENT_M:
                    continue
                p, q = a + lo * (b - a), a + hi * (b - a)
                out.append(Segment(len(out), (float(p[0]), float(p[1])), (float(q[0]), float(q[1])), ci, face))
    return out


def wall_height_m(scene: Scene, seg: Segment) -> float:
    """The height of the building a segment is a wall of (the tallest footprint whose
    outline runs along the segment's middle)."""
    if not scene.polygons:
        return scene.cuboids[seg.cuboid].height_m
    from shapely.geometry import Point, Polygon
    mid = Point((np.asarray(seg.start) + np.asarray(seg.end)) / 2)
    shapes = [(Polygon(ring), h) for ring, h in building_outlines(scene.cuboids, scene.polygons)]
    return max((h for poly, h in shapes if poly.exterior.distance(mid) < 0.05), default=max(h for _, h in shapes))


def partition(segments: list[Segment], l_max_m: float) -> list[Segment]:
    """Split each segment longer than ``l_max_m`` into the fewest equal parts that fit."""
    out: list[Segment] = []
    for seg in segments:
        parts = max(1, math.ceil(seg.length_m / l_max_m - 1e-9))
        a, b = np.asarray(seg.start), np.asarray(seg.end)
        for k in range(parts):
            p, q = a + (b - a) * k / parts, a + (b - a) * (k + 1) / parts
            out.append(Segment(len(out), (float(p[0]), float(p[1])), (float(q[0]), float(q[1])),
                               seg.cuboid, seg.face))
    return out
