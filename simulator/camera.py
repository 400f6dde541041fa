"""The downward camera: a pinhole fixed to the airframe, looking at a textured ground.

The ground (z = 0) carries a seeded procedural texture that repeats every
``period_m``; an image is the ground seen through the plane-to-image homography of
the camera's true pose, so it tilts with the vehicle.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

# camera axes in the body frame (FRD): image x -> body right, image y -> body back, optical axis down
BODY_FROM_CAMERA = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class DownwardCameraModel:
    width_px: int = 640
    height_px: int = 480
    hfov_deg: float = 60.0

    @property
    def focal_px(self) -> float:
        return (self.width_px / 2) / math.tan(math.radians(self.hfov_deg) / 2)

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2 * math.atan((self.height_px / 2) / self.focal_px))

    @property
    def K(self) -> np.ndarray:
        f = self.focal_px
        return np.array([[f, 0.0, self.width_px / 2], [0.0, f, self.height_px / 2], [0.0, 0.0, 1.0]])


def rotation_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Body-to-world rotation (ZYX)."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return np.array([[cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy],
                     [cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy],
                     [-sp, sr * cp, cr * cp]])


def world_from_camera(euler: np.ndarray) -> np.ndarray:
    return rotation_from_euler(*euler) @ BODY_FROM_CAMERA


def ground_homography(cam: DownwardCameraModel, pos: np.ndarray, euler: np.ndarray) -> np.ndarray:
    """3x3 map from ground (north, east, 1) to image pixels (homogeneous)."""
    r_cw = world_from_camera(euler).T
    return cam.K @ np.column_stack([r_cw[:, 0], r_cw[:, 1], -r_cw @ pos])


def footprint(cam: DownwardCameraModel, pos: np.ndarray, euler: np.ndarray) -> np.ndarray:
    """(4, 2) ground corners (north, east) of the image, or an empty array if the
    camera sees the horizon."""
    r_wc = world_from_camera(euler)
    corners = np.array([[0, 0], [cam.width_px, 0], [cam.width_px, cam.height_px], [0, cam.height_px]], float)
    rays = np.column_stack([(corners - cam.K[:2, 2]) / cam.focal_px, np.ones(4)]) @ r_wc.T
    if (rays[:, 2] <= 1e-6).any() or pos[2] >= 0:
        return np.zeros((0, 2))
    scale = -pos[2] / rays[:, 2]
    return pos[:2] + rays[:, :2] * scale[:, None]


def polygon_overlap(a: np.ndarray, b: np.ndarray) -> float:
    """Area of the intersection of two convex polygons over the area of the smaller."""
    if len(a) < 3 or len(b) < 3:
        return 0.0
    area, _ = cv2.intersectConvexConvex(a.astype(np.float32), b.astype(np.float32))
    smaller = min(cv2.contourArea(a.astype(np.float32)), cv2.contourArea(b.astype(np.float32)))
    return float(area / smaller) if smaller > 0 else 0.0


@lru_cache(maxsize=4)
def ground_texture(seed: int = 1, size_px: int = 2048, m_per_px: float = 0.1) -> np.ndarray:
    """A seeded, tileable grey texture with structure at several scales."""
    rng = np.random.default_rng(seed)
    img = np.zeros((size_px, size_px), np.float32)
    for cells, weight in ((8, 50.0), (32, 35.0), (128, 25.0), (512, 18.0)):
        noise = rng.standard_normal((cells, cells)).astype(np.float32)
        tiled = np.tile(noise, (3, 3))
        big = cv2.resize(tiled, (3 * size_px, 3 * size_px), interpolation=cv2.INTER_CUBIC)
        img += weight * big[size_px:2 * size_px, size_px:2 * size_px]
    canvas = np.zeros_like(img)
    for _ in range(int(size_px * size_px * 1.5e-3)):
        c = (int(rng.integers(0, size_px)), int(rng.integers(0, size_px)))
        grey = float(rng.uniform(-90, 90))
        if rng.random() < 0.5:
            cv2.circle(canvas, c, int(rng.integers(3, 25)), grey, -1)
        else:
            w, h = rng.integers(4, 40, 2)
            pts = cv2.boxPoints(((c[0], c[1]), (float(w), float(h)), float(rng.uniform(0, 180))))
            cv2.fillConvexPoly(canvas, pts.astype(np.int32), grey)
    img = 128 + img + canvas
    return np.clip(img, 0, 255).astype(np.uint8)


class GroundRenderer:
    """Renders downward images of the textured ground."""

    def __init__(self, cam: DownwardCameraModel, seed: int = 1, size_px: int = 2048,
                 m_per_px: float = 0.1) -> None:
        self.cam = cam
        self.texture = ground_texture(seed, size_px, m_per_px)
        self.m_per_px = m_per_px
        self.period_m = size_px * m_per_px

    def render(self, pos: np.ndarray, euler: np.ndarray) -> np.ndarray:
        """A (height, width) uint8 image from the camera at ``pos`` with attitude ``euler``."""
        shift = np.floor(pos[:2] / self.period_m) * self.period_m      # the texture repeats
        local = np.array([pos[0] - shift[0], pos[1] - shift[1], pos[2]])
        h_ground = ground_homography(self.cam, local, euler)
        # texture pixel (col, row) = (east, north) / m_per_px
        tex_to_ground = np.array([[0.0, self.m_per_px, 0.0], [self.m_per_px, 0.0, 0.0], [0.0, 0.0, 1.0]])
        h = h_ground @ tex_to_ground
        return cv2.warpPerspective(self.texture, np.linalg.inv(h), (self.cam.width_px, self.cam.height_px),
                                   flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                   borderMode=cv2.BORDER_WRAP)
