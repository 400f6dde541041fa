"""uav_agent/position_source.py: GNSS or the leader plus the relative fix."""
import numpy as np
import pytest

from protocol.messages import Localization
from uav_agent.position_source import HOLDING_GNSS_NOISE_M, RELATIVE_POSITION_NOISE_M, PositionSource

pytestmark = pytest.mark.unit
GNSS, VEL = np.array([10.0, 20.0]), np.zeros(2)


class Relative:
    def __init__(self, state, fused):
        self.state, self.fused, self.calls = state, fused, []

    def update(self, t_s, own_velocity):
        self.calls.append(t_s)
        return self.state

    def position(self, t_s):
        return self.fused


def test_a_uav_without_relative_localization_flies_on_gnss():
    src = PositionSource()
    m = src.measure(GNSS, VEL, 1.0, holding=False)
    assert m.position_ne_m is GNSS and m.noise_m is None and m.localization == Localization.GNSS
    assert src.measure(GNSS, VEL, 1.0, holding=True).noise_m == HOLDING_GNSS_NOISE_M, "holding: lean on velocity"


@pytest.mark.parametrize("state", ["relative", "relative_degraded"])
def test_a_follower_with_fixes_flies_on_the_fused_relative_position(state):
    fused = np.array([10.3, 19.8])
    rel = Relative(state, fused)
    m = PositionSource(rel).measure(GNSS, VEL, 2.0, holding=True)
    assert m.position_ne_m is fused and m.noise_m == RELATIVE_POSITION_NOISE_M and m.localization == state
    assert rel.calls == [2.0]
    assert m.capture_ready == (state == "relative"), "a capture needs a fresh fix"


def test_a_follower_falls_back_to_gnss_without_fixes_or_a_fused_position():
    assert PositionSource(Relative("gnss", np.ones(2))).measure(GNSS, VEL, 1.0, False).position_ne_m is GNSS
    m = PositionSource(Relative("relative", None)).measure(GNSS, VEL, 1.0, False)
    assert m.position_ne_m is GNSS and m.localization == Localization.GNSS, "what it is on: GNSS"
    assert not m.capture_ready, "fixes expected and none: no capture on GNSS"
    assert PositionSource().measure(GNSS, VEL, 1.0, False).capture_ready, "GNSS alone: GNSS is all there is"
