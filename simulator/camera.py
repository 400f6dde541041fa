"""The downward camera: a pinhole fixed to the airframe, looking at a textured ground.

The ground (z = 0) carries a seeded procedural texture that repeats every
``period_m``; an image is the ground seen through the plane-to-image homography of
the camera's true pose, so it tilts with the vehicle.
"""
from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from protocol.downward_camera import DownwardCamera, ground_homography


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


WRAP_MARGIN = 0.5              # the texture padded by this share of itself each side, wrapped


class GroundRenderer:
    """Renders downward images of the textured ground. The texture padded with its own
    wrap makes any image within the padding a plain warp (OpenCV's wrapped border is
    three times slower); a wider one takes the wrapped border."""

    def __init__(self, cam: DownwardCamera, seed: int = 1, size_px: int = 2048,
                 m_per_px: float = 0.1) -> None:
        self.cam = cam
        self.texture = ground_texture(seed, size_px, m_per_px)
        self.margin_px = int(size_px * WRAP_MARGIN)
        self.padded = np.pad(self.texture, self.margin_px, mode="wrap")
        self.m_per_px = m_per_px
        self.period_m = size_px * m_per_px
        w, h = cam.width_px, cam.height_px
        self._corners = np.array([[0, 0, 1], [w, 0, 1], [0, h, 1], [w, h, 1]], float).T

    def render(self, pos: np.ndarray, euler: np.ndarray) -> np.ndarray:
        """A (height, width) uint8 image from the camera at ``pos`` with attitude ``euler``."""
        shift = np.floor(pos[:2] / self.period_m) * self.period_m      # the texture repeats
        local = np.array([pos[0] - shift[0], pos[1] - shift[1], pos[2]])
        h_ground = ground_homography(self.cam, local, euler)
        # texture pixel (col, row) = (east, north) / m_per_px
        tex_to_ground = np.array([[0.0, self.m_per_px, 0.0], [self.m_per_px, 0.0, 0.0], [0.0, 0.0, 1.0]])
        image_to_tex = np.linalg.inv(h_ground @ tex_to_ground)
        size = (self.cam.width_px, self.cam.height_px)
        corners = image_to_tex @ self._corners
        seen = corners[:2] / corners[2]
        m = self.margin_px
        if (corners[2] > 0).all() and (seen > 1 - m).all() and (seen < self.texture.shape[0] + m - 2).all():
            shifted = np.array([[1.0, 0.0, m], [0.0, 1.0, m], [0.0, 0.0, 1.0]]) @ image_to_tex
            return cv2.warpPerspective(self.padded, shifted, size, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                       borderMode=cv2.BORDER_REPLICATE)
        return cv2.warpPerspective(self.texture, image_to_tex, size, flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                   borderMode=cv2.BORDER_WRAP)
