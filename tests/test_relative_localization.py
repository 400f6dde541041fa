"""uav_agent/vision.py and relative_localization.py: the leader's features, the follower's
fixes and their filter, in process on a stand-in bus (rendered frames, a UWB range, the
leader's state)."""
import dataclasses
import math
import threading

import numpy as np
import pytest

from protocol.downward_camera import DownwardCamera
from protocol.keys import Keys
from protocol.messages import DownwardFrame, RelativeFixReport, UavState, UwbRange
from protocol.run_log import RunFiles
from simulator.camera import GroundRenderer
from uav_agent.relative_localization import FollowerLocalizer
from uav_agent.vision import FollowerFixes, LatestWorker, LeaderFeatures

from conftest import wait_for

pytestmark = pytest.mark.unit
KEYS, CAM = Keys("rl"), DownwardCamera()


class StandInBus:
    """Subscriptions and publishers by key, delivered at once."""
    def __init__(self):
        self.handlers, self.published = {}, {}

    def subscribe(self, key, cls, handler, inline=False):
        self.handlers.setdefault(key, []).append(handler)

    def publisher(self, key, cls):
        bus = self

        class Pub:
            def put(self, msg):
                bus.published.setdefault(key, []).append(msg)
                for h in bus.handlers.get(key, []):
                    h(msg)
        return Pub()

    def deliver(self, key, msg):
        for h in self.handlers.get(key, []):
            h(msg)


def _frame(renderer, uav_id, t_s, pos, euler):
    img = renderer.render(pos, euler)
    return DownwardFrame(uav_id=uav_id, t_s=t_s, width_px=CAM.width_px, height_px=CAM.height_px,
                         hfov_deg=CAM.hfov_deg, roll_deg=math.degrees(euler[0]), pitch_deg=math.degrees(euler[1]),
                         yaw_deg=math.degrees(euler[2]), image=img.tobytes())


@pytest.fixture
def pair(tmp_path):
    bus = StandInBus()
    leader, fixes = LeaderFeatures(bus, KEYS, 1), FollowerFixes(bus, KEYS, 2, 1)
    follower = FollowerLocalizer(bus, KEYS, 2, 1, RunFiles(tmp_path))
    yield bus, leader, follower
    for part in (leader, fixes, follower):
        part.close()


def test_the_follower_fixes_its_position_relative_to_the_leader(pair, tmp_path):
    bus, leader, follower = pair
    renderer = GroundRenderer(CAM)
    lead_pos, offset = np.array([30.0, -20.0, -50.0]), np.array([1.5, 6.0, 0.1])
    att = np.radians([1.0, -0.5, 90.0])
    for k in range(3):
        t = 10.0 + 0.2 * k
        bus.deliver(KEYS.uwb(2), UwbRange(t_s=t, uav_a=1, uav_b=2, range_m=float(np.linalg.norm(offset))))
        bus.deliver(KEYS.camera(2), _frame(renderer, 2, t, lead_pos + offset, att))
        bus.deliver(KEYS.camera(1), _frame(renderer, 1, t, lead_pos, att))
        assert wait_for(lambda: len(follower.fixes) >= k + 1, 5.0), "a fix from each pair of frames"
    assert KEYS.features(1) in bus.published, "the leader published its features"
    assert all(f.uav_id == 2 and f.leader_id == 1 for f in bus.published[KEYS.relative_fix(2)])
    follower.note_leader_state(UavState(uav_id=1, t_s=10.4, north_m=lead_pos[0], east_m=lead_pos[1], down_m=-50.0,
                                        vn_m_s=0.0, ve_m_s=0.0, vd_m_s=0.0, yaw_deg=90.0, step=0, phase="holding",
                                        pose_error_m=0.0, localization="gnss"))
    follower.fold_fixes()                          # after the last step's setpoint
    state = follower.update(10.4, np.zeros(2))
    assert state == "relative"
    assert np.linalg.norm(follower.position(10.4) - (lead_pos[:2] + offset[:2])) < 0.3
    follower.record_fused(10.4, lead_pos[:2] + offset[:2], state)
    follower.close()
    rows = (tmp_path / "relloc.csv").read_text().splitlines()
    assert rows[0].startswith("t_s,rel_north_m") and len(rows) >= 3
    assert (tmp_path / "localization.csv").read_text().splitlines()[1].split(",")[3] == "1", "state index of relative"


