"""uav_agent/executor.py: the mission executor's phases (no processes)."""
import functools
import math
from dataclasses import replace

import numpy as np
import pytest
from conftest import DATA

from ground_station.planning.planner import make_plan
from protocol.config import MissionSettings, Settings
from protocol.messages import Phase, UavState
from protocol.plan import Leg, TransitionLimits
from protocol.scene import load_scene
from uav_agent.executor import LOST_MATE_ROOM_M, Decision, ExecutorSettings, MissionExecutor, Observation

pytestmark = pytest.mark.unit


@functools.cache
def _two_teams():
    """scenes/two_teams.yaml planned once (a Plan is immutable)."""
    return make_plan(load_scene("scenes/two_teams.yaml"), time_budget_s=0.2)


def _executor() -> MissionExecutor:
    plan = make_plan(load_scene(DATA / "one_building.yaml"))
    settings = ExecutorSettings(horizon=10, period_s=0.05, mission=MissionSettings(), transitions=plan.transitions,
                                transition=plan.transition)
    return MissionExecutor("leader", plan, "m1", settings)


def _ob(t_s, armed, in_air, commands=()) -> Observation:
    return Observation(t_s, np.zeros(6), -50.0 if in_air else 0.0, 0.0, armed, armed and in_air, in_air,
                       commands=list(commands))


def test_a_landed_mission_is_done_and_an_aborted_one_aborted():
    ex = _executor()
    ex.phase = "landing"
    assert ex.decide(_ob(1.0, True, True)).phase == "landing", "still flying down"
    assert ex.decide(_ob(2.0, False, False)).phase == "done", "on the ground, disarmed: done (a new plan may come)"
    ex = _executor()
    ex.phase = "transit"
    assert ex.decide(_ob(1.0, True, True, ["abort"])).phase == "landing"
    assert ex.decide(_ob(2.0, False, False)).phase == "aborted"


def _holding_leader_with_follower_ages(ages_s, acknowledges: bool = True) -> list:
    """The leader on its first pose, its follower holding too but heard with the given
    ages (one per control step): the capture orders it gives. The follower shows an
    order it holds (``acknowledges``) as soon as it is given."""
    plan = make_plan(load_scene(DATA / "one_building.yaml"))
    settings = ExecutorSettings(horizon=10, period_s=0.05, mission=MissionSettings(), transitions="paper",
                                transition=TransitionLimits())
    ex = MissionExecutor("leader", plan, "m1", settings)
    ex.phase, ex.ready_since = "transit", 0.0
    (north, east), yaw = ex.pose(0)
    orders, captured = [], []
    for k, age in enumerate(ages_s):
        t = 10.0 + 0.05 * k
        phase = "capturing" if orders and acknowledges and not captured else "holding"
        fol = UavState(uav_id=2, t_s=t - age, north_m=0.0, east_m=0.0, down_m=-50.0, vn_m_s=0.0, ve_m_s=0.0,
                       vd_m_s=0.0, yaw_deg=0.0, step=0, phase=phase, pose_error_m=0.0, localization="gnss")
        ob = Observation(t, np.array([north, 0, 0, east, 0, 0]), -ex.capture_altitude_m(0), yaw, True, True, True,
                         follower_states={2: fol})
        d = ex.decide(ob)
        orders += [d.capture_order] if d.capture_order else []
        captured += [t] if _captured(d) is not None else []
    return (orders, captured) if not acknowledges else orders


def _captured(d) -> int | None:
    """The constellation a decision records as captured (its camera fired), if any."""
    return next((c for kind, c, _ in d.events if kind == "capture"), None)


def test_a_slow_link_stalling_now_and_then_does_not_restart_the_hold():
    stalling = [0.8 if k % 20 < 3 else 0.3 for k in range(80)]     # 0.3 s late, 0.8 s for 0.15 s each second
    orders = _holding_leader_with_follower_ages(stalling)
    assert len(orders) == 1 and orders[0].capture_t_s < 10.0 + 4.0, "a capture agreed within the 4 s"
    assert not _holding_leader_with_follower_ages([2.0] * 80), "a follower unheard for 2 s is not holding"


def test_without_the_followers_word_that_it_holds_the_order_the_leader_orders_again_further_ahead():
    orders, captured = _holding_leader_with_follower_ages([0.05] * 400, acknowledges=False)
    leads = np.diff([o.capture_t_s for o in orders])
    assert len(orders) == 6 and np.all(np.diff(leads) >= -1e-9), "each order later than the one before"
    assert len(captured) == 1 and captured[0] >= orders[-1].capture_t_s - 1e-9, "then it captures regardless"


def test_a_follower_does_not_take_an_order_that_came_too_late_to_acknowledge():
    from protocol.messages import CaptureOrder, PredictedTrajectory
    plan = make_plan(load_scene(DATA / "one_building.yaml"))
    ex = MissionExecutor("follower", plan, "m1", ExecutorSettings(10, 0.05, MissionSettings(), "paper",
                                                                  TransitionLimits()))
    ex.phase = "holding"                              # on its pose, as when the leader orders
    pred = PredictedTrajectory(uav_id=1, t0_s=9.7, dt_s=0.05, step=0, down_m=-30.0, yaw_deg=0.0,
                               states=np.zeros((10, 6)), formation=np.zeros((10, 3)))
    order = lambda t: CaptureOrder(mission_id="m1", step=0, constellation=plan.order[0], capture_t_s=t)
    ob = lambda o: Observation(10.0, np.zeros(6), -30.0, 0.0, True, True, True, leader_prediction=pred,
                               capture_order=o)
    late = ex.decide(ob(order(10.1)))                 # 0.1 s left, the leader is heard 0.3 s late
    assert late.phase != "capturing" and late.capture_sequence is None, "not taken, not captured alone"
    ex.phase = "holding"
    assert ex.decide(ob(order(10.6))).phase == "capturing", "an order with time enough is taken"


def test_a_follower_leaves_the_margin_of_its_leaders_recent_stalls_for_its_word():
    """Heard 0.1 s late now, but 0.9 s late in a stall 10 s ago: an order with 0.5 s left
    could not be acknowledged in time through another such stall, so it is not taken."""
    from protocol.messages import CaptureOrder, PredictedTrajectory
    plan = make_plan(load_scene(DATA / "one_building.yaml"))
    ex = MissionExecutor("follower", plan, "m1", ExecutorSettings(10, 0.05, MissionSettings(), "paper",
                                                                  TransitionLimits()))
    ex.phase = "transit"
    order = lambda t: CaptureOrder(mission_id="m1", step=0, constellation=plan.order[0], capture_t_s=t)
    phases = []
    for t, age, o in ((10.0, 0.9, None), (15.0, 0.1, None), (20.0, 0.1, order(20.5)), (31.0, 0.1, order(31.5))):
        pred = PredictedTrajectory(uav_id=1, t0_s=t - age, dt_s=0.05, step=0, down_m=-30.0, yaw_deg=0.0,
                                   states=np.zeros((10, 6)), formation=np.zeros((10, 3)))
        ex.phase = "holding"                          # on its pose, as when the leader orders
        phases.append(ex.decide(Observation(t, np.zeros(6), -30.0, 0.0, True, True, True, leader_prediction=pred,
                                            capture_order=o)).phase)
    assert phases[2] != "capturing", "not taken"
    assert phases[3] == "capturing", "taken once the stall is 20 s past"


