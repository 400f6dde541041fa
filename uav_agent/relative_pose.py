"""The follower's relative position from the two downward cameras (paper Fig. 6).

Features (ORB) of both frames are matched; a 5-point RANSAC on the essential matrix
picks the inliers; then, because on planar ground at small baseline-to-altitude
ratios the essential matrix's rotation is poorly determined, the rotation is taken
from both airframes' attitude estimates and only the translation direction is
solved: with world-frame rays r1 (leader) and r2 (follower) to the same ground
point, the epipolar constraint is linear in the direction t: t . (r1 x r2) = 0.
The UWB range gives the scale. The result is follower minus leader in the world
frame; every degenerate case is reported, never handed on (a jump inconsistent with
the motion is the relative filter's to reject: :mod:`relative_fusion`).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from scipy.optimize import minimize_scalar

from protocol.downward_camera import DownwardCamera, world_from_camera

MIN_MATCHES = 40
MIN_INLIERS = 25
MIN_INLIER_RATIO = 0.25
MAX_RESIDUAL_DEG = 0.5
YAW_SEARCH_DEG = 10.0          # the relative heading error searched for, either way
MAX_MISFIT_M = 0.3             # rms epipolar residual (unit normals) times the range: a wrong heading or fit
ORB_FEATURES = 500
ORB_LEVELS = 2                 # the two frames are seen from one altitude: scale hardly differs


@dataclass(frozen=True)
class Features:
    keypoints_px: np.ndarray      # (n, 2)
    descriptors: np.ndarray       # (n, 32) uint8


@dataclass(frozen=True)
class RelativeFix:
    rel_ned_m: np.ndarray         # follower minus leader, world frame
    matches: int
    inliers: int
    valid: bool
    reason: str = ""
    yaw_correction_deg: float = 0.0   # the turn of the follower's heading the images asked for


_ORB = None


def extract(image: np.ndarray) -> Features:
    global _ORB
    if _ORB is None:
        _ORB = cv2.ORB_create(nfeatures=ORB_FEATURES, fastThreshold=10, nlevels=ORB_LEVELS)
    kps, desc = _ORB.detectAndCompute(image, None)
    if desc is None or not kps:
        return Features(np.zeros((0, 2)), np.zeros((0, 32), np.uint8))
    return Features(np.array([k.pt for k in kps], float), desc)


def match(a: Features, b: Features, ratio: float = 0.8) -> tuple[np.ndarray, np.ndarray]:
    """Matched pixel coordinates (m, 2) in a and b (Lowe's ratio test)."""
    if len(a.descriptors) < 2 or len(b.descriptors) < 2:
        return np.zeros((0, 2)), np.zeros((0, 2))
    bf = cv2.BFMatcher(cv2.NORM_HAMMING)
    knn = bf.knnMatch(a.descriptors, b.descriptors, k=2)
    good = [p[0] for p in knn if len(p) == 2 and p[0].distance < ratio * p[1].distance]
    ia = np.array([m.queryIdx for m in good], int)
    ib = np.array([m.trainIdx for m in good], int)
    return a.keypoints_px[ia], b.keypoints_px[ib]


def _rays(cam: DownwardCamera, px: np.ndarray, euler: np.ndarray) -> np.ndarray:
    norm = np.column_stack([(px - cam.K[:2, 2]) / cam.focal_px, np.ones(len(px))])
    rays = norm @ world_from_camera(euler).T
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def relative_position(cam: DownwardCamera, px_leader: np.ndarray, px_follower: np.ndarray,
                      euler_leader: np.ndarray, euler_follower: np.ndarray, range_m: float,
                      refine_yaw: bool = True) -> RelativeFix:
    """Follower-minus-leader position (world NED) from matched pixels, both attitude
    estimates (roll, pitch, yaw in rad) and the UWB range; ``refine_yaw=False`` takes
    the relative heading from the attitudes too."""
    n = len(px_leader)
    zero = np.zeros(3)
    if n < MIN_MATCHES:
        return RelativeFix(zero, n, 0, False, f"{n} matches (< {MIN_MATCHES})")
    if range_m < 0.5:
        return RelativeFix(zero, n, 0, False, f"baseline {range_m:.2f} m too short")
    K = cam.K
    try:
        _, mask = cv2.findEssentialMat(px_leader, px_follower, K, method=cv2.RANSAC, prob=0.999, threshold=1.0)
    except cv2.error as exc:                   # degenerate point sets make its polynomial solver fail
        return RelativeFix(zero, n, 0, False, f"5-point solver failed: {str(exc).splitlines()[-1][:80]}")
    inl = mask.ravel().astype(bool) if mask is not None else np.zeros(n, bool)
    if inl.sum() < MIN_INLIERS or inl.mean() < MIN_INLIER_RATIO:
        return RelativeFix(zero, n, int(inl.sum()), False, f"{int(inl.sum())} RANSAC inliers of {n}")
    r1 = _rays(cam, px_leader[inl], euler_leader)
    r2 = _rays(cam, px_follower[inl], euler_follower)
    yaw = _heading_error(r1, r2) if refine_yaw else 0.0
    r2 = _turned(r2, yaw)
    normals = np.cross(r1, r2)
    misfit = np.sqrt(_epipolar_cost(normals) / len(normals)) * range_m
    if misfit > MAX_MISFIT_M:
        return RelativeFix(zero, n, int(inl.sum()), False, f"epipolar misfit {misfit:.2f} m: heading or matches wrong")
    t, kept = _signed_direction(r1, r2, normals)
    # the images fix the relative heading; the absolute one is the mean of both estimates
    t = _turned(t[None, :], -yaw / 2)[0]
    return RelativeFix(range_m * t, n, kept, True, yaw_correction_deg=float(np.degrees(yaw)))


def _signed_direction(r1: np.ndarray, r2: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, int]:
    """The unit direction leader -> follower from the epipolar normals, refitted
    without the matches far off it, signed so that the ground lies in front of both
    cameras (positive ray lengths); and how many matches it kept."""
    t = _direction(normals)
    residual = np.abs(normals @ t) / np.maximum(np.linalg.norm(normals, axis=1), 1e-12)
    keep = residual < np.sin(np.radians(MAX_RESIDUAL_DEG)) + np.median(residual) * 3
    if keep.sum() >= MIN_INLIERS:
        t = _direction(normals[keep])
    a, b = r1[keep], r2[keep]
    # the leader's ray length in the least-squares fit of t = l1 a - l2 b (unit rays)
    c = np.einsum("ij,ij->i", a, b)
    leader_length = (a @ t - c * (b @ t)) / np.maximum(1.0 - c * c, 1e-12)
    return (-t if np.median(np.sign(leader_length)) < 0 else t), int(keep.sum())


def _turned(rays: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return rays @ np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]).T


