"""The third dimension of a constellation: the altitude it is flown at, the capture
camera's pitch and, for a wall too tall for one view, its rows (docs/planning.md, "3D").

The capture camera sits on a pitch gimbal that levels it in roll and holds the planned
pitch, both against the autopilot's attitude estimate; its heading is the airframe's.
All k cameras of a constellation fly at one altitude with one pitch.

In the segment's frame (wall along +x from 0 to L, cameras at distance y, z up), a
camera at altitude A pitched down by theta sees a wall point at height z at depth
Z(z) = y cos(theta) + (A - z) sin(theta) along its optical axis. For a wall plane:
- resolution along the wall is f / Z pixels per metre, up the wall f y / Z^2: both at
  least the scene's minimum means Z <= d_max and Z^2 <= y d_max (Eq. 1 in 3D);
- the wall's ends are in view at every height if |s - x| <= Z tan(alpha / 2) at the
  row's top and bottom (Z is linear in z);
- the row's elevation span must fit the vertical aperture, the pitch centres it;
- the depth error (Eqs. 3-4 in 3D): the pair's quantisation error along the optical
  axis is the paper's E_max at depth Z, and its share along the wall's normal is y / Z.
  Level (theta = 0) it is exactly the paper's, at every height.
- the downward cameras must keep PLANNED_OVERLAP at the capture altitude, which bounds
  the altitude below by the baseline, and the match cost (Eq. 7) is that altitude's.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations

import numpy as np

from protocol.errors import PlanningError
from protocol.scene import Scene

from .camera_line import SAMPLES, reach
from .camera_model import depth_error, match_cost, view_angle_deg
from .depth_budget import depth_weight, planning_depth
from .leg_check import PLANNED_OVERLAP
from .roof_clearance import CORRIDOR_M

ALTITUDE_STEP_M = 0.5           # the capture altitudes tried
VIEW_MARGIN_DEG = 1.0           # kept free at the top and bottom of the view (attitude, gimbal)
ROW_SAMPLES = 5                 # wall heights sampled for J_depth
MAX_ROWS = 12
SEARCH_SPACINGS = 12
JUDGE_CHUNK = 64              # candidates judged among the buildings at a time, cheapest first
SEARCH_SHIFTS = 9             # along the wall, where a constellation must keep from a neighbour


@dataclass(frozen=True)
class CaptureHeight:
    """A constellation's altitude and gimbal pitch with its Eq. 5 terms in 3D."""
    altitude_m: float
    pitch_deg: float              # the gimbal's: 0 level, negative down
    depth: float
    match: float
    total: float


def min_altitude_for_overlap(scene: Scene, reach_m: float) -> float:
    """The lowest altitude at which a follower ``reach_m`` beside its leader (along the
    wall: across the downward images) keeps PLANNED_OVERLAP, level and at one heading."""
    width_per_m = 2 * math.tan(math.radians(scene.downward_camera.hfov_deg) / 2)
    return reach_m / ((1 - PLANNED_OVERLAP) * width_per_m)


