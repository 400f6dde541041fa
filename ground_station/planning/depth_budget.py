"""The whole error budget of a stereo pair's depth (docs/captures.md, "The error budget").

The paper's J_depth is the worst case of pixel quantisation alone (Eqs. 3-4). A flown
pair's depth is off by more, and by other terms, each along the leader's optical axis
at depth Z with baseline b:

- **matching**: dense matching interpolates the disparity; its median error is a share
  of the quantisation bound E_max (``matching_share``, measured with exact poses);
- **the baseline's length**: a relative position error sigma_b along the baseline
  scales every depth: Z sigma_b / b;
- **the relative heading** left after the images' refinement, sigma_h: it shifts every
  disparity by f sigma_h, a depth error of Z^2 sigma_h / b.

The two pose terms are one draw per capture, whose expected size is sqrt(2/pi) times
their rms; they add to the matching's in quadrature. The error along the wall's normal
is the share of it along the point's ray that the normal takes. With k views, each
follower's pair with its leader gives its points, as the assessment pools them: the
prediction is the median over all of them.
"""
from __future__ import annotations

import math

import numpy as np

from protocol.scene import Camera, ErrorBudget

from .camera_model import depth_error

MEAN_ABS_PER_RMS = math.sqrt(2 / math.pi)


def budget_m(budget: ErrorBudget, bound_m, depth_m, baseline_m):
    """The expected |depth error| along the optical axis (module docstring) of a pair
    whose Eqs. 3-4 bound is ``bound_m`` at depth ``depth_m`` and baseline ``baseline_m``
    (arrays broadcast)."""
    z, b = np.asarray(depth_m, float), np.abs(np.asarray(baseline_m, float))
    pose = MEAN_ABS_PER_RMS * np.hypot(z * budget.baseline_m / b, z * z * math.radians(budget.heading_deg) / b)
    return np.hypot(budget.matching_share * np.asarray(bound_m, float), pose)


def planning_depth(budget: ErrorBudget, bound_m, depth_m, baseline_m):
    """The planner's J_depth per wall point: the whole budget, or with ``model: paper``
    the paper's bound alone."""
    return bound_m if budget.model == "paper" else budget_m(budget, bound_m, depth_m, baseline_m)


def depth_weight(scene) -> float:
    """What one metre of J_depth weighs in Eq. 5 against J_match (dimensionless): with the
    budget, J_depth counts in the target's pixels (1 / min_resolution_px_per_m each),
    so that w1 and w2 weigh two dimensionless terms; the paper's bound counts in metres."""
    return 1.0 if scene.error_budget.model == "paper" else scene.min_resolution_px_per_m


def pair_errors_m(camera: Camera, budget: ErrorBudget, leader_ned_m: np.ndarray, r_world_from_leader: np.ndarray,
                  follower_ned_m: np.ndarray, points_ned_m: np.ndarray, normal_ned: np.ndarray) -> np.ndarray:
    """The expected |depth error| along the wall's normal ``normal_ned`` at each of
    ``points_ned_m`` for the pair (leader camera, follower camera), in metres."""
    cam = (points_ned_m - leader_ned_m) @ r_world_from_leader          # leader camera axes (x right, z forward)
    z = np.maximum(cam[:, 2], 1e-3)
    across = float((follower_ned_m - leader_ned_m) @ r_world_from_leader[:, 0])   # the follower's x, leader's axes
    b = max(abs(across), 1e-3)
    bound = depth_error(camera, min(0.0, across), max(0.0, across), z, cam[:, 0])
    along_axis = budget_m(budget, bound, z, b)
    ray = points_ned_m - leader_ned_m
    share = np.abs(ray @ normal_ned) / np.linalg.norm(ray, axis=1)
    return along_axis * share * np.linalg.norm(cam, axis=1) / z


def predicted_error_m(camera: Camera, budget: ErrorBudget, leader: tuple[np.ndarray, np.ndarray],
                      followers: list[np.ndarray], points_ned_m: np.ndarray, normal_ned: np.ndarray) -> float:
    """The median expected |error| over every follower's pair with the leader (module
    docstring); ``leader`` is (position, R_world_from_camera)."""
    errors = [pair_errors_m(camera, budget, leader[0], leader[1], f, points_ned_m, normal_ned) for f in followers]
    return float(np.median(np.concatenate(errors))) if errors else math.nan
