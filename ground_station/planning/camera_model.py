"""The camera, depth-error and matching models of paper IV-A (Eqs. 1-4, 6-7, Fig. 3).

Angles are radians inside, except gamma in Eqs. 6-7, which the paper fits in degrees.
"""
from __future__ import annotations

import math

import numpy as np

from protocol.scene import Camera

MATCH_A = 1.576       # Eq. 6 fit (paper Fig. 4)
MATCH_B = -0.07507    # per degree


def d_max(camera: Camera, min_resolution_px_per_m: float) -> float:
    """Eq. 1: the longest capture distance that keeps ``min_resolution_px_per_m``."""
    return camera.resolution_px / (2 * min_resolution_px_per_m * math.tan(math.radians(camera.aperture_deg) / 2))


def l_max(camera: Camera, min_resolution_px_per_m: float) -> float:
    """Eq. 2: the longest segment and baseline, l_max = b_max = d_max tan(alpha/2)."""
    return d_max(camera, min_resolution_px_per_m) * math.tan(math.radians(camera.aperture_deg) / 2)


def delta_u_max(camera: Camera) -> float:
    """Eq. 3: half the pixel pitch on the image plane, in metres."""
    return camera.focal_length_mm * 1e-3 * math.tan(math.radians(camera.aperture_deg) / 2) / camera.resolution_px


def angular_error(camera: Camera, u_m: np.ndarray) -> np.ndarray:
    """Eq. 4: worst angular error at image position ``u_m`` (metres on the sensor)."""
    f = camera.focal_length_mm * 1e-3
    u = np.abs(u_m)
    return np.arctan((u + delta_u_max(camera)) / f) - np.arctan(u / f)


def depth_error(camera: Camera, x1: float, x2: float, y: float, s: np.ndarray) -> np.ndarray:
    """Fig. 3: worst-case depth error E_max at wall points ``s`` (segment frame).

    Both cameras stand at distance ``y`` from the wall (x1 < x2) and look at it
    perpendicularly. Each ray to a point is perturbed by plus or minus its Eq. 4
    angular error; E_max is the longest minus the shortest triangulated depth.
    """
    f = camera.focal_length_mm * 1e-3
    phi1 = np.arctan((s - x1) / y)
    phi2 = np.arctan((s - x2) / y)
    e1 = angular_error(camera, f * np.tan(phi1))
    e2 = angular_error(camera, f * np.tan(phi2))
    b = x2 - x1
    depths = []
    for s1 in (-1.0, 1.0):
        for s2 in (-1.0, 1.0):
            denom = np.tan(phi1 + s1 * e1) - np.tan(phi2 + s2 * e2)
            depths.append(b / denom)
    d = np.stack(depths)
    return d.max(axis=0) - d.min(axis=0)


def view_angle_deg(baseline_m, altitude_m):
    """Relative view angle gamma of the two downward cameras, in degrees (arrays too).

    The angle between both cameras' lines of sight to the ground point midway
    between them, 2 atan(b / 2h): the viewpoint change that feature matching on the
    shared ground patch sees.
    """
    return np.degrees(2 * np.arctan(np.asarray(baseline_m) / (2 * np.asarray(altitude_m))))


def match_cost(gamma_deg: float | np.ndarray) -> float | np.ndarray:
    """Eq. 7: J_match(gamma) = (exp(-b |gamma|) - 1) / a, zero at gamma = 0."""
    return (np.exp(-MATCH_B * np.abs(gamma_deg)) - 1.0) / MATCH_A


def match_performance(gamma_deg: float | np.ndarray) -> float | np.ndarray:
    """Eq. 6: P_m(gamma) = a exp(b |gamma|)."""
    return MATCH_A * np.exp(MATCH_B * np.abs(gamma_deg))
