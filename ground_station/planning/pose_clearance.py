"""Where a constellation's cameras may be among the buildings.

A pose is **unsafe** when a building stands within the scene's camera clearance
(``min_distance_m``, which its own wall keeps too) of it, or under it, with its roof
less than ROOF_CLEARANCE_M below the pose (the legs' clearance over roofs,
:mod:`roof_clearance`): a camera inside a neighbour, or brushing its wall. A camera's view
is **occluded** when a building other than its wall's cuts the sight from the camera
to one of its row's corners or middle points. The wall rows are solved in their own
frame, once per length and height (:mod:`wall_rows`); a constellation that is unsafe
or occluded where its wall stands is solved again for that wall with
:meth:`Surroundings.judge` as a constraint: unsafe candidates are out, occluded ones
come after every clear one.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import shapely

from protocol.plan import Segment
from protocol.scene import Scene

from .roof_clearance import ROOF_CLEARANCE_M, Roofs

CLEAR, OCCLUDED, UNSAFE = 0.0, 1.0, np.inf
SIGHT_SHRINK_M = 0.05          # a sight line along a face or ending on a wall does not cut it
ROW_TARGETS = (0.0, 0.5, 1.0)  # along and up the row: its corners, its edges' middles and its centre

Judge = Callable[[np.ndarray, np.ndarray, np.ndarray, float, float], np.ndarray]


class Surroundings(Roofs):
    """The scene's buildings, indexed for the pose and sight queries too."""

    def __init__(self, scene: Scene) -> None:
        super().__init__(scene)
        self.cores = shapely.buffer(np.array(self.polygons, dtype=object), -SIGHT_SHRINK_M)
        self.core_tree = shapely.STRtree(self.cores)
        self.clearance_m = scene.min_distance_m

    def unsafe(self, ne: np.ndarray, alt_m: np.ndarray) -> np.ndarray:
        """(N,) for poses at ``ne`` (N, 2) and ``alt_m`` (N,): a roof within the
        clearance that is not ROOF_CLEARANCE_M below."""
        ne = np.asarray(ne, float).reshape(-1, 2)
        out = np.zeros(len(ne), bool)
        if not len(self.heights) or not len(ne):
            return out
        pose, building = self.tree.query(shapely.points(ne), predicate="dwithin", distance=self.clearance_m - 1e-6)
        near = self.heights[building] > np.asarray(alt_m, float).reshape(-1)[pose] - ROOF_CLEARANCE_M
        np.logical_or.at(out, pose[near], True)
        return out

    def blocked(self, from_ned: np.ndarray, to_ned: np.ndarray) -> np.ndarray:
        """(N,) for sight lines from ``from_ned`` to ``to_ned`` (N, 3, NED): a building
        cut below its roof anywhere short of the far end."""
        a, b = np.asarray(from_ned, float).reshape(-1, 3), np.asarray(to_ned, float).reshape(-1, 3)
        out = np.zeros(len(a), bool)
        if not len(self.heights) or not len(a):
            return out
        lines = shapely.linestrings(np.stack([a[:, :2], b[:, :2]], axis=1))
        line, building = self.core_tree.query(lines, predicate="intersects")
        if not len(line):
            return out
        cut = shapely.intersection(lines[line], self.cores[building])
        q, which = shapely.get_coordinates(cut, return_index=True)
        li, bi = line[which], building[which]
        run = b[li, :2] - a[li, :2]
        t = np.einsum("ij,ij->i", q - a[li, :2], run) / np.maximum(np.einsum("ij,ij->i", run, run), 1e-12)
        height = -(a[li, 2] + t * (b[li, 2] - a[li, 2]))
        hit = (height < self.heights[bi] - 1e-6) & (t < 1 - 1e-9)
        np.logical_or.at(out, li[hit], True)
        return out

    def judge(self, seg: Segment) -> Judge:
        """For the wall row solver (:func:`wall_rows.solve_row`): each candidate's
        (cameras ``xs`` (N, k) along the wall, distance ``y`` (N,), altitude ``alt``
        (N,), the row from ``z0`` to ``z1`` m) CLEAR, OCCLUDED or UNSAFE."""
        a, d, n = np.asarray(seg.start, float), seg.direction, seg.normal

        def penalties(xs: np.ndarray, y: np.ndarray, alt: np.ndarray, z0: float, z1: float) -> np.ndarray:
            xs = np.asarray(xs, float)
            cams = a + xs[..., None] * d + np.asarray(y, float)[:, None, None] * n           # (N, k, 2)
            cam_alt = np.broadcast_to(np.asarray(alt, float)[:, None], xs.shape)
            pen = np.where(self.unsafe(cams.reshape(-1, 2), cam_alt.reshape(-1)).reshape(xs.shape).any(axis=1),
                           UNSAFE, CLEAR)
            s, z = np.meshgrid(np.multiply(ROW_TARGETS, seg.length_m), z0 + np.multiply(ROW_TARGETS, z1 - z0))
            targets = np.column_stack([a + s.reshape(-1, 1) * d, -z.reshape(-1)])          # (T, 3)
            cam_ned = np.concatenate([cams, -cam_alt[..., None]], axis=-1).reshape(-1, 1, 3)
            src = np.broadcast_to(cam_ned, (len(cam_ned), len(targets), 3)).reshape(-1, 3)
            dst = np.broadcast_to(targets, (len(cam_ned), len(targets), 3)).reshape(-1, 3)
            hidden = self.blocked(src, dst).reshape(len(xs), -1).any(axis=1)
            return np.where(np.isinf(pen), UNSAFE, np.where(hidden, OCCLUDED, CLEAR))

        return penalties
