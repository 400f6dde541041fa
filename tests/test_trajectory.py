"""uav_agent/trajectory.py: reference trajectories."""
import numpy as np
import pytest

from uav_agent import trajectory

pytestmark = pytest.mark.unit


def test_shifted_prediction_aligns_by_time_and_extrapolates():
    states = np.zeros((10, 6))
    states[:, 0] = np.arange(1, 11) * 0.5            # moving north at 10 m/s, rows at t0 + k dt
    states[:, 2] = 10.0
    pos, vel = trajectory.shifted_prediction(1.0, 0.05, states, 1.1, 0.05, 12, np.array([0.0, 2.0]))
    assert np.allclose(pos[0], [1.5, 2.0]) and np.allclose(vel[:, 0], 10.0)
    assert np.allclose(pos[-1], [7.0, 2.0])          # beyond the last row (t = 1.5): its velocity


def test_a_vehicle_that_lost_its_setpoints_flies_on_then_brakes_to_its_stopping_point():
    from uav_agent.trajectory import coast_and_brake
    t = np.arange(0.0, 6.0, 0.01)
    moved, vel = coast_and_brake(np.array([3.0, 4.0]), 1.0, 1.5, t)
    speed = np.linalg.norm(vel, axis=1)
    assert np.allclose(speed[t < 1.0], 5.0) and speed[-1] == 0.0
    assert np.allclose(np.diff(speed[(t > 1.0) & (t < 4.3)]) / 0.01, -1.5, atol=1e-6), "braking at 1.5 m/s^2"
    assert np.allclose(moved[-1], np.array([0.6, 0.8]) * (5.0 + 25.0 / 3.0)), "on 1 s, then v^2 / 2a"
    assert np.allclose(np.diff(moved, axis=0) / 0.01, vel[1:], atol=0.01), "positions and velocities agree"
