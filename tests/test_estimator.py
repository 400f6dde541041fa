"""uav_agent/estimator.py: the Kalman filters."""
import numpy as np
import pytest

from protocol.model import load_model
from uav_agent.estimator import HorizontalKalman

pytestmark = pytest.mark.unit
MODEL = load_model()


def test_kalman_estimates_velocity_and_acceleration():
    kf = HorizontalKalman(MODEL, 0.05)
    Ad, Bd = MODEL.discrete(0.05)
    x = np.zeros(6)
    rng = np.random.default_rng(1)
    u = np.array([3.0, -2.0])
    est = None
    for k in range(200):
        x = Ad @ x + Bd @ u
        est = kf.update(x[[0, 3]] + 0.1 * rng.standard_normal(2), x[[1, 4]] + 0.03 * rng.standard_normal(2),
                        (k + 1) * 0.05, u)
    err = np.abs(est - x)
    assert err[[0, 1, 3, 4]].max() < 0.05 and err[[2, 5]].max() < 0.2     # acceleration: only from velocity
