"""Unit tests of the mission executor's phases (no processes)."""
import numpy as np

from ground_station.plan import make_plan
from ground_station.scene import load_scene
from protocol.config import MissionSettings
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