def test_the_executor_flies_the_planned_dip():
    from conftest import DATA

    from ground_station.planning.planner import make_plan
    from protocol.config import MissionSettings
    from protocol.plan import parse_plan
    from protocol.scene import load_scene
    from uav_agent.executor import ExecutorSettings, MissionExecutor, Observation
    doc = make_plan(load_scene(DATA / "one_building.yaml")).to_doc()
    doc["legs"][1]["baseline_dip"] = 0.3
    plan = parse_plan(doc)
    ex = MissionExecutor("leader", plan, "m", ExecutorSettings(40, 0.05, MissionSettings(), "smooth", plan.transition))
    ex.step = 1
    leg = ex._transition(Observation(10.0, np.zeros(6), -30.0, 0.0, True, True, True), np.zeros(2))
    if leg is None:                                  # waits for the follower's word, then goes without it
        leg = ex._transition(Observation(13.0, np.zeros(6), -30.0, 0.0, True, True, True), np.zeros(2))
    assert leg.baseline_dip == 0.3


def _state(uav_id, north, east, phase="holding", step=0, t_s=10.0):
    return UavState(uav_id=uav_id, t_s=t_s, north_m=north, east_m=east, down_m=-30.0, vn_m_s=0.0, ve_m_s=0.0,
                    vd_m_s=0.0, yaw_deg=0.0, step=step, phase=phase, pose_error_m=0.0, localization="gnss")


def _prediction(t0_s, north, east, step=0, rows=10, offset=(0.0, 6.0)):
    from protocol.messages import PredictedTrajectory
    states = np.zeros((rows, 6))
    states[:, 0], states[:, 1] = north, east
    formation = np.tile([*offset, 90.0], (rows, 1))
    return PredictedTrajectory(uav_id=1, t0_s=t0_s, dt_s=0.05, step=step, down_m=-30.0, yaw_deg=0.0, states=states,
                               formation=formation)


def _follower(mission: MissionSettings = MissionSettings()) -> MissionExecutor:
    ex = MissionExecutor("follower", PLAN, "m1", ExecutorSettings(10, 0.05, mission, "smooth",
                                                                   PLAN.transition))
    ex.phase = "transit"
    return ex


PLAN = make_plan(load_scene(DATA / "one_building.yaml"))


def test_the_follower_flies_the_leaders_prediction_shifted_by_the_formation():
    ex = _follower()
    d = ex.decide(Observation(10.0, np.zeros(6), -30.0, 0.0, True, True, True,
                              leader_prediction=_prediction(10.0, 5.0, 5.0, offset=(1.0, 6.0)),
                              leader_state=_state(1, 5.0, 5.0)))
    assert np.allclose(d.ref_pos, [6.0, 11.0]) and np.allclose(d.ref_vel, 0.0)
    assert abs(d.yaw_rad - np.pi / 2) < 1e-9, "the heading the leader plans for it"


def test_a_stale_prediction_holds_the_formation_on_the_leaders_last_state():
    ex = _follower()
    d = ex.decide(Observation(20.0, np.zeros(6), -30.0, 0.0, True, True, True,
                              leader_prediction=_prediction(10.0, 5.0, 5.0, offset=(1.0, 6.0)),
                              leader_state=_state(1, 7.0, 2.0, t_s=19.9)))
    assert np.allclose(d.ref_pos, [8.0, 8.0]) and ex.prediction_steps == [0, 1]


def test_a_follower_that_has_not_heard_its_leader_stops_as_the_leader_will():
    """A link cut: the leader flies on at its velocity, then stops (its follower silent
    on its side); so does the follower, at the leader's last velocity, from where it is.
    It used to turn back to the formation about the leader's last state."""
    ex = _follower()
    moving = replace(_state(1, 7.0, 2.0, phase="transit", t_s=18.8), vn_m_s=3.0)    # 1.2 s ago at 3 m/s
    d = ex.decide(Observation(20.0, np.array([1.0, 3.0, 0.0, 8.0, 0.0, 0.0]), -30.0, 0.0, True, True, True,
                              leader_prediction=_prediction(18.8, 7.0, 2.0), leader_state=moving))
    assert ex.hold_reason == "mate silent"
    assert np.allclose(d.ref_vel[0], [3.0 - 1.5 * 0.25, 0.0]), "braking as the leader does, 1 s after its last word"
    left_m = 3.0 + 3.0 ** 2 / 3.0 - (3.0 + 3.0 * 0.2 - 0.75 * 0.2 ** 2)        # its stop less what it flew since
    assert np.allclose(ex.hold_pos, [1.0 + left_m, 8.0]), "at rest as far on as the leader"


def test_the_follower_captures_at_the_ordered_moment_once():
    from protocol.messages import CaptureOrder
    ex = _follower()
    ex.phase = "holding"                                      # on its pose, as when the leader orders
    first = PLAN.steps()[0]
    order = CaptureOrder(mission_id="m1", step=0, constellation=first.id, capture_t_s=10.1)
    ob = lambda t, o=None: Observation(t, np.zeros(6), -30.0, 0.0, True, True, True, capture_order=o,
                                       leader_prediction=_prediction(t, 0.0, 0.0), leader_state=_state(1, 0, 0))
    d = ex.decide(ob(10.0, order))
    assert (d.capture_sequence, d.capture_at_s) == (first.id + 1, 10.1) and ex.phase == "capturing", \
        "its camera is set for the instant as soon as it takes the order"
    assert ex.decide(ob(10.05)).capture_sequence is None, "once"
    d = ex.decide(ob(10.1))
    assert d.capture_sequence is None and ("capture", first.id, "follower") in d.events, "it fired by itself"
    d = ex.decide(ob(10.2, order))
    assert d.capture_sequence is None and _captured(d) is None, "an order repeated for a done step is ignored"


def test_a_follower_off_its_pose_does_not_take_a_hold_order_but_takes_a_pass_order():
    """Over the lossy link the leader ordered on a state saying the follower held its pose;
    its fix had gone stale since, its height target moved, and it was captured sinking."""
    from protocol.messages import CaptureOrder
    ex = _follower()
    first = PLAN.steps()[0]
    order = CaptureOrder(mission_id="m1", step=0, constellation=first.id, capture_t_s=10.5)
    ob = lambda t, o=None: Observation(t, np.zeros(6), -30.0, 0.0, True, True, True, capture_order=o,
                                       leader_prediction=_prediction(t, 0.0, 0.0), leader_state=_state(1, 0, 0))
    assert ex.decide(ob(10.0, order)).capture_sequence is None and ex.last_order is None, "in transit: not taken"
    passing = MissionExecutor("follower", FLY_THROUGH, "m1", ExecutorSettings.of(Settings(), FLY_THROUGH))
    passing.phase, step = "transit", PASSED_AT_SPEED
    at_speed = CaptureOrder(mission_id="m1", step=step, constellation=passing.steps[step].id, capture_t_s=20.0)
    passing.decide(Observation(10.0, np.zeros(6), -30.0, 0.0, True, True, True, capture_order=at_speed,
                               leader_prediction=_prediction(10.0, 0.0, 0.0, step=step)))
    assert passing.last_order == at_speed, "a pass's order is taken on the way"


def test_a_follower_without_a_timed_camera_tells_it_at_the_instant():
    from protocol.messages import CaptureOrder
    ex = _follower(MissionSettings(timed_capture=False))
    ex.phase = "holding"                                      # on its pose, as when the leader orders
    first = PLAN.steps()[0]
    order = CaptureOrder(mission_id="m1", step=0, constellation=first.id, capture_t_s=10.1)
    ob = lambda t, o=None: Observation(t, np.zeros(6), -30.0, 0.0, True, True, True, capture_order=o,
                                       leader_prediction=_prediction(t, 0.0, 0.0), leader_state=_state(1, 0, 0))
    assert ex.decide(ob(10.0, order)).capture_sequence is None
    d = ex.decide(ob(10.1))
    assert (d.capture_sequence, d.capture_at_s) == (first.id + 1, None) and _captured(d) == first.id