def test_without_a_range_the_fix_is_refused_and_without_the_leader_no_position(pair):
    """The frame is answered all the same (a lockstep world waits for the answer)."""
    bus, leader, follower = pair
    renderer = GroundRenderer(CAM)
    bus.deliver(KEYS.camera(2), _frame(renderer, 2, 5.0, np.array([0.0, 6.0, -50.0]), np.zeros(3)))
    bus.deliver(KEYS.camera(1), _frame(renderer, 1, 5.0, np.array([0.0, 0.0, -50.0]), np.zeros(3)))
    assert wait_for(lambda: len(follower.fixes) == 1, 5.0)
    fix = follower.fixes[0]
    assert fix.t_s == 5.0 and not fix.valid and "no UWB range" in fix.reason
    follower.fold_fixes()
    assert follower.update(5.0, np.zeros(2)) == "gnss" and follower.position(5.0) is None


def test_the_height_bias_compares_estimates_and_images_at_each_fixs_own_time(pair):
    """A follower descending at 0.5 m/s whose estimate reads 0.4 m low: fixes that come
    0.3 s late still give its bias, not the descent."""
    _, _, follower = pair
    true_down = lambda t: -35.0 + 0.5 * t
    biases = []
    for k in range(200):
        t = 0.05 * k
        follower.note_leader_state(UavState(uav_id=1, t_s=t, north_m=0.0, east_m=0.0, down_m=-30.0, vn_m_s=0.0,
                                            ve_m_s=0.0, vd_m_s=0.0, yaw_deg=0.0, step=0, phase="transit",
                                            pose_error_m=0.0, localization="gnss"))
        follower.note_own_height(t, true_down(t) + 0.4)
        if k % 5 == 0 and t >= 0.3:
            follower._fold_height(t - 0.3, true_down(t - 0.3) + 30.0)
            biases.append(follower.height_bias_m)
    assert len(biases) > 30 and max(abs(b - 0.4) for b in biases) < 0.01


def test_a_climb_between_rare_fixes_does_not_bend_their_horizontal_part(pair):
    """The follower climbs 0.4 m towards the leader's height while a fix comes once a
    second, 0.3 s late, and its altitude estimate reads 0.4 m low: the height
    difference the fixes are taken with follows the climb, so their horizontal part
    stays the true 2.2 m."""
    bus, _, follower = pair
    rel_down = lambda t: -0.6 + 0.1 * min(max(t - 2.0, 0.0), 4.0)
    lead = UavState(uav_id=1, t_s=0.0, north_m=0.0, east_m=0.0, down_m=-20.0, vn_m_s=0.0, ve_m_s=0.0, vd_m_s=0.0,
                    yaw_deg=0.0, step=0, phase="transit", pose_error_m=0.0, localization="gnss")
    for k in range(200):
        t = 0.05 * k
        follower.note_leader_state(dataclasses.replace(lead, t_s=t))
        follower.note_own_height(t, -20.0 + rel_down(t) + 0.4)
        if k % 20 == 6:
            t_fix = t - 0.3
            bus.deliver(KEYS.relative_fix(2), RelativeFixReport(
                uav_id=2, leader_id=1, t_s=t_fix, rel_north_m=0.0, rel_east_m=-2.2, rel_down_m=rel_down(t_fix),
                matches=500, inliers=400, valid=True))
        follower.update(t, np.zeros(2))
        follower.fold_fixes()                      # after the step's setpoint, as the agent does
    assert follower.filter.accepted == 10
    assert abs(follower.height_difference_at(t) - rel_down(t)) < 0.01
    assert np.linalg.norm(follower.position(t) - np.array([0.0, -2.2])) < 0.01


