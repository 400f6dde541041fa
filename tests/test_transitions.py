"""Smooth transitions: a leg is one planned, dynamically feasible motion of the formation."""
import math

import numpy as np
import pytest

from ground_station import tour
from protocol.transition import Transition, Trapezoid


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


def _constellation(cid, lead, offset, yaw_deg):
    from types import SimpleNamespace as NS
    return NS(id=cid, poses=(NS(north_m=lead[0], east_m=lead[1], yaw_deg=yaw_deg),
                             NS(north_m=lead[0] + offset[0], east_m=lead[1] + offset[1], yaw_deg=yaw_deg)))


@pytest.mark.parametrize("baseline_m", [18.0, 20.0])
def test_a_long_turning_baseline_gets_intermediate_formations(baseline_m):
    """Near b_max, a baseline that turns 90 deg with the headings passes offsets
    diagonal to the cameras: the direct blend drops under the planned 55 %; the
    planner shortens the baseline mid-leg just enough, never under b_min, and the
    leg's ends stay the constellations'."""
    from ground_station.leg_check import PLANNED_OVERLAP, check_legs
    from ground_station.plan import TRANSITION
    from protocol.downward_camera import DownwardCamera
    cam = DownwardCamera(640, 480, 60.0)
    steps = [_constellation(1, (0.0, 0.0), (0.0, baseline_m), 0.0),
             _constellation(2, (30.0, 30.0), (baseline_m, 0.0), 90.0)]
    start = np.array([[0.0, 0.0], [0.0, baseline_m]])
    direct = Transition.plan(0.0, (0, 0), (30, 30), (0, baseline_m), (baseline_m, 0), (0, 0),
                             (math.pi / 2, math.pi / 2), 4.5, 1.2, math.radians(30.0))
    from ground_station.leg_check import _check
    assert _check(2, direct, cam, 50.0).min_overlap < PLANNED_OVERLAP
    leg = check_legs(start, steps, cam, 50.0, TRANSITION, min_separation_m=2.0)[1]
    assert leg.baseline_dip > 0 and leg.min_overlap >= PLANNED_OVERLAP and leg.min_separation_m >= 2.0
    dipped = Transition.plan(0.0, (0, 0), (30, 30), (0, baseline_m), (baseline_m, 0), (0, 0),
                             (math.pi / 2, math.pi / 2), 4.5, 1.2, math.radians(30.0), leg.baseline_dip)
    ends = dipped.sample(np.array([0.0, dipped.duration_s]))["offset"]
    assert np.allclose(ends, [[0.0, baseline_m], [baseline_m, 0.0]], atol=1e-9)
    assert dipped.duration_s >= direct.duration_s - 1e-9, "the follower's longer path paces the leg"


def test_the_executor_flies_the_planned_dip():
    from conftest import DATA
    from ground_station.plan import make_plan, parse_plan
    from ground_station.scene import load_scene
    from protocol.config import MissionSettings
    from uav_agent.executor import ExecutorSettings, MissionExecutor, Observation
    doc = make_plan(load_scene(DATA / "one_building.yaml")).raw
    doc["legs"][1]["baseline_dip"] = 0.3
    ex = MissionExecutor("leader", parse_plan(doc), "m", ExecutorSettings(40, 0.05, 4.5, MissionSettings(),
                                                                           transitions="smooth"))
    ex.step = 1
    leg = ex._transition(Observation(10.0, np.zeros(6), -30.0, 0.0, True, True, True), np.zeros(2))
    if leg is None:                                  # waits for the follower's word, then goes without it
        leg = ex._transition(Observation(13.0, np.zeros(6), -30.0, 0.0, True, True, True), np.zeros(2))
    assert leg.baseline_dip == 0.3
