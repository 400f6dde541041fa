"""Unit tests of the mission executor's phases (no processes)."""
import numpy as np

from ground_station.plan import make_plan
from ground_station.scene import load_scene
from protocol.config import MissionSettings
from protocol.messages import UavState
from uav_agent.executor import MissionExecutor, ExecutorSettings, Observation

from conftest import DATA


def _executor() -> MissionExecutor:
    plan = make_plan(load_scene(DATA / "one_building.yaml"))
    settings = ExecutorSettings(horizon=10, period_s=0.05, cruise_speed_m_s=4.5, mission=MissionSettings())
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


def _holding_leader_with_follower_ages(ages_s) -> list:
    """The leader on its first pose, its follower holding too but heard with the given
    ages (one per control step): the capture orders it gives."""
    plan = make_plan(load_scene(DATA / "one_building.yaml"))
    settings = ExecutorSettings(horizon=10, period_s=0.05, cruise_speed_m_s=4.5, mission=MissionSettings(),
                                transitions="paper")
    ex = MissionExecutor("leader", plan, "m1", settings)
    ex.phase, ex.ready_since = "transit", 0.0
    (north, east), yaw = ex.pose(0)
    orders = []
    for k, age in enumerate(ages_s):
        t = 10.0 + 0.05 * k
        fol = UavState(uav_id=2, t_s=t - age, north_m=0.0, east_m=0.0, down_m=-50.0, vn_m_s=0.0, ve_m_s=0.0,
                       vd_m_s=0.0, yaw_deg=0.0, step=0, phase="holding", pose_error_m=0.0, localization="gnss")
        ob = Observation(t, np.array([north, 0, 0, east, 0, 0]), -plan.flight_altitude_m, yaw, True, True, True,
                         follower_state=fol)
        d = ex.decide(ob)
        orders += [d.capture_order] if d.capture_order else []
    return orders


def test_a_slow_link_stalling_now_and_then_does_not_restart_the_hold():
    stalling = [0.8 if k % 20 < 3 else 0.3 for k in range(80)]     # 0.3 s late, 0.8 s for 0.15 s each second
    orders = _holding_leader_with_follower_ages(stalling)
    assert len(orders) == 1 and orders[0].capture_t_s < 10.0 + 4.0, "a capture agreed within the 4 s"
    assert not _holding_leader_with_follower_ages([2.0] * 80), "a follower unheard for 2 s is not holding"