def _views(y, alt: np.ndarray, z0: float, z1: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The centring pitch (down positive), the row's elevation span and the depths Z at
    the row's bottom and top (last axis), for distances ``y`` and altitudes ``alt``."""
    top, bottom = np.arctan2(z1 - alt, y), np.arctan2(z0 - alt, y)
    theta = -(top + bottom) / 2
    z = np.stack([y * np.cos(theta) + (alt - zz) * np.sin(theta) for zz in (z0, z1)], axis=-1)
    return theta, top - bottom, z


def _fits(scene: Scene, xs: np.ndarray, length_m: float, y, alt, z0: float, z1: float):
    """The constraints that a larger distance relaxes (view span, the wall's ends) and
    the ones it tightens (resolution), for cameras at ``xs`` (last axis)."""
    cam = scene.camera
    theta, span, z = _views(y, alt, z0, z1)
    zmin = z.min(axis=-1)
    vfov = 2 * math.atan(cam.tan_half_v) - 2 * math.radians(VIEW_MARGIN_DEG)
    near_ok = ((span <= vfov) & (xs.max(axis=-1) <= zmin * cam.tan_half_h + 1e-6)
               & (xs.min(axis=-1) + zmin * cam.tan_half_h >= length_m - 1e-6))
    return theta, z, near_ok


def _heights(scene: Scene, d_max_m: float, xs: np.ndarray, length_m: float, y: np.ndarray, alt: np.ndarray,
             z0: float, z1: float):
    """The feasible candidates (first axes of ``xs``, ``y``, ``alt``): their heights
    (pitch and cost), cameras and distances; [] if none is."""
    theta, z, ok = _fits(scene, xs, length_m, y, alt, z0, z1)
    zmax = z.max(axis=-1)
    lead = xs[..., (xs.shape[-1] - 1) // 2]
    reach = np.abs(xs - lead[..., None]).max(axis=-1)
    ok &= (zmax <= d_max_m + 1e-9) & (zmax ** 2 <= y * d_max_m + 1e-9)
    ok &= (alt >= scene.min_capture_altitude_m - 1e-9) & (alt >= min_altitude_for_overlap(scene, reach) - 1e-9)
    idx = np.flatnonzero(ok)
    if not len(idx):
        return []
    pick = lambda a: np.broadcast_to(a, ok.shape).reshape(-1)[idx]
    x = xs.reshape(-1, xs.shape[-1])[idx] if xs.ndim > 1 else np.tile(xs, (len(idx), 1))
    ys, alts, thetas = pick(y), pick(alt), pick(theta)
    j_depth = depth_cost(scene, x, length_m, ys, alts, thetas, z0, z1)
    j_match = match_cost(view_angle_deg(pick(reach), alts))
    w1, w2 = scene.weights
    w1 *= depth_weight(scene)
    return [CaptureHeight(float(a), -math.degrees(float(t)), float(d), float(m), float(w1 * d + w2 * m))
            for a, t, d, m in zip(alts, thetas, j_depth, j_match)], x, ys


def depth_cost(scene: Scene, xs: np.ndarray, length_m: float, y: np.ndarray, alt: np.ndarray, theta: np.ndarray,
               z0: float, z1: float) -> np.ndarray:
    """J_depth in 3D per candidate (rows of ``xs``): the mean over the row of the best
    pair's error along the wall's normal (module docstring)."""
    s = np.linspace(0.0, length_m, SAMPLES)
    zs = np.linspace(z0, z1, ROW_SAMPLES)
    y = np.asarray(y, float)[:, None, None]
    depth = (y * np.cos(theta)[:, None, None] + (np.asarray(alt)[:, None, None] - zs[None, :, None])
             * np.sin(theta)[:, None, None])                                    # (N, Z, 1)
    e = np.min([planning_depth(scene.error_budget,
                               depth_error(scene.camera, xs[:, a, None, None], xs[:, b, None, None], depth, s),
                               depth, xs[:, b, None, None] - xs[:, a, None, None])
                for a, b in combinations(range(xs.shape[1]), 2)], axis=0)      # (N, Z, S)
    return (e * (y / depth)).mean(axis=(1, 2))


@dataclass(frozen=True)
class Row:
    """One wall row's constellation in the segment's frame."""
    bottom_m: float
    top_m: float
    xs: tuple[float, ...]
    y: float
    height: CaptureHeight


def _altitudes(scene: Scene, z1: float) -> np.ndarray:
    return np.arange(max(scene.flight_altitude_m, z1), scene.min_capture_altitude_m - 1e-9, -ALTITUDE_STEP_M)


def _nearest_distance(scene: Scene, lim, xs: np.ndarray, length_m: float, alt: np.ndarray, z0: float,
                      z1: float, lo: np.ndarray) -> np.ndarray:
    """The smallest distance in [lo, d_max] at which the row is in view (bisection: the
    view constraints relax with distance); NaN where even d_max is too close."""
    hi = np.full(alt.shape, lim.d_max_m)
    feasible = _fits(scene, xs, length_m, hi, alt, z0, z1)[2]
    ok_lo = _fits(scene, xs, length_m, lo, alt, z0, z1)[2]
    a, b = lo.copy(), hi.copy()
    for _ in range(18):
        mid = (a + b) / 2
        good = _fits(scene, xs, length_m, mid, alt, z0, z1)[2]
        b, a = np.where(good, mid, b), np.where(good, a, mid)
    return np.where(ok_lo, lo, np.where(feasible, b, np.nan))


def _grid(scene: Scene, lim, length_m: float, z0: float, z1: float, views: int, spacings: np.ndarray,
          shifts=(0.0,)):
    """Candidates over spacings x altitudes (x ``shifts`` of the cameras along the wall
    from its middle), each at the nearest distance that has the row in view (the depth
    error grows with the distance)."""
    gaps = views - 1
    sp, al, sh = np.meshgrid(spacings, _altitudes(scene, z1), shifts, indexing="ij")
    xs = length_m / 2 + sh[..., None] + sp[..., None] * (np.arange(views) - gaps / 2)
    lo = np.maximum(lim.d_min_m, (length_m + gaps * sp) / (2 * scene.camera.tan_half_h))
    y = _nearest_distance(scene, lim, xs, length_m, al, z0, z1, lo)
    grid = ~np.isnan(y)
    return _heights(scene, lim.d_max_m, xs[grid], length_m, y[grid], al[grid], z0, z1) if grid.any() else []


def _best(found, z0: float, z1: float, judge=None) -> Row | None:
    """The cheapest candidate; with ``judge`` (:meth:`pose_clearance.Surroundings.judge`),
    the cheapest of the clear ones, else of the occluded ones, never an unsafe one."""
    if not found:
        return None
    hs, x, ys = found
    total = np.array([h.total for h in hs])
    i = int(np.argmin(total)) if judge is None else _cheapest_allowed(judge, total, x, ys, hs, z0, z1)
    return None if i < 0 else Row(z0, z1, tuple(float(v) for v in x[i]), float(ys[i]), hs[i])


def _cheapest_allowed(judge, total: np.ndarray, x: np.ndarray, ys: np.ndarray, hs, z0: float, z1: float) -> int:
    """The cheapest clear candidate, else the cheapest occluded one (-1: none is safe),
    judged JUDGE_CHUNK at a time in order of cost."""
    order, fallback = np.argsort(total, kind="stable"), -1
    for at in range(0, len(order), JUDGE_CHUNK):
        idx = order[at:at + JUDGE_CHUNK]
        pen = judge(x[idx], ys[idx], np.array([hs[j].altitude_m for j in idx]), z0, z1)
        if (pen == 0).any():
            return int(idx[np.flatnonzero(pen == 0)[0]])
        if fallback < 0 and np.isfinite(pen).any():
            fallback = int(idx[np.flatnonzero(np.isfinite(pen))[0]])
    return fallback


def solve_row(scene: Scene, lim, length_m: float, z0: float, z1: float, views: int, flat,
              judge=None) -> Row | None:
    """The row's best constellation: the 2D optimum ``flat`` (a ViewSolution) at its
    best altitude, or the best of a grid of spacings and altitudes (:func:`_grid`),
    refined around the best spacing. With ``judge``, among the poses it allows
    (:func:`_best`), moved along the wall too if none at the middle is clear."""
    found = _solve_row(scene, lim, length_m, z0, z1, views, flat, judge, (0.0,))
    if judge is None or (found is not None and row_penalty(found, judge) == 0):
        return found
    return _cheapest([found, _solve_row(scene, lim, length_m, z0, z1, views, None, judge, _shifts(length_m))], judge)


def _solve_row(scene: Scene, lim, length_m: float, z0: float, z1: float, views: int, flat, judge,
               shifts) -> Row | None:
    s_hi = max(lim.b_max_m / reach(views), lim.b_min_m)
    rows = []
    if flat is not None:
        alt = _altitudes(scene, z1)
        fx = np.tile(np.asarray(flat.xs, float), (len(alt), 1))
        rows.append(_best(_heights(scene, lim.d_max_m, fx, length_m, np.full(len(alt), flat.y), alt, z0, z1),
                          z0, z1, judge))
    coarse = _best(_grid(scene, lim, length_m, z0, z1, views, np.linspace(lim.b_min_m, s_hi, SEARCH_SPACINGS),
                         shifts), z0, z1, judge)
    if coarse is not None:
        step = (s_hi - lim.b_min_m) / (SEARCH_SPACINGS - 1)
        s0 = coarse.xs[1] - coarse.xs[0]
        fine = np.linspace(max(lim.b_min_m, s0 - step), min(s_hi, s0 + step), SEARCH_SPACINGS)
        rows += [coarse, _best(_grid(scene, lim, length_m, z0, z1, views, fine, shifts), z0, z1, judge)]
    return _cheapest(rows, judge)


def _cheapest(rows: list, judge) -> Row | None:
    """The cheapest of ``rows`` (None ones left out), the clearest first with ``judge``."""
    rows = [r for r in rows if r is not None]
    penalty = (lambda r: 0.0) if judge is None else (lambda r: row_penalty(r, judge))
    return min(rows, key=lambda r: (penalty(r), r.height.total)) if rows else None


def _shifts(length_m: float) -> np.ndarray:
    """Where a constellation kept from its neighbours may stand along its wall: up to
    half the wall and 6 m either way of its middle."""
    reach_m = length_m / 2 + 2 * CORRIDOR_M
    return np.linspace(-reach_m, reach_m, SEARCH_SHIFTS)


def row_penalty(row: Row, judge) -> float:
    """What ``judge`` says of ``row``'s constellation (:mod:`pose_clearance`)."""
    return float(judge(np.array([row.xs]), np.array([row.y]), np.array([row.height.altitude_m]),
                       row.bottom_m, row.top_m)[0])


def solve_rows(scene: Scene, lim, length_m: float, wall_height_m: float, views: int, flat,
               judge=None, max_rows: int = MAX_ROWS) -> list[Row]:
    """The fewest equal rows of the wall (up to ``max_rows``) that each have a
    constellation (with ``judge``, one it allows: :func:`solve_row`)."""
    for n in range(1, max_rows + 1):
        edges = np.linspace(0.0, wall_height_m, n + 1)
        rows = []
        for a, b in zip(edges, edges[1:]):
            rows.append(solve_row(scene, lim, length_m, float(a), float(b), views, flat, judge))
            if rows[-1] is None:
                break
        if rows[-1] is not None:
            return rows
    raise PlanningError(f"a {length_m:.2f} m wall {wall_height_m:.1f} m high cannot be seen at "
                        f"{scene.min_resolution_px_per_m} px/m in {max_rows} rows")
