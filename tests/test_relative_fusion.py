"""uav_agent/relative_fusion.py: the follower's relative filter."""
import math

import numpy as np
import pytest

from uav_agent.relative_fusion import FusionSettings, RelativeFilter


def fly(filt, truth, t_end, rng, fix_every=4, delay_steps=2, outliers=()):
    """20 Hz propagation with noisy velocities; fixes (0.25 m noise) every
    ``fix_every`` steps, handed over ``delay_steps`` late. Returns errors."""
    errs, pending = [], []
    for k in range(int(t_end / 0.05)):
        t = k * 0.05
        filt.propagate(t, truth.vel(t) + 0.04 * rng.standard_normal(2))
        if k % fix_every == 0:
            fix = truth.pos(t) + 0.25 * rng.standard_normal(2)
            pending.append((k + delay_steps, t, fix + (5.0 if k in outliers else 0.0)))
        for due, t_fix, fix in [p for p in pending if p[0] == k]:
            filt.fix(t_fix, fix)
        pending = [p for p in pending if p[0] > k]
        if filt.r is not None:
            errs.append(np.linalg.norm(filt.r - truth.pos(t)))
    return np.array(errs)


pytestmark = pytest.mark.unit


class Swing:
    """The follower swinging around the leader: 10 m baseline, 0.1 rad/s."""
    def pos(self, t):
        return 10.0 * np.array([math.cos(0.1 * t), math.sin(0.1 * t)])

    def vel(self, t):
        return np.array([-math.sin(0.1 * t), math.cos(0.1 * t)])


def test_filter_averages_fixes_well_below_their_noise():
    errs = fly(RelativeFilter(), Swing(), 60.0, np.random.default_rng(1))
    tail = errs[400:]
    assert np.sqrt(np.mean(tail ** 2)) < 0.10          # fixes are 0.25 m per axis


def test_late_fixes_are_taken_against_the_estimate_of_their_time():
    late = fly(RelativeFilter(), Swing(), 60.0, np.random.default_rng(2), delay_steps=8)[400:]
    assert np.sqrt(np.mean(late ** 2)) < 0.12


def test_an_outlier_is_gated_and_counted():
    f = RelativeFilter()
    errs = fly(f, Swing(), 30.0, np.random.default_rng(3), outliers={200})
    assert f.rejected >= 1 and errs[210:260].max() < 0.3


def test_a_wrong_start_is_never_flown_on_and_the_agreeing_fixes_start_it():
    f = RelativeFilter()
    f.propagate(0.0, np.zeros(2))
    assert not f.fix(0.0, np.array([30.0, 0.0]))       # a wrong first fix is not believed alone
    assert f.state(0.0) == "gnss"
    errs = fly(f, Swing(), 30.0, np.random.default_rng(4))
    assert f.state(30.0) == "relative" and errs[-100:].max() < 0.3


def test_a_run_of_rejections_acquires_again_from_agreeing_fixes():
    f = RelativeFilter()
    fly(f, Swing(), 10.0, np.random.default_rng(5))
    f.shift(np.array([3.0, 0.0]))                       # the estimate is wrong: every fix is rejected
    n = f.cfg.restart_after_rejections
    for k in range(n):
        f.propagate(10.0 + 0.2 * k, Swing().vel(10.0 + 0.2 * k))
        assert not f.fix(10.0 + 0.2 * k, Swing().pos(10.0 + 0.2 * k))
    assert f.state(10.0 + 0.2 * n) == "gnss"
    errs = fly(f, Swing(), 20.0, np.random.default_rng(6))
    assert errs[-50:].max() < 0.3


def test_state_degrades_then_falls_back_to_gnss():
    f = RelativeFilter(FusionSettings(degraded_after_s=2.0, fallback_after_s=10.0))
    assert f.state(0.0) == "gnss"
    f.propagate(0.0, np.zeros(2))
    for _ in range(f.cfg.acquire_fixes):
        f.fix(0.0, np.array([5.0, 0.0]))
    assert f.state(1.0) == "relative"
    assert f.state(5.0) == "relative_degraded"
    assert f.state(11.0) == "gnss"
    f.fix(11.0, np.array([5.0, 0.0]))
    assert f.state(11.5) == "relative"


def test_a_fix_keeps_its_range_and_direction_with_the_filtered_height():
    from uav_agent.relative_fusion import horizontal_fix
    fix = np.array([2.4, 1.8, 0.9])                   # 3 m horizontal, a noisy 0.9 m height difference
    h = horizontal_fix(fix, down_m=0.2)
    assert np.isclose(np.hypot(*h) ** 2 + 0.2 ** 2, fix @ fix)           # the range is kept
    assert np.isclose(h[1] / h[0], 0.75)                                  # so is the direction
    assert np.hypot(*h) > 3.0                                             # the noise no longer shortens it


def test_a_gap_in_the_leaders_data_is_bridged_honestly_and_agreeing_fixes_believed():
    f = RelativeFilter()
    for k in range(40):                                   # settled on fixes at 10 Hz, still
        f.propagate(0.1 * k, np.zeros(2))
        f.fix(0.1 * k, np.array([0.0, 6.0]))
    assert f.state(3.9) == "relative"
    f.propagate(16.9, np.array([4.0, 0.0]))              # 13 s without the leader, then it is back, moving
    assert np.allclose(f.r, [4.0 * f.cfg.bridge_s, 6.0], atol=0.05), "no 13 s of the velocity at the gap's end"
    assert math.sqrt(f.P[0, 0]) > 10.0, "its uncertainty: about the gap's length at 1 m/s"
    assert f.state(16.9) == "gnss", "too unsure after the gap to fly on"
    assert not f.fix(16.9, np.array([8.0, 4.0])), "one fix after the gap is not believed alone"
    f.fix(17.0, np.array([30.0, 4.0]))                   # nor a wrong one among them
    f.fix(17.1, np.array([8.05, 4.0]))
    assert not f.fix(17.2, np.array([7.95, 4.0])) and f.state(17.2) == "gnss"
    assert f.fix(17.3, np.array([8.0, 4.0])), "the last three agree"
    assert np.allclose(f.r, [8.0, 4.0], atol=0.06) and f.state(17.3) == "relative"