def test_pause_holds_where_it_was_and_resume_goes_back_to_the_leg():
    ex = _follower()
    moving = np.array([3.0, 1.0, 0.0, 4.0, 0.0, 0.0])             # at (3, 4), 1 m/s north
    d = ex.decide(Observation(10.0, moving, -30.0, 0.0, True, True, True, commands=["pause"]))
    assert ex.phase == "paused" and ("paused", -1, "") in d.events
    stop = 3.0 + 1.0 / (2 * ex.cfg.brake_accel_m_s2)             # where it can stop
    assert np.allclose(d.ref_pos, [stop, 4.0]) and np.allclose(d.ref_vel, 0.0)
    d = ex.decide(Observation(11.0, moving, -30.0, 0.0, True, True, True, commands=["resume"]))
    assert ex.phase != "paused" and ("resumed", -1, "") in d.events


def test_an_agent_restarted_in_flight_goes_offboard_where_it_hovers_and_a_take_off_climbs_first():
    """A follower's agent restarted mid-air finds its autopilot holding 1.1 m below the
    take-off altitude (where its failsafe left it, in the wind): offboard at once. It
    waited for PX4's take-off to reach that altitude, which a holding vehicle never does,
    and hovered until its battery was empty (the soak). A real take-off still climbs first."""
    def taking_off(down_m, vd_m_s, above_home_m):
        ex = _executor()
        ex.phase, ex.takeoff_step = "takeoff", 0
        ob = lambda t: replace(_ob(t, True, True), down_m=down_m, offboard=False, vd_m_s=vd_m_s,
                               above_home_m=above_home_m)
        return [a for t in np.arange(0.0, 2.0, 0.05) for a in ex.decide(ob(t)).actions]
    top = -(_executor().takeoff_altitude_m - 1.1)
    assert "offboard" in taking_off(top, 0.0, -top), "hovering below the take-off altitude: offboard"
    assert "offboard" not in taking_off(top, -2.5, -top), "climbing in PX4's take-off: not yet"
    assert "offboard" not in taking_off(-0.8, 0.0, 0.8), "just off the ground: not yet"


def test_a_uav_on_the_ground_arms_and_takes_off_though_its_gnss_puts_it_above_home():
    """The soak: a leader whose GNSS height had wandered 1.6 m above the home it had set at
    its last arming was taken to be in the air, and neither armed nor took off for 200 s
    while its follower climbed alone. The land detector decides; the height only until it
    has said."""
    from pymavlink.dialects.v20 import common as mav

    from uav_agent.autopilot_client import airborne
    assert not airborne(mav.MAV_LANDED_STATE_ON_GROUND, 1.6) and airborne(mav.MAV_LANDED_STATE_IN_AIR, 0.2)
    assert airborne(mav.MAV_LANDED_STATE_UNDEFINED, 1.6) and not airborne(mav.MAV_LANDED_STATE_UNDEFINED, 0.5)
    ex = _executor()
    ex.phase, ex.takeoff_step = "takeoff", 0
    on_pad = lambda t, armed: replace(_ob(t, armed, False), down_m=-1.6, offboard=False, above_home_m=1.6)
    assert ex.decide(on_pad(0.0, False)).actions == ["arm"]
    assert ex.decide(on_pad(0.5, True)).actions == ["takeoff"]


def test_a_wait_before_a_sorties_first_leg_is_waited_on_the_ground():
    """The soak: a team waited the plan's 230 s before its sortie's first leg hovering over
    its pads, and 120 s more for a late team, and then had too little battery left to fly
    the leg. It now waits on the ground, and only while that team is not past the
    constellation the wait is for."""
    plan = _two_teams()
    first, theirs = plan.teams[0].order[0], plan.teams[1].order[0]
    legs = tuple(leg for leg in plan.legs if leg.to != first)
    plan = replace(plan, legs=legs + (Leg(first, 10.0, 0.9, 6.0, wait_s=30.0, wait_for=(1, theirs)),))
    ex = _team_leader(plan, 1)
    ex.phase = "planned"
    on_pad = lambda t, other, cmds=(): replace(_ob(t, False, False, cmds), others=(other,))
    at_theirs = _state(3, 0.0, 30.0, phase="transit", step=0)
    d = ex.decide(on_pad(0.0, at_theirs, ["start"]))
    assert ex.phase == "takeoff" and not d.actions
    assert [e[0] for e in d.events] == ["started", "warning"] and "on the ground" in d.events[1][2]
    assert not any(ex.decide(on_pad(t, at_theirs)).actions for t in np.arange(0.05, 29.9, 0.5)), "the plan's wait"
    assert ex.decide(on_pad(31.0, at_theirs)).actions == [], "team 1 late: waiting on for it"
    assert ex.decide(on_pad(32.0, replace(at_theirs, step=1))).actions == ["arm"], "team 1 past it: taking off"


def test_a_team_stays_on_its_pads_while_another_teams_uav_is_over_them_or_on_its_way():
    """The soak: a team took off under one going home over its pads; that one held 110 s
    above it for the climbing team to yield, to its battery's failsafe."""
    plan = _two_teams()
    ex = _team_leader(plan, 3)
    ex.phase = "planned"
    pad = np.array(ex.team.start[1])
    on_pad = lambda t, *others, cmds=(): replace(_ob(t, False, False, cmds), others=others)
    over = replace(_state(1, *(pad + [3.0, 0.0]), phase="returning"), t_s=0.0)
    d = ex.decide(on_pad(0.0, over, cmds=["start"]))
    assert not d.actions and any("over this team's pads" in e[2] for e in d.events)
    assert not ex.decide(on_pad(1.0, over)).events, "said once"
    coming = replace(over, north_m=pad[0] + 30.0, vn_m_s=-5.0)             # 30 m off, at 5 m/s: there in 6 s
    assert not ex.decide(on_pad(2.0, coming)).actions, "on its way over them"
    passed = replace(over, north_m=pad[0] - 30.0, vn_m_s=-5.0)
    assert ex.decide(on_pad(3.0, passed)).actions == ["arm"], "past them: taking off"
    ex = _team_leader(plan, 3)
    ex.phase = "planned"
    ex.decide(on_pad(0.0, over, cmds=["start"]))
    assert ex.decide(on_pad(121.0, over)).actions == ["arm"], "not forever (a team done, holding over them)"


def test_a_restarted_agent_resumes_at_the_first_constellation_not_captured():
    ex = _executor()
    ids = [c.id for c in ex.steps]
    ex.resume({ids[0], ids[2]})
    assert ex.step == 1 and ex.capture_done == {0, 2}
    ex.resume(set(ids))
    assert ex.step == len(ids) - 1


def test_an_agent_restarted_on_the_ground_after_the_last_capture_is_done():
    ex = _executor()
    ex.resume({c.id for c in ex.steps})
    d = ex.decide(_ob(1.0, False, False))
    assert d.phase == "done" and not d.actions, "nothing to fly: done, without arming"
    assert [k for k, _, _ in d.events] == ["warning"], "not a second mission_complete"
    ex = _executor()
    ex.resume({ex.steps[0].id})
    assert ex.decide(_ob(1.0, False, False)).phase == "planned", "constellations left: it waits for the start"