def _heading_error(r1: np.ndarray, r2: np.ndarray) -> float:
    """The turn about the vertical of the follower's rays (rad) that best satisfies
    the epipolar constraint: a coarse search, then a bounded refinement."""
    cost = lambda yaw: _epipolar_cost(np.cross(r1, _turned(r2, yaw)))
    step = np.radians(1.0)
    grid = np.radians(np.arange(-YAW_SEARCH_DEG, YAW_SEARCH_DEG + 0.5, 1.0))
    best = float(grid[int(np.argmin(_epipolar_costs(r1, r2, grid)))])
    return float(minimize_scalar(cost, bounds=(best - step, best + step), method="bounded",
                                 options={"xatol": 1e-5}).x)


def _epipolar_costs(r1: np.ndarray, r2: np.ndarray, yaws: np.ndarray) -> np.ndarray:
    """``_epipolar_cost`` with the follower's rays turned by each of ``yaws`` at once:
    the smallest eigenvalue of each set of unit normals' scatter matrix."""
    c, s = np.cos(yaws)[:, None], np.sin(yaws)[:, None]
    turned = np.stack([c * r2[:, 0] - s * r2[:, 1], s * r2[:, 0] + c * r2[:, 1],
                       np.broadcast_to(r2[:, 2], (len(yaws), len(r2)))], axis=-1)
    normals = _unit_rows(np.cross(r1, turned))
    return np.linalg.eigvalsh(np.einsum("gni,gnj->gij", normals, normals))[:, 0]


def _epipolar_cost(normals: np.ndarray) -> float:
    """The smallest squared singular value of the unit normals: how well the best
    direction satisfies every constraint."""
    return float(np.linalg.svd(_unit_rows(normals), compute_uv=False)[-1] ** 2)


def _unit_rows(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def _direction(normals: np.ndarray) -> np.ndarray:
    """Unit t minimising sum (n_i . t)^2 over unit normals: the smallest right
    singular vector."""
    return np.linalg.svd(_unit_rows(normals), full_matrices=False)[2][-1]
