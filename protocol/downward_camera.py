"""The downward camera's geometry, shared by the scene file, the simulator, the run
report and the agents: a pinhole fixed to the airframe looking down."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

# camera axes in the body frame (FRD): image x -> body right, image y -> body back, optical axis down
BODY_FROM_CAMERA = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class DownwardCamera:
    """The pinhole downward camera fixed to the airframe (relative localization)."""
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


def ground_homography(cam: DownwardCamera, pos: np.ndarray, euler: np.ndarray) -> np.ndarray:
    """3x3 map from ground (north, east, 1) to image pixels (homogeneous)."""
    r_cw = world_from_camera(euler).T
    return cam.K @ np.column_stack([r_cw[:, 0], r_cw[:, 1], -r_cw @ pos])


def footprint(cam: DownwardCamera, pos: np.ndarray, euler: np.ndarray) -> np.ndarray:
    """(4, 2) ground corners (north, east) of the image, or an empty array if the
    camera sees the horizon."""
    r_wc = world_from_camera(euler)
    corners = np.array([[0, 0], [cam.width_px, 0], [cam.width_px, cam.height_px], [0, cam.height_px]], float)
    rays = np.column_stack([(corners - cam.K[:2, 2]) / cam.focal_px, np.ones(4)]) @ r_wc.T
    if (rays[:, 2] <= 1e-6).any() or pos[2] >= 0:
        return np.zeros((0, 2))
    scale = -pos[2] / rays[:, 2]
    return pos[:2] + rays[:, :2] * scale[:, None]


def level_footprints(cam: DownwardCamera, ne: np.ndarray, altitude_m: float, yaw_rad: np.ndarray) -> np.ndarray:
    """(n, 4, 2) ground corners of level cameras at ``ne`` (n, 2), one altitude, headings
    ``yaw_rad`` (n,): :func:`footprint` of many poses at once."""
    corners = np.array([[0, 0], [cam.width_px, 0], [cam.width_px, cam.height_px], [0, cam.height_px]], float)
    rays = np.column_stack([(corners - cam.K[:2, 2]) / cam.focal_px, np.ones(4)]) @ BODY_FROM_CAMERA.T
    c, s = np.cos(yaw_rad)[:, None], np.sin(yaw_rad)[:, None]
    north = c * rays[:, 0] - s * rays[:, 1]
    east = s * rays[:, 0] + c * rays[:, 1]
    return np.asarray(ne, float)[:, None, :] + altitude_m * np.stack([north, east], axis=-1) / rays[:, 2][:, None]


def polygon_overlap(a: np.ndarray, b: np.ndarray) -> float:
    """Area of the intersection of two convex polygons over the area of the smaller
    (Sutherland-Hodgman clipping: exact also when edges are collinear, as footprints
    of equal headings are)."""
    if len(a) < 3 or len(b) < 3:
        return 0.0
    smaller = min(abs(_area(a)), abs(_area(b)))
    return float(abs(_area(_clip(a, b))) / smaller) if smaller > 0 else 0.0


def overlaps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`polygon_overlap` of many pairs at once: ``a`` and ``b`` (n, m, 2) rings of
    convex polygons (shapely's vectorised intersection)."""
    pa, pb = shapely.polygons(np.asarray(a, float)), shapely.polygons(np.asarray(b, float))
    smaller = np.minimum(shapely.area(pa), shapely.area(pb))
    inter = shapely.area(shapely.intersection(pa, pb))
    return np.where(smaller > 0, inter / np.where(smaller > 0, smaller, 1.0), 0.0)


def _area(poly: np.ndarray) -> float:
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def _clip(subject: np.ndarray, clip: np.ndarray) -> np.ndarray:
    """``subject`` clipped by the convex polygon ``clip``."""
    sign = 1.0 if _area(clip) > 0 else -1.0
    out = [np.asarray(p, float) for p in subject]
    for p0, p1 in zip(clip, np.roll(clip, -1, axis=0)):
        edge = p1 - p0
        inside = lambda q: sign * (edge[0] * (q[1] - p0[1]) - edge[1] * (q[0] - p0[0])) >= -1e-9
        pts, out = out, []
        for k, cur in enumerate(pts):
            prev = pts[k - 1]
            if inside(cur):
                if not inside(prev):
                    out.append(_cross_point(prev, cur, p0, p1))
                out.append(cur)
            elif inside(prev):
                out.append(_cross_point(prev, cur, p0, p1))
        if not out:
            return np.zeros((0, 2))
    return np.array(out)


def _cross_point(a: np.ndarray, b: np.ndarray, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Where segment a-b crosses the line p0-p1."""
    d, e = b - a, p1 - p0
    denom = d[0] * e[1] - d[1] * e[0]
    if abs(denom) < 1e-12:
        return b
    t = ((p0[0] - a[0]) * e[1] - (p0[1] - a[1]) * e[0]) / denom
    return a + t * d