def test_a_reference_beyond_the_fence_holds_and_is_reported_once():
    from dataclasses import replace
    plan = replace(PLAN, fence_m=2.0)          # the next half second of the leg leaves it
    ex = MissionExecutor("leader", plan, "m1", ExecutorSettings(10, 0.05, MissionSettings(), "paper",
                                                                 TransitionLimits()))
    ex.phase, ex.ready_since = "transit", 0.0
    ob = lambda t: Observation(t, np.array([1.0, 0, 0, 1.0, 0, 0]), -30.0, 0.0, True, True, True,
                               follower_states={2: _state(2, 0, 6, phase="transit")}, home_ne=np.zeros(2))
    first, second = ex.decide(ob(10.0)), ex.decide(ob(10.05))
    assert [e[0] for e in first.events] == ["geofence_hold"] and not second.events, "reported once"
    assert np.allclose(second.ref_pos, [1.0, 1.0]) and np.allclose(second.ref_vel, 0.0), "holding where it is"
    far = replace(PLAN, fence_m=1e4)
    ex = MissionExecutor("leader", far, "m1", ExecutorSettings(10, 0.05, MissionSettings(), "paper",
                                                                TransitionLimits()))
    ex.phase, ex.ready_since = "transit", 0.0
    assert not ex.decide(ob(10.0)).events and ex.fence_hold is None


def _team_leader(plan, uav_id):
    ex = MissionExecutor("leader", plan, "m1", ExecutorSettings(10, 0.05, MissionSettings(), "paper",
                                                                TransitionLimits()), uav_id)
    ex.phase, ex.ready_since = "transit", 0.0
    return ex


def test_a_uav_of_another_team_in_the_way_holds_the_team_and_is_reported_once():
    plan = _two_teams()
    ex = _team_leader(plan, 3)
    assert ex.team.uavs == (3, 4) and ex.other_team_uavs == {1, 2}
    here = np.array([0.0, 30.0])
    target, _ = ex.pose()
    ahead = here + 6.0 * (target - here) / np.linalg.norm(target - here)     # on its way, 6 m ahead
    fol = {4: _state(4, 0.0, 40.0, phase="transit")}
    ob = lambda t, others: Observation(t, np.array([here[0], 0, 0, here[1], 0, 0]), -50.0, 0.0, True, True, True,
                                       follower_states=fol, others=others)
    first, second = ex.decide(ob(10.0, (_state(1, *ahead),))), ex.decide(ob(10.05, (_state(1, *ahead),)))
    assert [e[0] for e in first.events] == ["separation_hold"] and "UAV 1 of another team" in first.events[0][2]
    assert not second.events and np.allclose(second.ref_vel, 0.0), "holding, said once"
    behind = here - 6.0 * (target - here) / np.linalg.norm(target - here)  # near, but moving away from it
    assert not ex.decide(ob(10.1, (_state(1, *behind),))).events and ex.separation_hold is None
    landed = replace(_state(1, *ahead), phase="landed", down_m=0.0)
    assert not ex.decide(ob(10.15, (landed,))).events and ex.separation_hold is None, "on the ground: no concern"
    on_its_pad = replace(landed, phase="takeoff")
    assert not ex.decide(ob(10.2, (on_its_pad,))).events and ex.separation_hold is None, "waiting on its pad too"
    climbing = replace(on_its_pad, down_m=-10.0)
    assert [e[0] for e in ex.decide(ob(10.25, (climbing,))).events] == ["separation_hold"], "up: in the way"


def test_a_team_going_home_has_the_right_of_way_over_a_team_at_work_whatever_its_id():
    plan = _two_teams()

    def meeting(ex, other):
        homeward = ex.phase == Phase.RETURNING
        here = ex.home_ne + [40.0, 0.0] if homeward else np.array([0.0, 30.0])
        target = ex.home_ne if homeward else ex.pose()[0]
        ahead = here + 6.0 * (target - here) / np.linalg.norm(target - here)
        mate = ex.team.uavs[1]
        fol = {mate: _state(mate, *(here + [0.0, 6.0]), phase=ex.phase)}
        ob = Observation(10.0, np.array([here[0], 0, 0, here[1], 0, 0]), -50.0, 0.0, True, True, True,
                         follower_states=fol, others=(replace(other, north_m=ahead[0], east_m=ahead[1]),))
        return ex.decide(ob).events

    at_work = _team_leader(plan, 1)
    events = meeting(at_work, _state(3, 0.0, 0.0, phase="returning"))
    assert [e[0] for e in events] == ["separation_hold"] and "it has the right of way" in events[0][2], \
        "team 0 at work yields to team 1 on its way home"
    home = _team_leader(plan, 3)
    home._go_home(Decision(home.phase, home.step), "sortie complete", home._cid())
    events = meeting(home, _state(1, 0.0, 0.0, phase="transit"))
    assert [e[0] for e in events] == ["separation_hold"] and "until it yields" in events[0][2], \
        "team 1 on its way home holds only until team 0 at work is out of its way"


def test_the_way_home_keeps_apart_from_a_team_landing_across_it_but_not_from_one_on_the_ground():
    """Team 0 flying home over team 1's pad while team 1 lands there: it holds until team
    1 is down, then flies the rest of the way home planned again from where it is."""
    plan = _two_teams()
    ex = _team_leader(plan, 1)
    ex._go_home(Decision(ex.phase, ex.step), "sortie complete", ex._cid())
    here = ex.home_ne + [40.0, 0.0]
    way = (ex.home_ne - here) / np.linalg.norm(ex.home_ne - here)
    fol = {2: _state(2, *(here + ex.offsets(ex.step)[0]), phase="returning")}
    landing = _state(3, *(here + 7.0 * way), phase="landing")
    ob = lambda t, other: Observation(t, np.array([here[0], 0, 0, here[1], 0, 0]), -40.0, 0.0, True, True, True,
                                      follower_states=fol, others=(other,))
    ex.decide(ob(10.0, replace(landing, east_m=landing.east_m + 30.0)))
    assert ex.home_leg is not None, "on its way home"
    d = ex.decide(ob(10.05, landing))
    assert [e[0] for e in d.events] == ["separation_hold"] and "it has the right of way" in d.events[0][2]
    assert np.allclose(d.ref_vel, 0.0), "holding for it"
    down = replace(landing, phase="landed", down_m=0.0)
    ex.decide(ob(20.0, down))
    assert ex.separation_hold is None, "on the ground: no one's concern"
    ex.decide(ob(20.05, down))
    assert ex.home_leg.t0_s >= 20.0, "the rest of the way home planned again from here"


def test_a_follower_of_a_trinocular_team_flies_its_own_columns_of_the_formation():
    plan = make_plan(load_scene("scenes/trinocular.yaml"))
    ex = MissionExecutor("follower", plan, "m1", ExecutorSettings(10, 0.05, MissionSettings(), "smooth",
                                                                  plan.transition), 3)
    assert ex.index == 2 and np.allclose(ex.offset(0), plan.offset(plan.teams[0].order[0], 2))
    from dataclasses import replace
    formation = np.zeros((10, 6))
    formation[:, 3:5] = [7.0, -3.0]              # UAV 3's offset; UAV 2's columns stay zero
    pred = replace(_prediction(10.0, 0.0, 0.0), formation=formation)
    ex.phase = "transit"
    d = ex.decide(Observation(10.0, np.zeros(6), -50.0, 0.0, True, True, True, leader_prediction=pred,
                              leader_state=_state(1, 0, 0)))
    assert np.allclose(d.ref_pos[-1], [7.0, -3.0])


