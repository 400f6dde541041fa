"""Smooth transitions: a leg is one planned, dynamically feasible motion of the formation."""
import math

import numpy as np
import pytest

from ground_station.planning import tour
from protocol.transition import Transition, Trapezoid, polar_blend

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("length", [0.5, 5.0, 20.0, 200.0])
def test_trapezoid_respects_its_limits_and_arrives(length):
    p = Trapezoid(length, 4.5, 1.4)
    t = np.linspace(0, p.duration_s, 2001)
    s, v = p.at(t)
    assert abs(s[-1] - length) < 1e-9 and abs(v[-1]) < 1e-9 and s[0] == 0 and v[0] == 0
    assert v.max() <= 4.5 + 1e-9
    a = np.diff(v) / np.diff(t)
    assert np.abs(a).max() <= 1.4 + 1e-6
    assert np.allclose(np.diff(s) / np.diff(t), (v[1:] + v[:-1]) / 2, atol=1e-2)


@pytest.mark.parametrize("length, v0, v1", [(20.0, 3.0, 3.0), (20.0, 0.0, 3.0), (20.0, 3.0, 0.0), (2.0, 3.0, 3.0),
                                             (1.0, 0.0, 4.0), (200.0, 2.0, 1.0)])
def test_a_pass_profile_leaves_and_arrives_at_its_end_speeds_within_its_limits(length, v0, v1):
    p = Trapezoid(length, 4.5, 1.4, v0, v1)
    t = np.linspace(0, p.duration_s, 4001)
    s, v = p.at(t)
    assert abs(s[-1] - length) < 1e-9 and s[0] == 0 and abs(v[0] - v0) < 1e-9
    assert abs(v[-1] - p.end_m_s) < 1e-9 and p.end_m_s <= v1 + 1e-9
    assert p.end_m_s == pytest.approx(v1) or p.end_m_s == pytest.approx(math.sqrt(v0 ** 2 + 2 * 1.4 * length))
    assert v.max() <= 4.5 + 1e-9 and np.abs(np.diff(v) / np.diff(t)).max() <= 1.4 + 1e-6
    assert np.allclose(np.diff(s) / np.diff(t), (v[1:] + v[:-1]) / 2, atol=1e-2)


def test_transition_blends_offset_and_headings_continuously():
    leg = Transition.plan(5.0, [0, 0], [40, 30], [0, 3], [2, 0], (0.0, 0.5), (math.pi / 2, -2.5), 4.5, 1.4,
                          math.radians(30))
    t = np.linspace(5.0, 5.0 + leg.duration_s, 4000)
    r = leg.sample(t)
    assert np.allclose(r["pos"][0], [0, 0]) and np.allclose(r["pos"][-1], [40, 30])
    assert np.allclose(r["offset"][0], [0, 3]) and np.allclose(r["offset"][-1], [2, 0])
    for key in ("offset", "pos"):
        assert np.abs(np.diff(r[key], axis=0)).max() < 0.05, f"{key} has no jump"
    for key in ("leader_yaw", "follower_yaw"):
        rate = np.abs(np.diff(np.unwrap(r[key]))) / np.diff(t)
        assert rate.max() <= math.radians(30) * 1.0001
    assert abs(r["follower_yaw"][-1] - (-2.5)) < 1e-6


def test_time_costs_know_the_turn():
    start = np.array([[0.0, 0.0], [0.0, 5.0]])
    poses = np.array([[[10.0, 0.0], [10.0, 5.0]], [[10.0, 0.0], [10.0, 5.0]]])
    yaws = np.array([[0.0, 0.0], [math.pi, math.pi]])
    times = tour.leg_times(start, poses, np.zeros(2), yaws, 4.5, 1.4, math.radians(30))
    assert abs(times[0, 1] - 2 * math.sqrt(10 / 1.4)) < 1e-9            # a short leg, no turn
    assert abs(times[1, 2] - 1.5 * math.pi / math.radians(30)) < 1e-9    # same place, half a turn


def test_polar_blend_turns_a_swapping_formation_around_the_leader():
    u = np.linspace(0, 1, 101)
    off = polar_blend(np.array([0.0, 10.0]), np.array([0.0, -4.0]), u)
    assert np.allclose(off[0], [0, 10]) and np.allclose(off[-1], [0, -4], atol=1e-9)
    assert np.linalg.norm(off, axis=1).min() >= 4.0 - 1e-9       # never through the leader


def test_neither_uav_exceeds_the_limits_on_a_leg():
    leg = Transition.plan(0.0, [0, 0], [40, 0], [0, 10], [0, -10], (0.0, 0.0), (0.0, 0.0), 4.5, 1.2,
                          math.radians(30))
    t = np.linspace(0, leg.duration_s, 4001)
    r = leg.sample(t)
    for path in (r["pos"], r["pos"] + r["offset"]):
        v = np.linalg.norm(np.diff(path, axis=0), axis=1) / np.diff(t)
        assert v.max() <= 4.5 * 1.01
    fol_len = np.linalg.norm(np.diff(r["pos"] + r["offset"], axis=0), axis=1).sum()
    assert fol_len > 40 * 1.1                          # the follower's path is the longer one ...
    assert leg.duration_s > 40 / 4.5 + 4.5 / 1.2       # ... and sets the pace


def test_a_pass_leg_keeps_the_formation_rigid_through_its_ends():
    """A fly-through leg leaves and reaches its poses at the pass speed along the leg, with
    the follower's offset still there: every UAV of the team has the same velocity."""
    leg = Transition.plan(0.0, [0, 0], [30, 0], [[0, 4]], [[0, 5]], (0.0, 0.0), (0.0, 0.0), 4.5, 1.4,
                          math.radians(30), pass_m_s=(3.0, 3.0))
    r = leg.sample(np.array([0.0, 1e-4, leg.duration_s - 1e-4, leg.duration_s]))
    assert np.allclose(r["vel"][[0, -1]], [[3.0, 0.0], [3.0, 0.0]]) and leg.end_speed_m_s == pytest.approx(3.0)
    offset_rate = np.diff(r["offset"], axis=0)[[0, -1]] / 1e-4
    assert np.abs(offset_rate).max() < 1e-3
    assert np.allclose(r["offset"][[0, -1]], [[0, 4], [0, 5]])
    turning = Transition.plan(0.0, [0, 0], [10, 0], [[0, 4]], [[0, 4]], (0.0, 0.0), (1.5, 1.5), 4.5, 1.4,
                              math.radians(30), pass_m_s=(3.0, 3.0))
    assert turning.end_speed_m_s == 0.0, "a heading still turning at the pose: the team stops there"
