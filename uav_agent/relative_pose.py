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

from protocol.downward_camera import DownwardCamera, world_from_camera

MIN_MATCHES = 40
MIN_INLIERS = 25
MIN_INLIER_RATIO = 0.25
MAX_RESIDUAL_DEG = 0.5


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


_ORB = None


def extract(image: np.ndarray, n_features: int = 1000) -> Features:
    global _ORB
    if _ORB is None:
        _ORB = cv2.ORB_create(nfeatures=n_features, fastThreshold=10)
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
                      euler_leader: np.ndarray, euler_follower: np.ndarray, range_m: float) -> RelativeFix:
    """Follower-minus-leader position (world NED) from matched pixels, both attitude
    estimates (roll, pitch, yaw in rad) and the UWB range."""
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
    normals = np.cross(r1, r2)
    t = _direction(normals)
    residual = np.abs(normals @ t) / np.maximum(np.linalg.norm(normals, axis=1), 1e-12)
    keep = residual < np.sin(np.radians(MAX_RESIDUAL_DEG)) * 1.0 + np.median(residual) * 3
    if keep.sum() >= MIN_INLIERS:
        t = _direction(normals[keep])
    # the sign: ground points must lie in front of both cameras (positive ray lengths)
    lam = np.array([np.linalg.lstsq(np.column_stack([a, -b]), t, rcond=None)[0] for a, b in
                    zip(r1[keep][:50], r2[keep][:50])])
    if np.median(np.sign(lam[:, 0])) < 0:
        t = -t
    return RelativeFix(range_m * t, n, int(keep.sum()), True)


def _direction(normals: np.ndarray) -> np.ndarray:
    """Unit t minimising sum (n_i . t)^2 over unit normals: the smallest right
    singular vector."""
    w = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    return np.linalg.svd(w, full_matrices=False)[2][-1]