def test_a_leader_whose_battery_only_just_lasts_the_way_home_takes_the_team_home():
    from protocol.messages import EventKind
    plan = make_plan(load_scene(DATA / "one_building.yaml"))

    def leader_with(left_s):
        ex = MissionExecutor("leader", plan, "m1", ExecutorSettings(10, 0.05, MissionSettings(), "smooth",
                                                                    plan.transition))
        ex.phase, ex.ready_since, ex.takeoff_step = "transit", 0.0, -1
        fol = UavState(uav_id=2, t_s=10.0, north_m=40.0, east_m=6.0, down_m=-30.0, vn_m_s=0.0, ve_m_s=0.0,
                       vd_m_s=0.0, yaw_deg=0.0, step=0, phase="transit", pose_error_m=0.0, localization="gnss")
        ob = Observation(10.0, np.array([40.0, 0, 0, 0, 0, 0]), -30.0, 0.0, True, True, True, above_home_m=30.0,
                         follower_states={2: fol}, battery_left_s=left_s)
        return ex, ex.decide(ob)
    ex, d = leader_with(60.0)                # 9 s of leg, 4 s to brake, 35 s to land: 48 s needed
    assert ex.home_need_s(Observation(0.0, np.array([40.0, 0, 0, 0, 0, 0]), -30.0, 0.0, True, True, True,
                                      above_home_m=30.0)) == pytest.approx(47.6, abs=0.1)
    assert d.phase == "returning" and any(kind == EventKind.BATTERY_LOW for kind, _, _ in d.events)
    ex, d = leader_with(200.0)
    assert d.phase != "returning" and not ex.battery_short


def test_with_the_plans_battery_a_leader_goes_home_by_energy_down_to_the_reserve():
    from protocol.flight_energy import HOME_ENERGY_FACTOR, HOME_MARGIN_PCT
    from protocol.messages import EventKind
    from protocol.scene import Wind
    plan = make_plan(load_scene(DATA / "one_building_sorties.yaml"))

    def leader_with(pct, wind=None):
        p = replace(plan, wind=wind)
        ex = MissionExecutor("leader", p, "m1", ExecutorSettings(10, 0.05, MissionSettings(), "smooth", p.transition))
        ex.phase, ex.ready_since, ex.takeoff_step = "transit", 0.0, -1
        fol = UavState(uav_id=2, t_s=10.0, north_m=40.0, east_m=6.0, down_m=-30.0, vn_m_s=0.0, ve_m_s=0.0,
                       vd_m_s=0.0, yaw_deg=0.0, step=0, phase="transit", pose_error_m=0.0, localization="gnss")
        ob = Observation(10.0, np.array([40.0, 0, 0, 0, 0, 0]), -30.0, 0.0, True, True, True, above_home_m=30.0,
                         follower_states={2: fol}, battery_pct=pct, battery_left_s=10_000.0)
        return ex, ob, ex.decide(ob)
    ex, ob, _ = leader_with(90.0)
    need = ex.home_need_pct(ob)
    assert 15.0 < need < 40.0, "40 m home and 30 m down on a 2-minute pack"
    go = 20.0 + HOME_ENERGY_FACTOR * need + HOME_MARGIN_PCT
    ex, _, d = leader_with(go - 1.0)
    assert d.phase == "returning" and any("above the 20 % reserve" in text for kind, _, text in d.events
                                          if kind == EventKind.BATTERY_LOW)
    ex, _, d = leader_with(go + 1.0)
    assert d.phase != "returning", "the autopilot's time left to an empty pack does not count"
    windy, ob, _ = leader_with(90.0, Wind(8.0, 180.0))              # home is south: into the wind
    assert windy.home_need_pct(ob) > 1.05 * need


def test_a_sortie_cut_short_is_started_again_as_its_rest():
    plan = make_plan(load_scene(DATA / "one_building_sorties.yaml"))
    ex = MissionExecutor("leader", plan, "m1", ExecutorSettings(10, 0.05, MissionSettings(), "smooth", plan.transition))
    start = lambda: ex.decide(Observation(10.0, np.zeros(6), 0.0, 0.0, False, False, False, commands=["start"]))
    assert ("started", -1, "leader starting sortie 1") in start().events
    first = plan.teams[0].sorties[0]
    ex.capture_done.add(0)                                     # one captured, then home on a short battery
    ex.phase = "landed"
    words = next(text for kind, _, text in start().events if kind == "started")
    assert words == f"leader flying the rest of sortie 1 ({len(first) - 1} constellations)"


def test_a_leg_starts_once_the_team_has_climbed_and_ends_at_the_capture_altitude():
    from dataclasses import replace
    ex = MissionExecutor("leader", PLAN, "m1", ExecutorSettings(10, 0.05, MissionSettings(), "smooth",
                                                                PLAN.transition))
    ex.phase, ex.ready_since = "transit", 0.0
    cruise, capture = PLAN.cruise_altitude_m(ex._cid()), ex.capture_altitude_m()
    assert cruise > capture + 1.0, "the scene's first leg is flown above its capture altitude"
    low = lambda t: replace(_state(2, 0.0, 6.0, "transit", t_s=t), down_m=-(cruise - 3.0))
    for k in range(3):
        t = 10.0 + 0.05 * k
        d = ex.decide(Observation(t, np.zeros(6), -cruise, 0.0, True, True, True, follower_states={2: low(t)}))
        assert ex.hold_reason == "climbing" and d.down_m == -cruise, "the follower is still below the cruise"
    up = replace(low(10.2), down_m=-cruise)
    ex.decide(Observation(10.2, np.zeros(6), -cruise, 0.0, True, True, True, follower_states={2: up}))
    assert ex.hold_reason != "climbing", "climbed: the leg may start"
    (north, east), _ = ex.pose()
    d = ex.decide(Observation(10.25, np.array([north, 0, 0, east, 0, 0]), -cruise, 0.0, True, True, True,
                              follower_states={2: up}))
    assert d.down_m == -capture, "on its pose: down to the capture altitude"
    assert d.gimbal_pitch_deg == PLAN.constellation(ex._cid()).poses[0].gimbal_pitch_deg


def test_a_team_near_its_pose_flies_its_leg_without_the_climb_it_will_not_make():
    """A short leg between two constellations of one wall, 2.4 m apart: the team starts
    it inside the descent radius, where it flies at the capture altitude, so it does not
    wait to climb to the cruise altitude (the soak: a follower restarted 1.1 m low
    made the team wait for the climb, both descended meanwhile, and waited for ever)."""
    from dataclasses import replace
    ex = MissionExecutor("leader", PLAN, "m1", ExecutorSettings(10, 0.05, MissionSettings(), "smooth",
                                                                PLAN.transition))
    ex.phase, ex.ready_since = "transit", 0.0
    cruise, capture = PLAN.cruise_altitude_m(ex._cid()), ex.capture_altitude_m()
    (north, east), _ = ex.pose()
    near = np.array([north + 2.0, 0, 0, east, 0, 0])
    low = lambda t: replace(_state(2, north + 2.0, east + 6.0, "transit", t_s=t), down_m=-capture)
    for k in range(3):
        t = 10.0 + 0.05 * k
        d = ex.decide(Observation(t, near, -capture, 0.0, True, True, True, follower_states={2: low(t)}))
    assert cruise > capture + 1.0 and ex.hold_reason != "climbing" and d.down_m == -capture


