"""simulator/battery.py and the autopilot's battery: drain, telemetry and PX4's failsafes, in process."""
import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav
from test_parameters import Link, _from_gcs

from protocol import px4
from simulator.autopilot import Autopilot, AutopilotSettings, Setpoint, VehicleView
from protocol import power_model
from simulator.battery import Batteries, BatterySpec, hover_power_w
from simulator.battery import power_model as simulated_power_model
from simulator.quadrotor import QuadParams, QuadState, Quadrotors

pytestmark = pytest.mark.unit


def _fly(velocity_sp, seconds: float, endurance_s: float = 600.0, wind=(0.0, 0.0, 0.0), velocity=None) -> float:
    """One vehicle in the air at a velocity command for ``seconds``: the charge used
    (``velocity``: a list that gets the velocity it reached)."""
    quads = Quadrotors(QuadParams(), QuadState.at_rest(np.zeros((1, 2))))
    quads.state.pos[0, 2] = -30.0
    quads.state.motor[:] = np.sqrt(QuadParams().mass_kg * 9.81 / 4 / QuadParams().thrust_coeff_n_s2)
    quads.wind_m_s[:] = wind
    packs = Batteries(BatterySpec(endurance_s=endurance_s), QuadParams(), 1)
    armed = np.array([True])
    for _ in range(int(seconds / 0.01)):
        quads.step(0.002, np.array([velocity_sp], float), np.zeros(1), armed, 5)
        packs.step(0.01, quads.state, quads.wind_m_s, armed)
    if velocity is not None:
        velocity.append(quads.state.vel[0].copy())
    return 1.0 - float(packs.charge[0])


def test_a_hover_drains_the_pack_in_the_scenes_endurance_and_climbs_and_wind_cost_more():
    hover = _fly((0, 0, 0), 30.0)
    assert hover == pytest.approx(30.0 / 600.0, rel=0.05), "the endurance is a hover's"
    assert _fly((0, 0, -2.0), 10.0) > 1.15 * _fly((0, 0, 0), 10.0), "climbing lifts the vehicle's weight"
    assert _fly((0, 0, 0), 30.0, wind=(8.0, 0, 0)) > hover, "holding against wind"
    assert 150.0 < hover_power_w(QuadParams(), BatterySpec()) < 300.0, "a 1.5 kg quadrotor's hover"


@pytest.mark.parametrize("velocity, wind", [
    ((0, 0, 0), (0, 0, 0)),                  # hover
    ((5.0, 0, 0), (0, 0, 0)),                # cruise
    ((-5.0, 0, 0), (6.0, 0, 0)),             # cruise into 6 m/s of wind
    ((0, 4.0, 0), (-8.0, 0, 0)),             # across 8 m/s of wind
    ((0, 0, -3.0), (0, 0, 0)),               # climb at MPC_TKO_SPEED
    ((0, 0, 1.5), (0, 4.0, 0)),              # descent in wind
])
def test_the_planners_power_model_predicts_the_simulators_drain(velocity, wind):
    model = power_model.PowerModel()
    reached = []
    used = _fly(velocity, 20.0, wind=wind, velocity=reached) - _fly(velocity, 10.0, wind=wind)   # the last 10 s
    air = reached[0] - np.asarray(wind, float)            # into a strong wind it falls short of the command
    predicted = float(model.electrical_w(air)) * 10.0 / (hover_power_w(QuadParams(), BatterySpec()) * 600.0)
    assert used == pytest.approx(predicted, rel=0.02)


def test_the_power_models_defaults_are_the_simulated_airframes():
    sim = simulated_power_model(QuadParams(), BatterySpec())
    for name, value in sim.to_doc().items():
        assert getattr(power_model.PowerModel(), name) == pytest.approx(value, rel=1e-6), name


def test_a_fit_to_a_logged_flight_recovers_the_power_it_draws():
    rng = np.random.default_rng(3)
    truth = power_model.PowerModel(mass_kg=2.1, rotor_w_per_n1p5=3.1, drag_linear_n_s_m=0.25, avionics_w=11.0)
    air = np.column_stack([rng.uniform(-9, 9, 400), rng.uniform(-9, 9, 400), rng.uniform(-3, 1.5, 400)])
    logged = truth.electrical_w(air) * (1 + 0.02 * rng.standard_normal(400))
    found = power_model.fit(air, logged, mass_kg=2.1)
    check = np.array([[0, 0, 0], [6, 0, 0], [0, 0, -2.5], [3, -7, 0.5]], float)
    assert found.electrical_w(check) == pytest.approx(truth.electrical_w(check), rel=0.02)
    with pytest.raises(ValueError, match="need"):
        power_model.fit(air[:, :2], logged, mass_kg=2.1)


