"""The scene model judged as ETH3D and Tanks and Temples judge a reconstruction
(design.md, "Scene model"):

- **precision** at T: the share of the model's points, thinned to one per 1 cm voxel,
  within T of the true surface (ground, walls, roofs);
- **recall** at T: the share of samples every 5 cm over the visible walls (ground to
  roof) within T of a model point;
- **F1** = 2PR / (P + R); the **accuracy**: the thinned points' distances (median, p95).

``absolute`` judges the model as written, in the mission frame; ``aligned`` after one
rigid motion per building fitted to its true surface (robust point-to-plane ICP): the
gap between the two is the georeferencing's, the rest the model's own shape.

Each building is judged on its own (:func:`judge_building`: its points, its walls'
samples, its alignment), so that a city's buildings can be tasks of the assessment's
engine (:mod:`scene_model`), and the scores are their sums (:func:`combine`), the same
wherever they ran.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from protocol.plan import Plan

from .point_cloud import voxel_thin
from .true_surface import TrueSurface, WallRow, visible_wall_samples

THRESHOLDS_M = (0.02, 0.05, 0.1, 0.2)
PRECISION_VOXEL_M = 0.01
RECALL_SPACING_M = 0.05
ALIGN_POINTS = 20_000
ALIGN_ITERATIONS = 15
ALIGN_TRIM_M = (1.0, 0.5, 0.3)       # the pairs kept, by their distance, as the fit tightens


@dataclass(frozen=True)
class Score:
    points: int
    accuracy_median_m: float
    accuracy_p95_m: float
    precision: dict[float, float]
    recall: dict[float, float]

    @property
    def f1(self) -> dict[float, float]:
        return {t: _f1(self.precision[t], self.recall[t]) for t in THRESHOLDS_M}

    def to_doc(self) -> dict:
        key = lambda t: f"{t:g}"
        r = lambda v: round(float(v), 5) if np.isfinite(v) else None
        return {"points": self.points, "accuracy_m": {"median": r(self.accuracy_median_m),
                                                      "p95": r(self.accuracy_p95_m)},
                "precision": {key(t): r(v) for t, v in self.precision.items()},
                "recall": {key(t): r(v) for t, v in self.recall.items()},
                "f1": {key(t): r(v) for t, v in self.f1.items()}}


def _f1(p: float, r: float) -> float:
    return 2 * p * r / (p + r) if p + r > 0 else 0.0


@dataclass(frozen=True)
class ModelQuality:
    absolute: Score
    aligned: Score
    points_ned_m: np.ndarray            # the model as judged: thinned to PRECISION_VOXEL_M
    error_m: np.ndarray                 # each one's distance to the true surface, as written
    aligned_error_m: np.ndarray         # ... after its building's alignment
    building: np.ndarray                # the building each belongs to
    motions: tuple[tuple[np.ndarray, np.ndarray], ...]   # per building: (R, t), aligned = R x + t

    def to_doc(self) -> dict:
        return {"absolute": self.absolute.to_doc(), "aligned": self.aligned.to_doc()}


def sample_gaps(points_ned: np.ndarray, samples_ned: np.ndarray,
                motion: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Each sample's distance to the nearest of ``points_ned`` (inf beyond the largest
    threshold), and to the nearest of them moved by ``motion`` (R, t: R x + t), for which
    the samples are moved back instead (one tree)."""
    if not len(points_ned) or not len(samples_ned):
        return np.full(len(samples_ned), np.inf), np.full(len(samples_ned), np.inf)
    tree = cKDTree(points_ned, balanced_tree=False, compact_nodes=False)   # built and queried in half the time
    gaps = lambda q: tree.query(q, distance_upper_bound=max(THRESHOLDS_M) * 1.01, workers=-1)[0]
    R, t = motion
    return gaps(samples_ned), gaps((samples_ned - t) @ R)


def score(distance_m: np.ndarray, gap_m: np.ndarray) -> Score:
    """Precision, recall and accuracy (module docstring) of thinned model points whose
    distances to the true surface are ``distance_m``, the wall samples' distances to the
    model being ``gap_m``."""
    d = distance_m
    precision = {t: float((d <= t).mean()) if len(d) else 0.0 for t in THRESHOLDS_M}
    recall = {t: float((gap_m <= t).mean()) if len(gap_m) else 0.0 for t in THRESHOLDS_M}
    med, p95 = (float(np.median(d)), float(np.percentile(d, 95))) if len(d) else (np.nan, np.nan)
    return Score(len(d), med, p95, precision, recall)