def test_a_follower_on_relative_localization_flies_at_its_leaders_true_height():
    from dataclasses import replace
    ex = _follower()
    ex.step = 1
    (north, east), _ = ex.pose()
    capture = ex.capture_altitude_m()
    lead = replace(_state(1, north, east - 2.0, "holding", step=1), down_m=-capture - 0.4)   # its GNSS reads 0.4 m low
    pred = _prediction(10.0, north, east - 2.0, step=1)
    ob = lambda bias: Observation(10.05, np.array([north, 0, 0, east, 0, 0]), -capture, 0.0, True, True, True,
                                  leader_prediction=pred, leader_state=lead, height_bias_m=bias)
    assert ex.decide(ob(None)).down_m == pytest.approx(-capture), "on GNSS: its own capture altitude"
    # the images say its estimate reads 0.4 m low against the leader's
    assert ex.decide(ob(0.4)).down_m == pytest.approx(-capture + 0.4)
    assert ex.decide(ob(9.0)).down_m == pytest.approx(-capture + 3.0), "never corrected by more than 3 m"
    ex.phase = Phase.HOLDING
    assert ex.decide(ob(0.1)).down_m == pytest.approx(-capture + 3.0), "held while it holds its pose"


def test_a_follower_holds_its_pose_only_on_a_fresh_relative_fix_and_on_gnss_after_20_s_without():
    """The soak: 0.9 s after a link cut a follower still on its GNSS counted as holding,
    and the pair was captured 1.9 m off its formation by truth."""
    ex = _follower()
    capture = ex.capture_altitude_m()
    lead, offset = np.array([20.0, 10.0]), ex.offset(0)
    here = lead + offset
    ob = lambda t, fresh: Observation(t, np.array([here[0], 0, 0, here[1], 0, 0]), -capture, math.pi / 2, True,
                                      True, True, leader_prediction=_prediction(t, *lead, offset=tuple(offset)),
                                      leader_state=_state(1, *lead, t_s=t), capture_ready=fresh)
    ex.decide(ob(10.0, True))
    assert ex.phase == "holding", "on a fresh fix: holding"
    ex.decide(ob(10.05, False))
    assert ex.phase == "transit", "no fresh fix: not holding yet"
    phases = [(ex.decide(ob(float(t), False)), ex.phase) for t in np.arange(10.1, 30.2, 0.5)]
    assert all(p == "transit" for d, p in phases[:-2]) and phases[-1][1] == "holding", "after 20 s: on GNSS"
    warned = [e for d, _ in phases for e in d.events if e[0] == "warning"]
    assert len(warned) == 1 and "no relative fix" in warned[0][2]


def test_a_follower_captures_at_its_constellations_gimbal_pitch_even_when_the_leader_moved_on():
    ex = _follower()
    ex.phase = "holding"                                      # on its pose, as when the leader orders
    (north, east), _ = ex.pose(0)
    from protocol.messages import CaptureOrder
    order = CaptureOrder(mission_id="m1", step=0, constellation=ex.steps[0].id, capture_t_s=10.1)
    d = ex.decide(Observation(10.0, np.array([north, 0, 0, east, 0, 0]), -30.0, 0.0, True, True, True,
                              leader_prediction=_prediction(10.0, north, east - 2.0, step=0), capture_order=order,
                              leader_state=_state(1, north, east - 2.0, step=0)))
    assert d.capture_sequence == ex.steps[0].id + 1 and d.capture_at_s == 10.1
    moved_on = _prediction(10.05, north, east - 2.0, step=1)      # the leader's next step heard before the instant
    d = ex.decide(Observation(10.05, np.array([north, 0, 0, east, 0, 0]), -30.0, 0.0, True, True, True,
                              leader_prediction=moved_on, leader_state=_state(1, north, east - 2.0, step=1)))
    assert d.gimbal_pitch_deg == ex.steps[0].poses[1].gimbal_pitch_deg != ex.steps[1].poses[1].gimbal_pitch_deg
    d = ex.decide(Observation(10.15, np.array([north, 0, 0, east, 0, 0]), -30.0, 0.0, True, True, True,
                              leader_prediction=moved_on, leader_state=_state(1, north, east - 2.0, step=1)))
    assert _captured(d) == ex.steps[0].id


def test_a_team_that_yields_steps_aside_from_one_with_the_right_of_way_coming_at_it():
    plan = _two_teams()
    ex = _team_leader(plan, 3)                                          # team 1 yields to team 0
    target, _ = ex.pose()
    still = np.array([target[0], 0, 0, target[1], 0, 0])               # holding on its pose
    fol = {4: _state(4, target[0], target[1] + 8.0, phase="holding")}
    coming = _state(1, target[0] - 15.0, target[1] + 1.0, phase="transit")
    coming = replace(coming, vn_m_s=4.0)                                # 15 m south, heading north, 1 m to the east
    d = ex.decide(Observation(10.0, still, -50.0, 0.0, True, True, True, follower_states=fol, others=(coming,)))
    assert [e[0] for e in d.events] == ["separation_hold"] and "right of way" in d.events[0][2]
    step = d.ref_pos[-1] - target
    assert abs(step[0]) < 1e-6 and step[1] < -10.0, "across its path, to the west, the side the team is on"
    passing = replace(coming, east_m=target[1] + 30.0)
    assert ex.decide(Observation(10.1, still, -50.0, 0.0, True, True, True, follower_states=fol,
                                 others=(passing,))).events == [] and ex.separation_hold is None, "it passes by"


def test_a_team_with_the_right_of_way_goes_on_past_one_that_yields_and_holds_only_well_inside():
    plan = _two_teams()
    ex = _team_leader(plan, 1)                                          # team 0: the right of way
    assert ex.team.id == 0
    here = np.array([0.0, 0.0])
    target, _ = ex.pose()
    way = (target - here) / np.linalg.norm(target - here)
    fol = {2: _state(2, 0.0, 6.0, phase="transit")}
    ob = lambda t, at: Observation(t, np.array([here[0], 0, 0, here[1], 0, 0]), -50.0, 0.0, True, True, True,
                                   follower_states=fol, others=(_state(3, *at),))
    assert ex.decide(ob(10.0, here + 13.0 * way)).events == [], "a yielding team 13 m ahead: on its way"
    d = ex.decide(ob(10.05, here + 6.0 * way))
    assert [e[0] for e in d.events] == ["separation_hold"] and "until it yields" in d.events[0][2]


def _waiting_for_team_0(wait_s: float):
    """Team 1's leader whose first leg waits ``wait_s`` for team 0 to pass its second
    constellation; a function of (time, team 0's leader's step and phase) that decides
    one step."""
    from protocol.plan import Leg
    plan = make_plan(load_scene("scenes/two_teams.yaml"))
    first, theirs = plan.teams[1].order[0], plan.teams[0].order[1]
    legs = tuple(leg for leg in plan.legs if leg.to != first) + (Leg(first, 10.0, 0.9, 5.0, wait_s=wait_s,
                                                                     wait_for=(0, theirs)),)
    plan = replace(plan, legs=legs)
    ex = MissionExecutor("leader", plan, "m1", ExecutorSettings(10, 0.05, MissionSettings(), "smooth",
                                                                plan.transition), uav_id=3)
    ex.phase, ex.ready_since, ex.takeoff_step = "transit", 0.0, -1
    start = np.array([*plan.teams[1].start[0], 0.0])
    cruise = plan.cruise_altitude_m(first)

    def at(t, other_step, other_phase="transit"):
        lead = _state(1, 0.0, 0.0, other_phase, step=other_step, t_s=t)
        fol = replace(_state(4, start[0], start[1] + 10.0, "transit", t_s=t), down_m=-cruise)
        return ex.decide(Observation(t, np.array([start[0], 0, 0, start[1], 0, 0]), -cruise, 0.0, True, True, True,
                                     follower_states={4: fol}, others=(lead,)))
    return ex, at


def test_a_planned_wait_for_another_team_is_stretched_while_that_team_is_late():
    ex, at = _waiting_for_team_0(2.0)
    at(10.0, 0)
    at(13.0, 1)                                                   # past the plan's 2 s: team 0 is still at it
    assert ex.leg is None and "waiting for team 0" in ex.hold_reason
    at(14.0, 2)                                                   # it has passed: the leg is planned
    at(14.1, 2)
    assert ex.leg is not None


