"""Constellation planning for one segment (paper IV-A, Eq. 5, Fig. 5), for k views.

In the segment's frame (start at the origin, the wall along +x, its visible side
toward +y) a stereo constellation is (x1, y1, x2): both cameras at distance y1, the
leader at x1, the follower at x2, both looking at the wall. With k views the k
cameras stand on one line parallel to the wall, at one distance, equally spaced and
centred on the segment (:func:`solve_views`); k = 2 is the stereo case exactly.

k views, the two costs (docs/planning.md):
- J_depth at a wall point is the worst-case error E_max (Eqs. 3-4) of the
  best-conditioned pair of cameras for that point, averaged over the wall. The k views'
  triangulation is at least as good as its best pair (each pair's depth interval
  contains the true depth, so does their intersection), so this is an upper bound that
  the camera geometry of any pair can be checked against.
- J_match is over the pairs that localise against each other: every follower against
  its leader (a star), the worst of them. The leader is the middle camera, so that no
  follower is farther from it than half the line (rounded up).

The problem separates: the matching cost depends on the baseline b = x2 - x1 only;
for a given b the depth error falls as the cameras come closer to the wall and is
symmetric about the segment's middle, so the optimum centres the pair and takes the
smallest distance at which both cameras still see the whole segment. What is left is
a one-dimensional bounded minimisation over b (:func:`solve_reduced`). The general
three-variable SLSQP (:func:`solve_full`) is kept to check that reduction.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from itertools import combinations

import numpy as np
from scipy.optimize import minimize, minimize_scalar

from protocol.errors import PlanningError
from protocol.plan import Constellation, Pose, Segment
from protocol.plan import Limits as PlanLimits
from protocol.scene import Scene

from .camera_line import SAMPLES, leader_index, reach
from .camera_model import d_max, depth_error, l_max, match_cost, view_angle_deg
from .depth_budget import depth_weight, planning_depth
from .parallel import parallel_map
from .pose_clearance import CLEAR, UNSAFE, Surroundings
from .roof_clearance import ROOF_CLEARANCE_M
from .surfaces import wall_height_m
from .wall_rows import CaptureHeight, row_penalty, solve_rows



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
    return views_cost(scene, length_m, (x1, x2), y1)


def feasible(lim: Limits, length_m: float, x1: float, y1: float, x2: float, tol: float = 1e-6) -> bool:
    b = x2 - x1
    return (lim.d_min_m - tol <= y1 <= lim.d_max_m + tol and lim.b_min_m - tol <= b <= lim.b_max_m + tol
            and x2 - y1 * lim.tan_half <= tol and x1 + y1 * lim.tan_half >= length_m - tol)


def _distance_for(lim: Limits, length_m: float, b: float) -> float:
    """The closest distance at which a centred pair of baseline b sees the whole wall."""
    return max(lim.d_min_m, (length_m + b) / (2 * lim.tan_half))


def solve_reduced(scene: Scene, length_m: float, lim: Limits | None = None) -> LocalSolution:
    """Optimal stereo constellation by the one-dimensional reduction (module docstring)."""
    v = solve_views(scene, length_m, 2, lim)
    return LocalSolution(v.xs[0], v.y, v.xs[1], v.depth, v.match, v.total)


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


@dataclass(frozen=True)
class ViewSolution:
    """A constellation of k views in the segment's frame: positions along the wall
    (in order along it), their common distance, and the cost terms."""
    xs: tuple[float, ...]
    y: float
    depth: float
    match: float
    total: float

    @property
    def leader(self) -> int:
        return leader_index(len(self.xs))

    @property
    def spacing_m(self) -> float:
        return self.xs[1] - self.xs[0]


def views_cost(scene: Scene, length_m: float, xs, y: float) -> tuple[float, float, float]:
    """Eq. 5 terms (depth, match, total) of k cameras at ``xs`` along the wall, distance ``y``
    (module docstring: best pair per wall point; worst leader-follower match)."""
    s = np.linspace(0.0, length_m, SAMPLES)
    pairs = np.array(list(combinations(xs, 2)))                 # (P, 2): every pair, in order along the wall
    bound = depth_error(scene.camera, pairs[:, :1], pairs[:, 1:], y, s)
    e = planning_depth(scene.error_budget, bound, y, pairs[:, 1:] - pairs[:, :1]).min(axis=0)
    m = leader_index(len(xs))
    j_match = max(float(match_cost(view_angle_deg(abs(x - xs[m]), scene.flight_altitude_m)))
                  for j, x in enumerate(xs) if j != m)
    j_depth = float(e.mean())
    w1, w2 = scene.weights
    return j_depth, j_match, w1 * depth_weight(scene) * j_depth + w2 * j_match


def _line(length_m: float, spacing_m: float, views: int) -> tuple[float, ...]:
    return tuple(length_m / 2 + (j - (views - 1) / 2) * spacing_m for j in range(views))


def solve_views(scene: Scene, length_m: float, views: int, lim: Limits | None = None) -> ViewSolution:
    """Optimal equally spaced line of ``views`` cameras: a one-dimensional bounded
    minimisation over the spacing, each at the closest distance that keeps the whole wall
    in the outer views. Constraints: adjacent cameras (so every pair) at least b_min
    apart, every follower within b_max of the leader, the distance within d_max."""
    lim = lim or Limits.of(scene)
    gaps = views - 1
    s_hi = min(lim.b_max_m / reach(views), (2 * lim.d_max_m * lim.tan_half - length_m) / gaps)
    if lim.d_min_m > lim.d_max_m:
        raise PlanningError(f"the minimum distance {lim.d_min_m} m exceeds d_max = {lim.d_max_m:.2f} m")
    if s_hi < lim.b_min_m - 1e-9:
        raise PlanningError(f"a {length_m:.2f} m wall cannot be seen whole by {views} cameras "
                            f"{lim.b_min_m} m apart or more within d_max = {lim.d_max_m:.2f} m")
    s_hi = max(s_hi, lim.b_min_m)

    def total(spacing: float) -> float:
        return views_cost(scene, length_m, _line(length_m, spacing, views),
                          _distance_for(lim, length_m, gaps * spacing))[2]

    if s_hi - lim.b_min_m < 1e-6:
        spacing = lim.b_min_m
    else:
        res = minimize_scalar(total, bounds=(lim.b_min_m, s_hi), method="bounded", options={"xatol": 1e-3})
        spacing = float(res.x)
        for edge in (lim.b_min_m, s_hi):   # the optimum may sit on a bound
            if total(edge) < total(spacing):
                spacing = edge
    xs, y = _line(length_m, spacing, views), _distance_for(lim, length_m, gaps * spacing)
    return ViewSolution(xs, y, *views_cost(scene, length_m, xs, y))


def views_feasible(lim: Limits, length_m: float, sol: ViewSolution, tol: float = 1e-6) -> bool:
    xs, lead = np.asarray(sol.xs), sol.xs[sol.leader]
    return (lim.d_min_m - tol <= sol.y <= lim.d_max_m + tol and bool(np.all(np.diff(xs) >= lim.b_min_m - tol))
            and float(np.abs(xs - lead).max()) <= lim.b_max_m + tol
            and xs[-1] - sol.y * lim.tan_half <= tol and xs[0] + sol.y * lim.tan_half >= length_m - tol)


def to_world(segment: Segment, sol: ViewSolution, cid: int, height: CaptureHeight | None = None) -> Constellation:
    """Fig. 5 step 3: the inverse transform; each yaw faces the wall. The leader's pose
    first, then the followers' in order along the wall; with ``height``, the altitude
    and gimbal pitch of every pose and the costs in 3D."""
    a, d, n = np.asarray(segment.start), segment.direction, segment.normal
    yaw = math.degrees(math.atan2(-n[1], -n[0])) % 360.0
    pts = [a + x * d + sol.y * n for x in sol.xs]
    order = [sol.leader] + [j for j in range(len(pts)) if j != sol.leader]
    alt, pitch = (height.altitude_m, round(height.pitch_deg, 4)) if height else (None, 0.0)
    poses = tuple(Pose(float(pts[j][0]), float(pts[j][1]), yaw, alt, pitch) for j in order)
    costs = (height.depth, height.match, height.total) if height else (sol.depth, sol.match, sol.total)
    return Constellation(cid, segment.id, poses, sol.xs[-1] - sol.xs[0], sol.y, *costs)


def plan_constellations(scene: Scene, segments: list[Segment]) -> list[Constellation]:
    """One constellation of ``scene.views`` cameras per segment, in 2D (no altitude);
    infeasible segments are named in one error."""
    lim = Limits.of(scene)
    out, failed = [], []
    for seg in segments:
        try:
            out.append(to_world(seg, solve_views(scene, seg.length_m, scene.views, lim), len(out)))
        except PlanningError as exc:
            failed.append(f"segment {seg.id}: {exc}")
    if failed:
        raise PlanningError("no feasible constellation for " + "; ".join(failed))
    return out


def plan_constellations_3d(scene: Scene, segments: list[Segment], progress=lambda *_: None
                           ) -> tuple[list[Segment], list[Constellation]]:
    """One constellation per row of each segment's wall (:mod:`wall_rows`): the rows
    as segments (their height range), and their constellations with altitude and
    pitch. Walls of one length and height share one answer; many such answers are
    found by several processes (the same answers). Infeasible segments are named in
    one error. ``progress(step, done, total)``."""
    keys = [(round(seg.length_m, 6), round(wall_height_m(scene, seg), 6)) for seg in segments]
    solved = dict(zip(*_solve_walls(scene, sorted(set(keys)), progress)))
    around = Surroundings(scene)
    rows, consts, failed = [], [], []
    for seg, key in zip(segments, keys):
        found = solved[key]
        if not isinstance(found, str):
            found = _where_it_stands(scene, around, seg, found)
        if isinstance(found, str):
            failed.append(f"segment {seg.id}: {found}")
            continue
        for piece, piece_rows in found:
            for r in piece_rows:
                row = replace(piece, id=len(rows), bottom_m=r.bottom_m, top_m=r.top_m)
                rows.append(row)
                sol = ViewSolution(r.xs, r.y, r.height.depth, r.height.match, r.height.total)
                consts.append(to_world(row, sol, len(consts), r.height))
    if failed:
        raise PlanningError("no feasible constellation for " + "; ".join(failed))
    return rows, consts


SPLITS = 2                   # a wall with no safe constellation: halved, and its halves again
EXTRA_ROWS = 2               # rows more than its wall's own answer that a wall among neighbours may take


def _where_it_stands(scene: Scene, around: Surroundings, seg: Segment, rows: list, splits: int = SPLITS,
                     max_rows: int = 0) -> list[tuple[Segment, list]] | str:
    """[(``seg``, ``rows``)] (solved for any wall of its length and height) if they are
    clear where ``seg`` stands (:mod:`pose_clearance`); else the wall solved again
    among the poses that are, in up to EXTRA_ROWS rows more; if none is safe, its
    halves, each so (up to ``splits`` times); or why it has none."""
    judge = around.judge(seg)
    worst = max((row_penalty(r, judge) for r in rows), default=UNSAFE)
    if worst == CLEAR:
        return [(seg, rows)]
    max_rows = max_rows or len(rows) + EXTRA_ROWS
    again = _solve_allowed(scene, seg, judge, max_rows)
    if again is not None and max(row_penalty(r, judge) for r in again) < worst:
        return [(seg, again)]
    if worst < UNSAFE:
        return [(seg, rows)]
    if splits > 0 and seg.length_m / 2 >= 2 * scene.min_baseline_m:
        mid = tuple(float(v) for v in (np.asarray(seg.start) + np.asarray(seg.end)) / 2)
        halves = [replace(seg, end=mid), replace(seg, start=mid)]
        found = [_where_it_stands(scene, around, h, [], splits - 1, max_rows) for h in halves]
        if not any(isinstance(f, str) for f in found):
            return [pair for f in found for pair in f]
    return ("every constellation that sees it puts a camera within "
            f"{scene.min_distance_m:g} m of another building not {ROOF_CLEARANCE_M:g} m under it")


def _solve_allowed(scene: Scene, seg: Segment, judge, max_rows: int) -> list | None:
    lim, length = Limits.of(scene), seg.length_m
    try:
        return solve_rows(scene, lim, length, wall_height_m(scene, seg), scene.views,
                          solve_views(scene, length, scene.views, lim), judge, max_rows)
    except PlanningError:
        return None


PARALLEL_FROM = 64           # walls to solve: from this many, in a process per core


def _solve_walls(scene: Scene, keys: list[tuple[float, float]], progress):
    """Each (length, height)'s rows, or the reason it has none."""
    out = []
    for found in parallel_map(_solve_wall, keys, scene, PARALLEL_FROM):
        out.append(found)
        if len(out) % 20 == 0 or len(out) == len(keys):
            progress("walls", len(out), len(keys))
    return keys, out


def _solve_wall(key: tuple[float, float], scene: Scene):
    lim = Limits.of(scene)
    try:
        return solve_rows(scene, lim, key[0], key[1], scene.views, solve_views(scene, key[0], scene.views, lim))
    except PlanningError as exc:
        return str(exc)
