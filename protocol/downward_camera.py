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


def rotations_from_euler(euler: np.ndarray) -> np.ndarray:
    """(n, 3, 3) body-to-world rotations (ZYX) of roll, pitch, yaw rows (n, 3)."""
    euler = np.asarray(euler, float).reshape(-1, 3)
    cr, sr, cp, sp, cy, sy = (f(euler[:, i]) for i in (0, 1, 2) for f in (np.cos, np.sin))
    return np.stack([np.stack([cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy], -1),
                     np.stack([cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy], -1),
                     np.stack([-sp, sr * cp, cr * cp], -1)], -2)


def rotation_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Body-to-world rotation (ZYX)."""
    return rotations_from_euler(np.array([roll, pitch, yaw]))[0]


def world_from_camera(euler: np.ndarray) -> np.ndarray:
    return rotation_from_euler(*euler) @ BODY_FROM_CAMERA


def ground_homography(cam: DownwardCamera, pos: np.ndarray, euler: np.ndarray) -> np.ndarray:
    """3x3 map from ground (north, east, 1) to image pixels (homogeneous)."""
    r_cw = world_from_camera(euler).T
    return cam.K @ np.column_stack([r_cw[:, 0], r_cw[:, 1], -r_cw @ pos])


def _corner_rays(cam: DownwardCamera) -> np.ndarray:
    """(4, 3) rays of the image's corners in the camera's axes (z = 1)."""
    corners = np.array([[0, 0], [cam.width_px, 0], [cam.width_px, cam.height_px], [0, cam.height_px]], float)
    return np.column_stack([(corners - cam.K[:2, 2]) / cam.focal_px, np.ones(4)])


def footprint(cam: DownwardCamera, pos: np.ndarray, euler: np.ndarray) -> np.ndarray:
    """(4, 2) ground corners (north, east) of the image, or an empty array if the
    camera sees the horizon."""
    rings, ground = footprints(cam, np.asarray(pos, float)[None], np.asarray(euler, float)[None])
    return rings[0] if ground[0] else np.zeros((0, 2))


def footprints(cam: DownwardCamera, pos: np.ndarray, euler: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The ground corners of many poses at once, ``pos`` and ``euler`` (n, 3): (n, 4, 2),
    and whether each camera sees only the ground (the others' corners are 0)."""
    pos = np.asarray(pos, float)
    r = rotations_from_euler(euler) @ BODY_FROM_CAMERA
    rays = np.einsum("nij,kj->nki", r, _corner_rays(cam))
    ground = (rays[:, :, 2] > 1e-6).all(axis=1) & (pos[:, 2] < 0)
    scale = np.where(ground[:, None], -pos[:, 2, None] / np.where(ground[:, None], rays[:, :, 2], 1.0), 0.0)
    return np.where(ground[:, None, None], pos[:, None, :2] + rays[:, :, :2] * scale[..., None], 0.0), ground


def level_footprints(cam: DownwardCamera, ne: np.ndarray, altitude_m: float, yaw_rad: np.ndarray) -> np.ndarray:
    """(n, 4, 2) ground corners of level cameras at ``ne`` (n, 2), one altitude, headings
    ``yaw_rad`` (n,): :func:`footprint` of many poses at once."""
    rays = _corner_rays(cam) @ BODY_FROM_CAMERA.T
    c, s = np.cos(yaw_rad)[:, None], np.sin(yaw_rad)[:, None]
    north = c * rays[:, 0] - s * rays[:, 1]
    east = s * rays[:, 0] + c * rays[:, 1]
    return np.asarray(ne, float)[:, None, :] + altitude_m * np.stack([north, east], axis=-1) / rays[:, 2][:, None]


def overlaps(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The area of each pair's intersection over the area of the smaller: ``a`` and ``b``
    (n, m, 2) rings of convex polygons (shapely's vectorised intersection)."""
    pa, pb = shapely.polygons(np.asarray(a, float)), shapely.polygons(np.asarray(b, float))
    smaller = np.minimum(shapely.area(pa), shapely.area(pb))
    inter = shapely.area(shapely.intersection(pa, pb))
    return np.where(smaller > 0, inter / np.where(smaller > 0, smaller, 1.0), 0.0)


