"""simulator/quadrotor.py: the nonlinear quadrotor and its inner loops, physics sanity."""
import math

import numpy as np
import pytest

from simulator.quadrotor import QuadParams, Quadrotors, QuadState, euler_from_quat

pytestmark = pytest.mark.unit


def hovering(n=1, alt=20.0):
    q = Quadrotors(QuadParams(), QuadState.at_rest(np.zeros((n, 2))))
    s = q.state
    s.pos[:, 2] = -alt
    s.on_ground[:] = False
    s.motor[:] = math.sqrt(1.5 * 9.81 / 4 / 1e-5)
    return q


def fly(q, seconds, vel, yaw=0.0):
    n = len(q.state.pos)
    for _ in range(int(seconds / 0.05)):
        q.step(0.002, np.tile(vel, (n, 1)), np.full(n, yaw), np.ones(n, bool), 25)


def test_hover_holds_altitude():
    q = hovering()
    fly(q, 20.0, [0.0, 0.0, 0.0])
    assert abs(q.state.pos[0, 2] + 20.0) < 0.5 and np.linalg.norm(q.state.vel[0]) < 0.05


def test_velocity_step_settles_within_limits():
    q = hovering()
    speeds, accels, prev = [], [], 0.0
    for _ in range(200):
        fly(q, 0.05, [8.0, 0.0, 0.0])               # asks for more than the 5 m/s limit
        v = q.state.vel[0, 0]
        speeds.append(v)
        accels.append((v - prev) / 0.05)
        prev = v
    assert 4.3 < speeds[-1] <= 5.05
    assert max(accels) < 1.5 * 1.15


@pytest.mark.parametrize("command", [[5.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 5.0, 0.0]],
                         ids=["into-the-wind", "holding", "across"])
def test_the_velocity_loop_holds_its_command_in_8_m_s_of_wind(command):
    """The autopilot's wind estimate fed forward (what the wind adds to the drag): the wind
    does not take the vehicle's speed, into it, across it or holding."""
    q = hovering()
    q.wind_m_s[:] = [-8.0, 0.0, 0.0]                   # from the north
    fly(q, 30.0, command)
    assert np.linalg.norm(q.state.vel[0] - command) < 0.05


def test_no_nan_under_saturation_and_yaw_turns():
    q = hovering(2)
    fly(q, 5.0, [30.0, -30.0, -10.0], yaw=3.0)
    assert np.isfinite(q.state.pos).all() and np.isfinite(q.state.quat).all()
    assert abs(euler_from_quat(q.state.quat)[0, 2] - 3.0) < 0.05


def test_free_fall_is_energy_sane():
    q = hovering(alt=50.0)
    for _ in range(40):
        q.step(0.002, np.zeros((1, 3)), np.zeros(1), np.zeros(1, bool), 25)   # disarmed: motors off
    v, fall = q.state.vel[0, 2], q.state.pos[0, 2] + 50.0
    assert 0 < v < 9.81 * 2.0 and 0.8 * 0.5 * 9.81 * 4.0 < fall < 0.5 * 9.81 * 4.0   # drag only slows it
    assert 0.5 * v * v <= 9.81 * fall                   # no energy from nowhere
