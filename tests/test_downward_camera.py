"""protocol/downward_camera.py: footprints and their overlap."""
import numpy as np
import pytest

pytestmark = pytest.mark.unit


def test_overlap_of_footprints_with_collinear_edges_is_exact():
    from protocol.downward_camera import overlaps
    square = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])
    one = lambda a, b: float(overlaps(a[None], b[None])[0])
    for dx in (0.0, 2.0, 5.0, 9.99):
        assert abs(one(square, square + [dx, 0.0]) - (10.0 - dx) / 10.0) < 1e-9
    assert one(square, square + [0.0, 10.5]) == 0.0
    assert abs(one(square, square[::-1] + [3.0, 4.0]) - 0.42) < 1e-9     # either orientation


def test_footprints_are_where_the_image_corners_see_the_ground_and_a_camera_that_sees_the_sky_has_none():
    from protocol.downward_camera import DownwardCamera, footprint, footprints, ground_homography
    cam = DownwardCamera()
    corners_px = np.array([[0, 0], [cam.width_px, 0], [cam.width_px, cam.height_px], [0, cam.height_px]], float)
    rng = np.random.default_rng(4)
    pos = np.column_stack([rng.uniform(-50, 50, (6, 2)), -rng.uniform(5, 60, 6)])
    euler = np.radians(np.column_stack([rng.uniform(-8, 8, (6, 2)), rng.uniform(-180, 180, 6)]))
    pos[4, 2], euler[5, 1] = 1.0, np.radians(80.0)                  # below the ground; looking at the horizon
    rings, ground = footprints(cam, pos, euler)
    assert ground.tolist() == [True] * 4 + [False, False]
    for i in range(4):                                              # the ground maps back onto the corners
        seen = np.column_stack([rings[i], np.ones(4)]) @ ground_homography(cam, pos[i], euler[i]).T
        assert np.allclose(seen[:, :2] / seen[:, 2:], corners_px, atol=1e-6)
        assert np.allclose(footprint(cam, pos[i], euler[i]), rings[i])
    assert len(footprint(cam, pos[5], euler[5])) == 0


def test_level_footprints_at_once_are_each_poses_footprint():
    from protocol.downward_camera import DownwardCamera, footprint, level_footprints
    cam = DownwardCamera()
    ne, yaw = np.array([[1.0, 2.0], [5.0, -3.0], [-40.0, 7.5]]), np.array([0.3, -2.0, 3.1])
    each = [footprint(cam, np.array([*p, -25.0]), np.array([0.0, 0.0, y])) for p, y in zip(ne, yaw)]
    assert np.allclose(level_footprints(cam, ne, 25.0, yaw), each, atol=1e-9)
