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