def test_a_planned_wait_for_another_team_ends_once_that_team_is_past_it():
    """A wait planned against a clock that slipped (a sortie cut short, faults): the
    team it waits for is past the constellation already, so the team goes at once
    instead of hovering out the plan's minutes; heard on the ground between its sorties
    with the constellation still ahead, the planned wait stands."""
    ex, at = _waiting_for_team_0(200.0)
    at(10.0, 1, "landed")
    at(10.1, 1, "landed")
    assert ex.leg is None, "team 0 not yet past it, on the ground: the plan's wait"
    at(10.2, 2)
    at(10.3, 2)
    assert ex.leg is not None and ex.leg.t0_s < 11.0, "team 0 is past it: the leg at once"
    ex, at = _waiting_for_team_0(200.0)
    at(10.0, 5, "done")
    at(10.1, 5, "done")
    assert ex.leg is not None, "team 0 done"


def _fly_ideally(ex, t0, t1, follower_acknowledges=True):
    """The leader on its reference exactly, its follower holding every order it is given
    (or none): (t, decision) of every step from t0 to t1."""
    x, yaw, out, order = np.zeros(6), ex.pose(ex.step - 1)[1], [], None
    x[[0, 3]] = ex.pose(ex.step - 1)[0]
    for k in range(int(round((t1 - t0) / ex.cfg.period_s))):
        t = t0 + k * ex.cfg.period_s
        phase = "capturing" if order is not None and follower_acknowledges and order.step == ex.step else \
            "holding" if follower_acknowledges and not x[[1, 4]].any() else "transit"
        fol = replace(_state(2, x[0], x[3] + 6.0, phase, step=ex.step, t_s=t), down_m=-ex.capture_altitude_m())
        d = ex.decide(Observation(t, x.copy(), -ex.capture_altitude_m(), yaw, True, True, True,
                                  follower_states={2: fol}))
        yaw, order = d.yaw_rad, d.capture_order or order
        if d.ref_pos is not None:
            x[[0, 3]], x[[1, 4]] = d.ref_pos[0], d.ref_vel[0]
        out.append((t, d))
    return out


FLY_THROUGH = make_plan(load_scene(DATA / "long_wall.yaml"))


def _fly_through_leader(step: int = 1):
    ex = MissionExecutor("leader", FLY_THROUGH, "m1", ExecutorSettings.of(Settings(), FLY_THROUGH))
    ex.phase, ex.ready_since, ex.step, ex.takeoff_step = "transit", 0.0, step, 1
    ex.capture_done.update(range(step))
    return ex


PASSED_AT_SPEED = 2                       # the long wall's step whose leg ends at speed


def test_a_fly_through_orders_each_capture_as_its_leg_begins_and_flies_on_through_the_poses():
    """On a long wall the team passes constellation 2 at its pass speed: the capture is
    agreed as the leg to it begins, for the control step the team reaches its poses, and
    the next leg goes on from there at once, at that speed."""
    ex = _fly_through_leader()
    steps = _fly_ideally(ex, 10.0, 45.0)
    orders = [(t, d.capture_order) for t, d in steps if d.capture_order is not None]
    captures = [(t, _captured(d)) for t, d in steps if _captured(d) is not None]
    set_for = {d.capture_sequence - 1: (t, d.capture_at_s) for t, d in steps if d.capture_sequence is not None}
    assert [c for _, c in captures][:3] == [1, 2, 3]
    for cid in (1, 2, 3):
        ordered_at, order = next((t, o) for t, o in orders if o.constellation == cid)
        fired_at = next(t for t, c in captures if c == cid)
        if cid == 2:
            assert order.capture_t_s - ordered_at > 5.0, "a pass at speed: agreed a whole leg ahead"
        else:
            assert order.capture_t_s - ordered_at < 0.5, "a pass at rest: by the hold rule"
        assert abs(fired_at - order.capture_t_s) < 1e-6, "fired at the agreed control step"
        assert set_for[cid][1] == order.capture_t_s and set_for[cid][0] < order.capture_t_s - 0.05, \
            "the camera set for the instant, ahead of it"
    at_pass = next(d for t, d in steps if _captured(d) == 2)
    pass_speed = FLY_THROUGH.leg_to(2).pass_speed_m_s
    assert pass_speed > 2.0
    assert np.linalg.norm(at_pass.ref_vel[0]) == pytest.approx(pass_speed, abs=0.1), "flies on through"
    fired = dict((c, t) for t, c in captures)
    speed_at = lambda t0: min(np.linalg.norm(d.ref_vel[0]) for t, d in steps if abs(t - t0) < 1.0)
    assert speed_at(fired[2]) > 1.0, "no slowing down through the pass"
    still = [t for t, d in steps if np.linalg.norm(d.ref_vel[0]) < 1e-6 and fired[2] < t < fired[3]]
    ordered_at = next(t for t, o in orders if o.constellation == 3)
    assert still and ordered_at - still[0] == pytest.approx(ex.cfg.pass_settle_s, abs=0.11), \
        "at 3, a corner, the team stops: the capture is ordered once it held still for the settle"


def test_a_pass_whose_follower_does_not_hold_the_order_is_missed_and_captured_holding():
    ex = _fly_through_leader(PASSED_AT_SPEED)
    steps = _fly_ideally(ex, 10.0, 30.0, follower_acknowledges=False)
    assert not any(d.capture_sequence or _captured(d) is not None for _, d in steps), "nobody captures alone"
    warnings = [e for _, d in steps for e in d.events if "pass missed" in e[2]]
    assert warnings and PASSED_AT_SPEED in ex.hold_steps and ex.step == PASSED_AT_SPEED, \
        "the constellation is captured holding instead"


def test_a_pause_mid_pass_drops_the_pass_on_both_sides():
    ex = _fly_through_leader(PASSED_AT_SPEED)
    steps = _fly_ideally(ex, 10.0, 12.0)
    order = next(d.capture_order for _, d in steps if d.capture_order is not None)
    assert ex.passing and order.capture_t_s > 14.0
    ex.decide(Observation(12.0, np.zeros(6), -ex.capture_altitude_m(), 0.0, True, True, True, commands=["pause"]))
    assert not ex.passing and ex.step in ex.hold_steps and ex.phase == "paused"
    fol = MissionExecutor("follower", FLY_THROUGH, "m1", ExecutorSettings.of(Settings(), FLY_THROUGH))
    fol.last_order, fol.camera_at, fol.camera_cid = order, order.capture_t_s, order.constellation
    fol.phase = "capturing"
    d = fol.decide(Observation(12.0, np.zeros(6), -30.0, 0.0, True, True, True, commands=["pause"]))
    assert fol.last_order is None and d.cancel_captures, "a follower calls off a dropped pass's image"


