"""ground_station/planning/camera_model.py: Eqs. 1-4 and 6-7."""
import math

import numpy as np
import pytest

from ground_station.planning.camera_model import (
    d_max,
    depth_error,
    l_max,
    match_cost,
    view_angle_deg,
)
from protocol.scene import Camera

pytestmark = pytest.mark.unit


def test_paper_numbers():
    cam = Camera(4.7, 60, 1024)
    assert round(d_max(cam, 25), 1) == 35.5 or abs(d_max(cam, 25) - 35.4) < 0.1
    assert abs(l_max(cam, 25) - 20.5) < 0.05


def test_depth_error_grows_with_distance_and_shrinks_with_baseline():
    cam = Camera(4.7, 60, 1024)
    s = np.linspace(0, 10, 11)
    near = depth_error(cam, 3, 7, 10, s).mean()
    far = depth_error(cam, 3, 7, 20, s).mean()
    wide = depth_error(cam, 1, 9, 10, s).mean()
    assert far > near > wide > 0


def test_match_cost_is_zero_at_zero_and_increasing():
    assert match_cost(0.0) == 0.0
    assert match_cost(10.0) < match_cost(20.0)
    assert abs(view_angle_deg(2 * 50 * math.tan(math.radians(5)), 50) - 10) < 1e-9
