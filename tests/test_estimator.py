"""uav_agent/estimator.py: the Kalman filters."""
import numpy as np
import pytest

from protocol.model import load_model
from uav_agent.estimator import HorizontalKalman, VerticalFilter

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


@pytest.mark.parametrize("holding, moved_at_most_m", [(False, 0.25), (True, 0.03)])
def test_holding_still_the_altitude_leans_on_the_vertical_speed_not_on_the_position_drift(holding, moved_at_most_m):
    """The reported altitude steps 0.5 m (its bias drifting) while the UAV is still: in
    a hold the filtered altitude, which the altitude hold flies on, moves a tenth as much
    over the next second as in transit, so the UAV does not sink through its capture."""
    f = VerticalFilter()
    for k in range(20):
        f.update(-30.0, 0.0, k * 0.05, holding)
    moved = [abs(f.update(-29.5, 0.0, 1.0 + k * 0.05, holding) + 30.0) for k in range(1, 21)]
    assert moved[-1] <= moved_at_most_m and moved[-1] > moved_at_most_m / 10