def test_a_fix_both_altitude_estimates_contradict_is_not_taken(pair, tmp_path):
    """A fix that passed its image checks but puts the follower 5.5 m below the leader
    while both altitude estimates say they fly level: rejected, so it neither starts
    the filter nor enters the height difference; the three true fixes after it start it."""
    bus, _, follower = pair
    lead = UavState(uav_id=1, t_s=0.0, north_m=0.0, east_m=0.0, down_m=-8.0, vn_m_s=0.0, ve_m_s=0.0, vd_m_s=0.0,
                    yaw_deg=0.0, step=0, phase="takeoff", pose_error_m=0.0, localization="gnss")
    fixes = {20: (1.79, -1.43, 5.54), 30: (0.0, 6.0, -0.15), 40: (0.0, 6.0, -0.15), 50: (0.0, 6.0, -0.15)}
    for k in range(60):
        t = 0.05 * k
        follower.note_leader_state(dataclasses.replace(lead, t_s=t))
        follower.note_own_height(t, -8.15)
        if k in fixes:
            n, e, d = fixes[k]
            bus.deliver(KEYS.relative_fix(2), RelativeFixReport(uav_id=2, leader_id=1, t_s=t, rel_north_m=n,
                                                                rel_east_m=e, rel_down_m=d, matches=63, inliers=34,
                                                                valid=True))
        follower.update(t, np.zeros(2))
        follower.fold_fixes()                      # after the step's setpoint, as the agent does
    follower.close()
    assert follower.filter.accepted == 3 and follower.down_m == pytest.approx(-0.15)
    assert np.linalg.norm(follower.position(t) - np.array([0.0, 6.0])) < 0.01
    rows = [r.split(",") for r in (tmp_path / "relloc.csv").read_text().splitlines()[1:]]
    assert [r[6] for r in rows] == ["0", "0", "0", "1"]
    assert [float(r[7]) for r in rows] == [0.0] * 4          # each folded at its own step


def test_a_fix_that_comes_late_is_logged_with_its_age(pair, tmp_path):
    """Fixes that reach the follower two control steps after their frames' time (a slow
    link or vision): relloc.csv says they were 0.1 s old when the filter took them."""
    bus, _, follower = pair
    lead = UavState(uav_id=1, t_s=0.0, north_m=0.0, east_m=0.0, down_m=-8.0, vn_m_s=0.0, ve_m_s=0.0, vd_m_s=0.0,
                    yaw_deg=0.0, step=0, phase="takeoff", pose_error_m=0.0, localization="gnss")
    for k in range(20):
        t = 0.05 * k
        follower.note_leader_state(dataclasses.replace(lead, t_s=t))
        follower.note_own_height(t, -8.0)
        if k >= 2 and k % 4 == 0:
            bus.deliver(KEYS.relative_fix(2), RelativeFixReport(uav_id=2, leader_id=1, t_s=0.05 * (k - 2),
                                                                rel_north_m=0.0, rel_east_m=6.0, rel_down_m=0.0,
                                                                matches=63, inliers=34, valid=True))
        follower.update(t, np.zeros(2))
        follower.fold_fixes()
    follower.close()
    rows = [r.split(",") for r in (tmp_path / "relloc.csv").read_text().splitlines()[1:]]
    assert len(rows) == 4 and [float(r[7]) for r in rows] == pytest.approx([0.1] * 4)


def test_a_busy_worker_keeps_the_newest_item_of_each_slot():
    """An own frame waiting behind a busy worker is not replaced by the leader's features
    that came after it; a newer frame does replace it."""
    started, busy, done = threading.Event(), threading.Event(), []
    worker = LatestWorker("test", lambda item: (item == "first" and (started.set(), busy.wait(2.0)),
                                                done.append(item)))
    worker.put("first", "frame")
    assert started.wait(2.0), "the worker took the first item"
    worker.put("old frame", "frame")
    worker.put("new frame", "frame")
    worker.put("features", "leader")
    busy.set()
    assert wait_for(lambda: len(done) == 3, 2.0)
    worker.stop()
    assert done == ["first", "new frame", "features"]


