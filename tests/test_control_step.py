"""uav_agent/control_step.py: estimate, decide, solve and the setpoint, without bus or MAVLink."""
import math
from dataclasses import replace

import numpy as np
import pytest

from ground_station.planning.planner import make_plan
from protocol.config import ControlSettings, Settings
from protocol.messages import Localization, UavState
from protocol.model import load_model
from protocol.scene import load_scene
from uav_agent.autopilot_client import Telemetry
from uav_agent.control_step import ControlStep, PeerInputs, VehicleFlags
from uav_agent.executor import ARM, ExecutorSettings, MissionExecutor
from uav_agent.position_source import Measurement

from conftest import DATA

pytestmark = pytest.mark.unit
PLAN = make_plan(load_scene(DATA / "one_building.yaml"), transitions="paper")
FLYING = VehicleFlags(armed=True, offboard=True, in_air=True)


def _tel(t, north=0.0, east=0.0, down=-30.0):
    return Telemetry(t, north, east, down, 0.0, 0.0, 0.0)


def _meas(tel):
    return Measurement(np.array([tel.north_m, tel.east_m]), None, Localization.GNSS)


def _leader():
    ex = MissionExecutor("leader", PLAN, "m", ExecutorSettings.of(Settings(), PLAN))
    ex.phase, ex.ready_since = "transit", 0.0
    return ex


def test_without_a_mission_it_only_estimates():
    step = ControlStep(load_model(), ControlSettings())
    r = step.step(_tel(1.0, 3.0, 4.0), _meas(_tel(1.0, 3.0, 4.0)), 0.0, FLYING, PeerInputs(), None)
    assert r.decision is None and r.setpoint is None and abs(r.state[0] - 3.0) < 1.0


def test_a_start_on_the_ground_arms_first():
    ex = MissionExecutor("leader", PLAN, "m", ExecutorSettings.of(Settings(), PLAN))
    step = ControlStep(load_model(), ControlSettings())
    tel = _tel(1.0, down=0.0)
    r = step.step(tel, _meas(tel), 0.0, VehicleFlags(False, False, False), PeerInputs(commands=("start",)), ex)
    assert r.decision.actions == [ARM] and r.setpoint.vn_m_s == 0.0 and r.predicted is None


def test_the_leader_flies_toward_its_pose_within_the_limits_and_turns_at_the_rate_limit():
    c = ControlSettings()
    step, ex = ControlStep(load_model(), c), _leader()
    (north, east), yaw = ex.pose(0)
    tel = _tel(10.0)
    follower = UavState(uav_id=2, t_s=10.0, north_m=0.0, east_m=2.0, down_m=-30.0, vn_m_s=0.0, ve_m_s=0.0,
                        vd_m_s=0.0, yaw_deg=0.0, step=0, phase="transit", pose_error_m=0.0, localization="gnss")
    step.step(tel, _meas(tel), 0.0, FLYING, PeerInputs(alive=True, states={2: follower}), ex)   # the leg is planned
    tel = _tel(12.0)
    r = step.step(tel, _meas(tel), 0.0, FLYING, PeerInputs(alive=True, states={2: replace(follower, t_s=12.0)}), ex)
    sp = r.setpoint
    toward = np.array([north, east]) / math.hypot(north, east)
    assert np.dot([sp.vn_m_s, sp.ve_m_s], toward) > 0, "it moves toward its pose"
    assert math.hypot(sp.vn_m_s, sp.ve_m_s) <= c.speed_max_m_s + 1e-6
    assert abs(sp.yaw_rad) <= math.radians(c.yaw_rate_max_deg_s) * c.period_s + 1e-9, "one step of the turn"
    assert sp.vd_m_s == 0.0, "already at the flight altitude"
    assert r.predicted.shape == (c.horizon, 6) and step.solve_times.count == 2


def test_the_altitude_hold_climbs_and_sinks_within_its_limits():
    step, ex = ControlStep(load_model(), ControlSettings()), _leader()
    low = _tel(10.0, down=-5.0)
    assert step.step(low, _meas(low), 0.0, FLYING, PeerInputs(), ex).setpoint.vd_m_s == -2.0
    step, ex = ControlStep(load_model(), ControlSettings()), _leader()
    high = _tel(10.0, down=-80.0)
    assert step.step(high, _meas(high), 0.0, FLYING, PeerInputs(), ex).setpoint.vd_m_s == 1.0


def test_a_measurement_that_jumps_restarts_the_estimate_and_noise_does_not():
    step = ControlStep(load_model(), ControlSettings())
    for k in range(40):
        tel = _tel(0.05 * k, 10.0, 5.0)
        step.estimate(tel, _meas(tel))
    near = _tel(2.0, 11.0, 5.0)                          # a metre off: noise, filtered
    assert abs(step.estimate(near, _meas(near))[0] - 10.0) < 0.5
    far = _tel(2.05, 10.0, 15.0)                         # ten metres: a new source (relative localization back)
    assert abs(step.estimate(far, _meas(far))[3] - 15.0) < 1e-9


def test_a_change_of_position_source_restarts_the_estimate_on_the_new_one():
    """From GNSS to the leader's estimate plus the relative position, the 1.3 m between
    them is the GNSS bias, not motion: the follower flies on the new one at once."""
    step = ControlStep(load_model(), ControlSettings())
    for k in range(40):
        tel = _tel(0.05 * k, 10.0, 5.0)
        step.estimate(tel, _meas(tel))
    tel = _tel(2.0, 10.0, 5.0)
    relative = Measurement(np.array([11.3, 5.0]), 0.05, Localization.RELATIVE)
    assert abs(step.estimate(tel, relative)[0] - 11.3) < 1e-9
    assert abs(step.estimate(_tel(2.05, 10.0, 5.0), _meas(_tel(2.05, 10.0, 5.0)))[0] - 10.0) < 1e-9