def test_a_swap_is_a_full_pack_and_the_voltage_sags_under_load():
    packs = Batteries(BatterySpec(endurance_s=100.0), QuadParams(), 2, charge=0.3)
    rest = packs.voltage_v.copy()
    state = QuadState.at_rest(np.zeros((2, 2)))
    state.motor[:] = 600.0
    packs.step(1.0, state, np.zeros((2, 3)), np.array([True, False]))
    assert packs.voltage_v[0] < packs.voltage_v[1] <= rest[1] and packs.current_a[0] > 10 * packs.current_a[1]
    packs.swap(0)
    assert packs.charge[0] == 1.0 and packs.voltage_v[0] == pytest.approx(16.8)


def _airborne(charge: float, t: float = 10.0) -> VehicleView:
    return VehicleView(t, np.array([5.0, 0.0, -30.0]), np.zeros(3), np.zeros(3), np.zeros(3), False,
                       battery_charge=charge, battery_v=14.8, battery_a=14.0, battery_used_mah=2000.0)


def _armed_autopilot(**params) -> Autopilot:
    ap = Autopilot(1, [], AutopilotSettings(params=tuple(params.items())))
    ap.handle(_from_gcs(Link().mav.command_long_encode(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0,
                                                       0, 0)), Link(), VehicleView(0.0, np.zeros(3), np.zeros(3),
                                                                                   np.zeros(3), np.zeros(3), True))
    ap.mode = px4.OFFBOARD
    return ap


@pytest.mark.parametrize("action, critical, emergency", [
    (3, px4.RTL, px4.LAND),               # PX4: return at critical, land at emergency
    (2, px4.LAND, px4.LAND),
    (0, px4.OFFBOARD, px4.OFFBOARD),      # a warning only
])
def test_the_battery_failsafe_acts_as_px4s_com_low_bat_act(action, critical, emergency):
    ap = _armed_autopilot(COM_LOW_BAT_ACT=action)

    def at(charge, t):
        ap.setpoint = Setpoint(t, None, np.zeros(3), None, None)        # setpoints keep streaming
        ap.control(_airborne(charge, t), 0.01)
        return ap.mode
    assert at(0.14, 10.0) == px4.OFFBOARD, "low is a warning"
    assert at(0.06, 10.5) == critical
    assert at(0.04, 11.0) == emergency


def test_battery_status_and_sys_status_report_the_pack_as_px4_does():
    ap, link = _armed_autopilot(), Link()
    ap.control(_airborne(0.06), 0.01)
    bat = ap._message(mav.MAVLINK_MSG_ID_BATTERY_STATUS, link, _airborne(0.06))
    assert bat.battery_remaining == 6 and bat.charge_state == mav.MAV_BATTERY_CHARGE_STATE_CRITICAL
    assert bat.voltages[:4] == [3700] * 4 and bat.voltages[4] == 65535 and bat.current_battery == 1400
    sys_status = ap._message(mav.MAVLINK_MSG_ID_SYS_STATUS, link, _airborne(0.06))
    assert sys_status.voltage_battery == 14800 and sys_status.battery_remaining == 6
    assert not sys_status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_SENSOR_BATTERY, "critical: unhealthy"
    denied = ap._set_mode(px4.OFFBOARD, _airborne(0.06))
    assert denied == mav.MAV_RESULT_DENIED, "no offboard while the failsafe flies it home"


def test_arming_on_a_critical_pack_is_denied():
    ap, link = Autopilot(1, [], AutopilotSettings()), Link()
    ground = VehicleView(0.0, np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), True, battery_charge=0.05)
    ap.handle(_from_gcs(link.mav.command_long_encode(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0,
                                                     0, 0)), link, ground)
    acks = [m for m in link.sent if m.get_type() == "COMMAND_ACK"]
    assert not ap.armed and acks[-1].result == mav.MAV_RESULT_DENIED
