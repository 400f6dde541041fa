"""ground_station/planning/depth_budget.py: the whole error budget of a pair's depth,
against the pure geometry and against rendered pairs with injected relative errors."""
import math
from dataclasses import replace

import numpy as np
import pytest

from ground_station.assessment.assess import assess
from ground_station.planning.camera_model import depth_error
from ground_station.planning.depth_budget import MEAN_ABS_PER_RMS, pair_errors_m
from protocol.scene import ErrorBudget

from test_capture_quality import PLAN, SCENE, _run

pytestmark = pytest.mark.unit

LEVEL_NORTH = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])   # camera axes -> NED, facing north


def _wall(distance_m, n=41):
    """Points on a wall facing the camera at the origin (north of it), and its normal."""
    east = np.linspace(-8.0, 8.0, n)
    return np.column_stack([np.full(n, distance_m), east, np.zeros(n)]), np.array([-1.0, 0.0, 0.0])


def test_without_pose_errors_the_budget_is_the_matching_share_of_the_papers_bound():
    pts, normal = _wall(20.0)
    got = pair_errors_m(SCENE.camera, ErrorBudget(1.0, 0.0, 0.0), np.zeros(3), LEVEL_NORTH, np.array([0, 2.0, 0]),
                        pts, normal)
    assert np.allclose(got, depth_error(SCENE.camera, 0.0, 2.0, 20.0, pts[:, 1]), rtol=1e-9)
    left = pair_errors_m(SCENE.camera, ErrorBudget(1.0, 0.0, 0.0), np.zeros(3), LEVEL_NORTH, np.array([0, -2.0, 0]),
                         pts, normal)
    assert np.allclose(left, depth_error(SCENE.camera, -2.0, 0.0, 20.0, pts[:, 1]), rtol=1e-9), "a follower on the left"


def test_the_pose_terms_scale_as_distance_over_baseline_and_its_square():
    pts, normal = _wall(20.0, 1)
    only_b = ErrorBudget(0.0, 0.01, 0.0)
    e = lambda budget, z, b: pair_errors_m(SCENE.camera, budget, np.zeros(3), LEVEL_NORTH, np.array([0, b, 0]),
                                           _wall(z, 1)[0], normal)[0]
    assert e(only_b, 20.0, 2.0) == pytest.approx(MEAN_ABS_PER_RMS * 20.0 * 0.01 / 2.0)
    assert e(only_b, 20.0, 4.0) == pytest.approx(e(only_b, 20.0, 2.0) / 2)
    only_h = ErrorBudget(0.0, 0.0, 0.05)
    assert e(only_h, 20.0, 2.0) == pytest.approx(MEAN_ABS_PER_RMS * 400.0 * math.radians(0.05) / 2.0)
    assert e(only_h, 10.0, 2.0) == pytest.approx(e(only_h, 20.0, 2.0) / 4)


@pytest.mark.parametrize("error_m", [0.0, 0.01, 0.03, 0.10])
@pytest.mark.heavy
def test_the_prediction_matches_rendered_pairs_with_an_injected_baseline_error(tmp_path, error_m):
    c = PLAN.constellation(0)
    along = np.subtract(c.poses[1].ne, c.poses[0].ne)
    along /= np.linalg.norm(along)
    budget = ErrorBudget(PLAN.error_budget.matching_share, error_m / MEAN_ABS_PER_RMS, 0.0)
    run = _run(tmp_path, replace(PLAN, error_budget=budget), SCENE, [0], np.array([*(error_m * along), 0.0]))
    w = assess(run)[0]
    assert w.median_m == pytest.approx(w.predicted_m, rel=0.3), \
        f"{100 * error_m:.0f} cm along the baseline: measured {w.median_m:.3f} m, predicted {w.predicted_m:.3f} m"
