"""protocol/downward_camera.py: footprints and their overlap."""
import numpy as np
import pytest

pytestmark = pytest.mark.unit


def test_overlap_of_footprints_with_collinear_edges_is_exact():
    from protocol.downward_camera import polygon_overlap
    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    for dx in (0.0, 2.0, 5.0, 9.99):
        assert abs(polygon_overlap(square, square + [dx, 0.0]) - (10.0 - dx) / 10.0) < 1e-9
    assert polygon_overlap(square, square + [0.0, 10.5]) == 0.0
    assert abs(polygon_overlap(square, square[::-1] + [3.0, 4.0]) - 0.42) < 1e-9     # either orientation


def test_level_footprints_at_once_are_each_poses_footprint():
    from protocol.downward_camera import DownwardCamera, footprint, level_footprints
    cam = DownwardCamera()
    ne, yaw = np.array([[1.0, 2.0], [5.0, -3.0], [-40.0, 7.5]]), np.array([0.3, -2.0, 3.1])
    each = [footprint(cam, np.array([*p, -25.0]), np.array([0.0, 0.0, y])) for p, y in zip(ne, yaw)]
    assert np.allclose(level_footprints(cam, ne, 25.0, yaw), each, atol=1e-9)