def test_a_leader_that_lost_a_follower_mid_leg_stops_as_that_one_will_clear_of_it_then_plans_the_rest_again():
    """A trinocular team on its leg, UAV 3's agent gone: its autopilot flies on at its
    last velocity for COM_OF_LOSS_T, then brakes. The leader (and UAV 2, on the leader's
    kept formation, never on the leader) moves as it will and comes to rest clear of it.
    Once UAV 3 is back the rest of the leg is planned from where the team is."""
    plan = make_plan(load_scene("scenes/trinocular.yaml"))
    ex = MissionExecutor("leader", plan, "m1", ExecutorSettings(10, 0.05, MissionSettings(), "smooth",
                                                                plan.transition))
    ex.phase, ex.ready_since = "transit", 0.0
    cruise = plan.cruise_altitude_m(ex._cid())
    offs = ex.offsets(0)
    mates = lambda t: {u: replace(_state(u, *o, "transit", t_s=t), down_m=-cruise, vn_m_s=2.0)
                       for u, o in zip((2, 3), offs)}
    ob = lambda t, **kw: Observation(t, np.array([0.0, 2.0, 0, 0.0, 0, 0]), -cruise, 0.0, True, True, True, **kw)
    for k in range(60):
        d = ex.decide(ob(10.0 + 0.05 * k, follower_states=mates(10.0 + 0.05 * k)))
    assert ex.leg is not None, "on the leg"
    rows = d.formation[0]
    lost = mates(13.0)
    lost[3] = replace(lost[3], t_s=12.9)
    d = ex.decide(ob(13.0, peer_alive=False, follower_states=lost))
    assert np.allclose(d.formation[0], rows), "the formation kept while holding"
    assert np.allclose(d.ref_vel[0], [2.0, 0.0]), "on at UAV 3's velocity while its autopilot flies on"
    u3_rest = offs[1] + [2.0 * (1.0 + 2.0 / (2 * 1.5)), 0.0]
    want = plan.min_leg_separation_m + LOST_MATE_ROOM_M
    for rest in (ex.hold_pos, ex.hold_pos + rows[0:2]):
        assert np.linalg.norm(rest - u3_rest) >= want - 1e-6, "at rest clear of UAV 3's stop"
    ex.decide(ob(30.0, follower_states=mates(30.0)))
    ex.decide(ob(30.05, follower_states=mates(30.05)))
    assert ex.leg is not None and ex.leg.t0_s >= 30.0, "the rest of the leg planned again, from here"
    assert np.allclose(ex.leg.offset_from, offs), "from where the followers are"



def test_a_leader_holds_while_a_follower_back_from_a_failsafe_is_held_by_its_autopilot():
    """The soak (seed 11): a follower's agent frozen 4 s, its autopilot in HOLD; the
    leader heard it again and flew its leg on at 4 m/s past the follower, still held
    for 2.5 s more (0.65 m apart by truth). It now holds until the follower is offboard."""
    ex = MissionExecutor("leader", PLAN, "m1", ExecutorSettings(10, 0.05, MissionSettings(), "smooth",
                                                                PLAN.transition))
    ex.phase, ex.ready_since = "transit", 0.0
    cruise = PLAN.cruise_altitude_m(ex._cid())
    mate = lambda t, offboard: {2: replace(_state(2, *ex.offsets(0)[0], "transit", t_s=t), down_m=-cruise,
                                           offboard=offboard)}
    ob = lambda t, offboard: Observation(t, np.zeros(6), -cruise, 0.0, True, True, True,
                                         follower_states=mate(t, offboard))
    d = ex.decide(ob(10.0, False))
    assert ex.hold_reason == "mate held" and np.allclose(d.ref_vel, 0.0), "still, while its mate is held"
    for k in range(1, 40):
        d = ex.decide(ob(10.0 + 0.05 * k, True))
    assert ex.hold_reason is None and ex.leg is not None and ex.leg.t0_s > 10.0, "its leg, once the mate flies"


@pytest.mark.parametrize("role", ["leader", "follower"])
def test_a_capture_agreed_for_an_instant_ahead_is_called_off_when_the_mate_is_lost_before_it(role):
    """The soak (seed 11): the router killed just after the order; the follower fired
    on it, the leader, its acknowledgement unheard, captured 7 s later. Each side now
    calls the capture off when it loses the other's liveliness before the instant."""
    from protocol.messages import CaptureOrder
    first = PLAN.steps()[0]
    if role == "follower":
        ex = _follower()
        ex.phase = "holding"
        order = CaptureOrder(mission_id="m1", step=0, constellation=first.id, capture_t_s=10.3)
        ex.decide(Observation(10.0, np.zeros(6), -30.0, 0.0, True, True, True, capture_order=order,
                              leader_prediction=_prediction(10.0, 0.0, 0.0), leader_state=_state(1, 0, 0)))
        assert ex.camera_at == 10.3
    else:
        ex = _executor()
        ex.phase, ex.capture_at, ex.camera_at, ex.camera_cid = "capturing", 10.3, 10.3, first.id
    silent = Observation(10.05, np.zeros(6), -30.0, 0.0, True, True, True,
                         leader_state=_state(1, 0, 0, t_s=8.0), follower_states={2: _state(2, 0, 6, t_s=8.0)})
    ex.decide(silent)
    assert ex.camera_at == 10.3, "a one-sided silence (a lossy link) calls nothing off: the mate may fire"
    lost = Observation(10.1, np.zeros(6), -30.0, 0.0, True, True, True, peer_alive=False,
                       leader_state=_state(1, 0, 0, t_s=10.0))
    d = ex.decide(lost)
    assert d.cancel_captures and ex.camera_at is None and ex.phase == "holding", "its camera called off"
    later = ex.decide(replace(lost, t_s=10.4))
    assert not any(e[0] == "capture" for e in later.events) and later.capture_sequence is None


@pytest.mark.parametrize("role, case", [("leader", "lost"), ("leader", "held"), ("follower", "lost"),
                                        ("follower", "held")])
def test_a_uav_whose_battery_runs_short_while_its_mate_is_lost_or_held_goes_home_alone_above_it(role, case):
    """It held for its mate until the autopilot's critical level, below the reserve. Now,
    once its battery only just lasts the way home, the autopilot's return takes it home
    alone, climbing first over its mate and the way home; while the battery lasts it holds."""
    from protocol.messages import EventKind
    from uav_agent.executor import RETURN, RETURN_OVER_MATE_M
    plan = make_plan(load_scene(DATA / "one_building.yaml"))

    def flown(left_s):
        ex = MissionExecutor(role, plan, "m1", ExecutorSettings(10, 0.05, MissionSettings(), "smooth",
                                                                plan.transition), 1 if role == "leader" else 2)
        ex.phase, ex.phase, ex.ready_since, ex.takeoff_step = "takeoff", "transit", 0.0, -1
        mate = UavState(uav_id=2 if role == "leader" else 1, t_s=10.0, north_m=40.0, east_m=6.0, down_m=-33.0,
                        vn_m_s=0.0, ve_m_s=0.0, vd_m_s=0.0, yaw_deg=0.0, step=0, phase="transit", pose_error_m=0.0,
                        localization="gnss", offboard=case == "lost")
        for k in range(40):
            t = 10.0 + 0.05 * k
            seen = {"follower_states": {2: replace(mate, t_s=t)}} if role == "leader" else \
                {"leader_state": replace(mate, t_s=t)}
            d = ex.decide(Observation(t, np.array([40.0, 0, 0, 0, 0, 0]), -30.0, 0.0, True, True, True,
                                      above_home_m=30.0, battery_left_s=left_s, peer_alive=case != "lost", **seen))
            if d.phase == Phase.FAILSAFE:
                return ex, d
        return ex, d
    ex, d = flown(200.0)
    assert d.phase != Phase.FAILSAFE and ex.hold_reason in ("peer lost", "mate held"), "it holds while it lasts"
    assert ex.undeclared_transitions == 0
    ex, d = flown(60.0)                      # 48 s needed to get home and land
    assert d.phase == Phase.FAILSAFE and RETURN in d.actions
    assert ex.return_above_home_m == pytest.approx(33.0 + RETURN_OVER_MATE_M), "over its mate, which is higher"
    said = [detail for kind, _, detail in d.events if kind == EventKind.BATTERY_LOW]
    assert said and "home alone" in said[0], said
    assert ex.undeclared_transitions == 0