def _leader_state(t_s: float, north_m: float, vn_m_s: float) -> UavState:
    return UavState(uav_id=1, t_s=t_s, north_m=north_m, east_m=0.0, down_m=-30.0, vn_m_s=vn_m_s, ve_m_s=0.0,
                    vd_m_s=0.0, yaw_deg=0.0, step=0, phase="transit", pose_error_m=0.0, localization="gnss")


@pytest.mark.parametrize("late_s", [0.2, 0.4])
def test_the_leaders_velocity_reported_late_corrects_what_the_filter_moved_with(tmp_path, late_s):
    """The leader sets off at 1 m/s; its states reach the follower ``late_s`` late, so the
    filter first moves r with the old velocity (none). When the reports of the start come,
    the intervals they span are moved again: no error stays in r (0.15-0.35 m without)."""
    follower = FollowerLocalizer(StandInBus(), KEYS, 2, 1, RunFiles(tmp_path))
    follower.filter.fix(0.0, np.array([-5.0, 0.0]))
    leader_north = lambda t: max(t - 1.0, 0.0)
    sent = [(k * 0.05, _leader_state(k * 0.05, leader_north(k * 0.05), 1.0 if k * 0.05 >= 1.0 else 0.0))
            for k in range(80)]
    for k in range(1, 80):
        t = k * 0.05
        for t_sent, s in [x for x in sent if x[0] + late_s <= t + 1e-9 and x[0] + late_s > t - 0.05 + 1e-9]:
            follower.note_leader_state(s)
        follower.update(t, np.zeros(2))
    truth = np.array([-5.0 - leader_north(3.95), 0.0])
    assert np.linalg.norm(follower.filter.r - truth) < 0.06


def test_through_a_link_cut_the_leader_is_carried_on_the_teams_stop_rule_not_given_up_for_gnss(tmp_path):
    """Both at 4.5 m/s, the follower 5 m behind; the link is cut at 2 s, for good. Each side stops by
    the rule for a silent mate: on 1 s, then braking at 1.5 m/s². The follower's estimate
    carries the leader on that rule: its relative position stays true and
    is flown on (degraded: not fresh enough for a capture) however long the cut, instead of
    the GNSS fallback whose two biases would move the holding pair a metre or more."""
    follower = FollowerLocalizer(StandInBus(), KEYS, 2, 1, RunFiles(tmp_path))
    for _ in range(3):
        follower.filter.fix(0.0, np.array([-5.0, 0.0]))
    speed, cut_s = 4.5, 2.0
    stop = lambda t: speed * t if t <= cut_s + 1.0 else (
        speed * (cut_s + 1.0) + speed * min(t - cut_s - 1.0, 3.0) - 0.75 * min(t - cut_s - 1.0, 3.0) ** 2)
    own_speed = lambda t: speed if t <= cut_s + 1.0 else max(speed - 1.5 * (t - cut_s - 1.0), 0.0)
    states = []
    for k in range(1, 841):                           # a 40 s cut: longer than the fixes' 30 s fallback
        t = k * 0.05
        if t <= cut_s:
            follower.note_leader_state(_leader_state(t, stop(t), speed))
        states.append(follower.update(t, np.array([own_speed(t), 0.0])))
        follower.fold_fixes()
    assert np.allclose(follower.leader_at(42.0)[0], [stop(42.0), 0.0], atol=1e-6), "the leader at rest where it stops"
    assert np.linalg.norm(follower.position(42.0) - [stop(42.0) - 5.0, 0.0]) < 0.05
    assert "gnss" not in states and states[-1] == "relative_degraded"
    believed = follower.position(42.0)
    follower.note_leader_state(_leader_state(42.05, stop(42.0) + 1.5, 0.0))   # it went 1.5 m farther than modelled
    assert follower.update(42.1, np.zeros(2)) == "relative_degraded", "heard again: the fixes may come again"
    assert np.linalg.norm(follower.position(42.1) - believed) < 1e-6, "the follower's position goes on, no jump"
    assert np.allclose(follower.filter.r, [-6.5, 0.0], atol=0.05), "and its relative position is the real one"