def _small_motion(p: np.ndarray, q: np.ndarray, n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rotation and translation that move ``p`` onto the planes through ``q`` with
    normals ``n`` (one Gauss-Newton step of point-to-plane ICP)."""
    A = np.column_stack([np.cross(p, n), n])
    b = ((q - p) * n).sum(axis=1)
    x = np.linalg.lstsq(A, b, rcond=None)[0]
    w, t = x[:3], x[3:]
    angle = float(np.linalg.norm(w))
    if angle < 1e-12:
        return np.eye(3), t
    k = w / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K, t


def align_rigid(points_ned: np.ndarray, truth: TrueSurface) -> tuple[np.ndarray, np.ndarray]:
    """One rigid motion (R, t) that brings ``points_ned`` onto the true surface (robust,
    trimmed point-to-plane ICP about the points' centroid)."""
    rng = np.random.default_rng(0)
    pick = points_ned if len(points_ned) <= ALIGN_POINTS else points_ned[
        rng.choice(len(points_ned), ALIGN_POINTS, replace=False)]
    centre = pick.mean(axis=0)
    R, t = np.eye(3), np.zeros(3)
    for it in range(ALIGN_ITERATIONS):
        moved = (pick - centre) @ R.T + centre + t
        near = truth.nearest(moved)
        keep = near.distance_m <= ALIGN_TRIM_M[min(it // 5, len(ALIGN_TRIM_M) - 1)]
        if keep.sum() < 10:
            break
        dR, dt = _small_motion(moved[keep] - centre, near.closest_ned_m[keep] - centre, near.normal_ned[keep])
        R, t = dR @ R, dR @ t + dt
        if np.linalg.norm(dt) < 1e-5 and np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1)) < 1e-6:
            break
    return R, t + centre - R @ centre


@dataclass(frozen=True)
class BuildingJudgement:
    """One building's part of the judging: its thinned points, their distances as
    written and after its alignment, that alignment, and its wall samples' distances to
    its points (as written and aligned)."""
    building: int
    points_ned_m: np.ndarray
    error_m: np.ndarray
    aligned_error_m: np.ndarray
    motion: tuple[np.ndarray, np.ndarray]
    gap_m: np.ndarray
    aligned_gap_m: np.ndarray


def judge_building(plan: Plan, building: int, points_ned: np.ndarray, segments: tuple[int, ...]) -> BuildingJudgement:
    """The judging of one building's model points against the true surface, its recall
    over the rows of ``segments`` (its walls)."""
    truth = TrueSurface(plan)
    samples, _ = visible_wall_samples(plan, RECALL_SPACING_M, set(segments))
    pts = points_ned[voxel_thin(points_ned, PRECISION_VOXEL_M)]
    error = truth.nearest(pts, closest=False).distance_m
    R, t = align_rigid(pts, truth) if len(pts) >= 10 else (np.eye(3), np.zeros(3))
    aligned = pts @ R.T + t
    aligned_error = truth.nearest(aligned, closest=False).distance_m
    return BuildingJudgement(building, pts, error, aligned_error, (R, t), *sample_gaps(pts, samples, (R, t)))


def combine(parts: list[BuildingJudgement], buildings: int) -> ModelQuality:
    """The model's scores from its buildings' judgings (any order)."""
    parts = sorted(parts, key=lambda j: j.building)
    join = lambda name: np.concatenate([getattr(j, name) for j in parts]) if parts else np.zeros(0)
    error, aligned_error = join("error_m"), join("aligned_error_m")
    points = np.concatenate([j.points_ned_m for j in parts]) if parts else np.zeros((0, 3))
    owner = np.concatenate([np.full(len(j.error_m), j.building) for j in parts]) if parts else np.zeros(0, int)
    motions = {j.building: j.motion for j in parts}
    return ModelQuality(score(error, join("gap_m")), score(aligned_error, join("aligned_gap_m")), points, error,
                        aligned_error, owner, tuple(motions.get(b, (np.eye(3), np.zeros(3))) for b in range(buildings)))


def segment_buildings(plan: Plan, truth: TrueSurface | None = None) -> dict[int, int]:
    """Each visible wall row's building (of the true surface's): the nearest to a point
    just off the row's middle."""
    truth = truth or TrueSurface(plan)
    if not plan.segments:
        return {}
    probes = []
    for seg in plan.segments:
        w = WallRow.of(seg, plan)
        mid = w.a + 0.5 * w.length_m * w.dir + 0.05 * w.normal
        probes.append([*mid, -0.5 * (w.bottom_m + w.top_m)])
    owner = truth.nearest(np.array(probes), closest=False).building
    return {seg.id: int(b) for seg, b in zip(plan.segments, owner)}


def walls_of(owner: dict[int, int], building: int) -> tuple[int, ...]:
    """The wall rows (segment ids) of ``building``, by :func:`segment_buildings`."""
    return tuple(s for s, b in owner.items() if b == building)


def judge_model(points_ned: np.ndarray, plan: Plan) -> ModelQuality:
    """The model's absolute and aligned scores against the plan's true surface, each
    point judged with the building nearest it."""
    truth = TrueSurface(plan)
    owner = truth.nearest(points_ned, closest=False).building if len(points_ned) else np.zeros(0, int)
    walls = segment_buildings(plan, truth)
    return combine([judge_building(plan, b, points_ned[owner == b], walls_of(walls, b))
                    for b in range(truth.buildings)], truth.buildings)
