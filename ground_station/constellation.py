"""Stereo constellation planning for one segment (paper IV-A, Eq. 5, Fig. 5).

In the segment's frame (start at the origin, the wall along +x, its visible side
toward +y) a constellation is (x1, y1, x2): both cameras at distance y1, the leader
at x1, the follower at x2, both looking at the wall.

The problem separates: the matching cost depends on the baseline b = x2 - x1 only;
for a given b the depth error falls as the cameras come closer to the wall and is
symmetric about the segment's middle, so the optimum centres the pair and takes the
smallest distance at which both cameras still see the whole segment. What is left is
a one-dimensional bounded minimisation over b (:func:`solve_reduced`). The general
three-variable SLSQP (:func:`solve_full`) is kept to check that reduction.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from protocol.errors import PlanningError
from protocol.plan import Constellation, Pose, Segment
from protocol.plan import Limits as PlanLimits
from protocol.scene import Scene

from .camera_model import d_max, depth_error, l_max, match_cost, view_angle_deg

SAMPLES = 21   # evenly spread wall points for J_depth


@dataclass(frozen=True)
class Limits(PlanLimits):
    """The plan's limits and what planning derives from them."""
    tan_half: float = math.tan(math.radians(30.0))      # tan(alpha / 2) of the capture camera

    @classmethod
    def of(cls, scene: Scene) -> "Limits":
        dm = d_max(scene.camera, scene.min_resolution_px_per_m)
        lm = l_max(scene.camera, scene.min_resolution_px_per_m)
        return cls(dm, lm, lm, scene.min_distance_m, scene.min_baseline_m,
                   math.tan(math.radians(scene.camera.aperture_deg) / 2))

    def for_plan(self) -> PlanLimits:
        return PlanLimits(round(self.d_max_m, 4), round(self.l_max_m, 4), round(self.b_max_m, 4),
                          self.d_min_m, self.b_min_m)


@dataclass(frozen=True)
class LocalSolution:
    """A constellation in the segment's frame with its cost terms."""
    x1: float
    y1: float
    x2: float
    depth: float
    match: float
    total: float


def cost(scene: Scene, length_m: float, x1: float, y1: float, x2: float) -> tuple[float, float, float]:
    """Eq. 5 terms (depth, match, total) of constellation (x1, y1, x2) on a wall of ``length_m``."""
    s = np.linspace(0.0, length_m, SAMPLES)
    j_depth = float(np.mean(depth_error(scene.camera, x1, x2, y1, s)))
    j_match = float(match_cost(view_angle_deg(x2 - x1, scene.flight_altitude_m)))
    w1, w2 = scene.weights
    return j_depth, j_match, w1 * j_depth + w2 * j_match


def feasible(lim: Limits, length_m: float, x1: float, y1: float, x2: float, tol: float = 1e-6) -> bool:
    b = x2 - x1
    return (lim.d_min_m - tol <= y1 <= lim.d_max_m + tol and lim.b_min_m - tol <= b <= lim.b_max_m + tol
            and x2 - y1 * lim.tan_half <= tol and x1 + y1 * lim.tan_half >= length_m - tol)


def _distance_for(lim: Limits, length_m: float, b: float) -> float:
    """The closest distance at which a centred pair of baseline b sees the whole wall."""
    return max(lim.d_min_m, (length_m + b) / (2 * lim.tan_half))


def solve_reduced(scene: Scene, length_m: float, lim: Limits | None = None) -> LocalSolution:
    """Optimal constellation by the one-dimensional reduction (module docstring)."""
    lim = lim or Limits.of(scene)
    b_hi = min(lim.b_max_m, 2 * lim.d_max_m * lim.tan_half - length_m)
    if lim.d_min_m > lim.d_max_m:
        raise PlanningError(f"the minimum distance {lim.d_min_m} m exceeds d_max = {lim.d_max_m:.2f} m")
    if b_hi < lim.b_min_m - 1e-9:
        raise PlanningError(f"a {length_m:.2f} m wall cannot be seen whole by a pair with "
                            f"baseline >= {lim.b_min_m} m within d_max = {lim.d_max_m:.2f} m")
    b_hi = max(b_hi, lim.b_min_m)

    def total(b: float) -> float:
        y = _distance_for(lim, length_m, b)
        return cost(scene, length_m, (length_m - b) / 2, y, (length_m + b) / 2)[2]

    if b_hi - lim.b_min_m < 1e-6:
        b = lim.b_min_m
    else:
        res = minimize_scalar(total, bounds=(lim.b_min_m, b_hi), method="bounded",
                              options={"xatol": 1e-3})
        b = float(res.x)
        for edge in (lim.b_min_m, b_hi):   # the optimum may sit on a bound
            if total(edge) < total(b):
                b = edge
    y = _distance_for(lim, length_m, b)
    x1, x2 = (length_m - b) / 2, (length_m + b) / 2
    return LocalSolution(x1, y, x2, *cost(scene, length_m, x1, y, x2))


def solve_full(scene: Scene, length_m: float, lim: Limits | None = None,
               start: tuple[float, float, float] | None = None) -> LocalSolution:
    """Optimal constellation by SLSQP over (x1, y1, x2) with every constraint explicit."""
    lim = lim or Limits.of(scene)
    if start is None:
        r = solve_reduced(scene, length_m, lim)
        start = (r.x1, r.y1, r.x2)
    cons = [
        {"type": "ineq", "fun": lambda v: v[2] - v[0] - lim.b_min_m},
        {"type": "ineq", "fun": lambda v: lim.b_max_m - (v[2] - v[0])},
        {"type": "ineq", "fun": lambda v: v[1] * lim.tan_half - v[2]},
        {"type": "ineq", "fun": lambda v: v[0] + v[1] * lim.tan_half - length_m},
    ]
    res = minimize(lambda v: cost(scene, length_m, *v)[2], np.asarray(start, float), method="SLSQP",
                   bounds=[(None, None), (lim.d_min_m, lim.d_max_m), (None, None)],
                   constraints=cons, options={"ftol": 1e-10, "maxiter": 200})
    x1, y1, x2 = (float(v) for v in res.x)
    if not feasible(lim, length_m, x1, y1, x2, tol=1e-5):
        raise PlanningError(f"SLSQP found no feasible constellation ({res.message})")
    return LocalSolution(x1, y1, x2, *cost(scene, length_m, x1, y1, x2))


def to_world(segment: Segment, sol: LocalSolution, cid: int) -> Constellation:
    """Fig. 5 step 3: the inverse transform; each yaw faces the wall."""
    a, d, n = np.asarray(segment.start), segment.direction, segment.normal
    p1 = a + sol.x1 * d + sol.y1 * n
    p2 = a + sol.x2 * d + sol.y1 * n
    yaw = math.degrees(math.atan2(-n[1], -n[0])) % 360.0
    poses = (Pose(float(p1[0]), float(p1[1]), yaw), Pose(float(p2[0]), float(p2[1]), yaw))
    return Constellation(cid, segment.id, poses, sol.x2 - sol.x1, sol.y1, sol.depth, sol.match, sol.total)


def plan_constellations(scene: Scene, segments: list[Segment]) -> list[Constellation]:
    """One constellation per segment; infeasible segments are named in one error."""
    lim = Limits.of(scene)
    out, failed = [], []
    for seg in segments:
        try:
            out.append(to_world(seg, solve_reduced(scene, seg.length_m, lim), len(out)))
        except PlanningError as exc:
            failed.append(f"segment {seg.id}: {exc}")
    if failed:
        raise PlanningError("no feasible constellation for " + "; ".join(failed))
    return out
