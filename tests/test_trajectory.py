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
