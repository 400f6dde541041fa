"""simulator/parameters.py and the autopilot's parameter protocol, in process."""
import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from protocol import px4
from simulator.autopilot import Autopilot, AutopilotSettings, VehicleView
from simulator.parameters import (BY_NAME, INT32, REAL32, SPECS, ParamError, Parameters, from_wire,
                                  parse_assignments, wire_value)

pytestmark = pytest.mark.unit


class Link:
    """Captures what the autopilot sends on one link."""
    name = "gcs"

    def __init__(self):
        self.mav = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        self.sent = []

    def send(self, msg):
        self.sent.append(msg)


def _from_gcs(msg):
    msg.pack(mav.MAVLink(None, srcSystem=255, srcComponent=190))
    return msg


def _view(t=1.0, pos=(0.0, 0.0, 0.0), vel=(0.0, 0.0, 0.0), on_ground=True):
    return VehicleView(t, np.array(pos, float), np.array(vel, float), np.zeros(3), np.zeros(3), on_ground)


def _values(link):
    return {m.param_id: m for m in link.sent if m.get_type() == "PARAM_VALUE"}


def test_names_fit_mavlink_and_defaults_are_in_range():
    assert all(len(s.name) <= 16 and s.lo <= s.default <= s.hi for s in SPECS)
    assert {"COM_OF_LOSS_T", "MIS_TAKEOFF_ALT", "MPC_XY_VEL_MAX", "GF_MAX_HOR_DIST", "GF_ACTION",
            "MAV_SYS_ID", "COM_OBL_RC_ACT"} <= set(BY_NAME)


@pytest.mark.parametrize("name, value, needle", [
    ("COM_OF_LOSS_T", -1.0, "outside [0, 60] s"),
    ("GF_ACTION", 4, "is not one of 0, 1, 2, 3, 5"),
    ("MAV_SYS_ID", 2.5, "is not one of whole numbers"),
    ("NO_SUCH_PARAM", 1.0, "unknown parameter NO_SUCH_PARAM"),
    ("MPC_XY_VEL_MAX", float("nan"), "outside"),
])
def test_bad_values_are_refused_and_nothing_changes(name, value, needle):
    p = Parameters()
    with pytest.raises(ParamError, match=needle.replace("[", r"\[")):
        p.set(name, value)
    assert p["COM_OF_LOSS_T"] == 1.0 and p["GF_ACTION"] == 2


def test_int32_travels_bytewise_as_px4_sends_it():
    spec = BY_NAME["GF_ACTION"]
    assert spec.kind == INT32 and from_wire(INT32, wire_value(spec, 3)) == 3
    assert wire_value(BY_NAME["COM_OF_LOSS_T"], 2.5) == 2.5 and from_wire(REAL32, 2.5) == 2.5


def test_assignments_from_the_command_line():
    assert parse_assignments(["COM_OF_LOSS_T=2", "GF_ACTION=3"]) == {"COM_OF_LOSS_T": 2.0, "GF_ACTION": 3.0}
    with pytest.raises(ParamError, match="expected NAME=VALUE"):
        parse_assignments(["COM_OF_LOSS=2"])
    with pytest.raises(ParamError, match="is not a number"):
        parse_assignments(["COM_OF_LOSS_T=soon"])


def test_list_read_and_set_as_a_ground_station_asks():
    ap, link = Autopilot(3, [], AutopilotSettings()), Link()
    ap.handle(_from_gcs(link.mav.param_request_list_encode(3, 1)), link, _view())
    values = [m for m in link.sent if m.get_type() == "PARAM_VALUE"]
    assert [m.param_index for m in values] == list(range(len(SPECS))) and {m.param_count for m in values} == {len(SPECS)}
    assert from_wire(INT32, _values(link)["MAV_SYS_ID"].param_value) == 3
    link.sent.clear()
    ap.handle(_from_gcs(link.mav.param_request_read_encode(3, 1, b"COM_OF_LOSS_T", -1)), link, _view())
    ap.handle(_from_gcs(link.mav.param_request_read_encode(3, 1, b"", 2)), link, _view())
    assert [m.param_id for m in link.sent] == ["COM_OF_LOSS_T", SPECS[2].name]
    link.sent.clear()
    ap.handle(_from_gcs(link.mav.param_set_encode(3, 1, b"COM_OF_LOSS_T", 0.3, REAL32)), link, _view())
    assert _values(link)["COM_OF_LOSS_T"].param_value == pytest.approx(0.3) and ap.params["COM_OF_LOSS_T"] == \
        pytest.approx(0.3)


def test_refusals_as_px4_refuses():
    ap, link = Autopilot(1, [], AutopilotSettings()), Link()
    ap.handle(_from_gcs(link.mav.param_set_encode(1, 1, b"NOT_A_PARAM", 1.0, REAL32)), link, _view())
    assert not _values(link), "an unknown name gets no PARAM_VALUE"
    ap.handle(_from_gcs(link.mav.param_set_encode(1, 1, b"COM_OF_LOSS_T", 99.0, REAL32)), link, _view())
    assert _values(link)["COM_OF_LOSS_T"].param_value == 1.0, "out of range: the value held is echoed"
    link.sent.clear()
    ap.handle(_from_gcs(link.mav.param_set_encode(1, 1, b"GF_ACTION", 3.0, REAL32)), link, _view())
    assert not _values(link) and ap.params["GF_ACTION"] == 2, "the wrong type is refused"
    texts = [m.text for m in link.sent if m.get_type() == "STATUSTEXT"]
    assert any("invalid param type" in t for t in texts)
    assert ap.rejected["parameter request: unknown param"] == 1


def test_a_shorter_offboard_loss_timeout_fails_safe_sooner():
    def failsafe_after(timeout_s):
        ap = Autopilot(1, [], AutopilotSettings(params=(("COM_OF_LOSS_T", timeout_s),)))
        ap.armed, ap.mode = True, px4.OFFBOARD
        ap._on_setpoint(mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, px4.VELOCITY_YAW, 0, 0, -30,
                                                                         1, 0, 0, 0, 0, 0, 0, 0),
                        _view(10.0, (0, 0, -30), on_ground=False))
        t = 10.0
        while ap.mode == px4.OFFBOARD:
            t += 0.01
            ap.control(_view(t, (0, 0, -30), on_ground=False), 0.01)
        return t - 10.0
    assert failsafe_after(0.3) == pytest.approx(0.3, abs=0.02) and failsafe_after(2.0) == pytest.approx(2.0, abs=0.02)


@pytest.mark.parametrize("action, mode", [(2, px4.HOLD), (3, px4.RTL), (5, px4.LAND)])
def test_the_geofence_acts_once_beyond_its_distance(action, mode):
    ap = Autopilot(1, [], AutopilotSettings(params=(("GF_MAX_HOR_DIST", 50.0), ("GF_ACTION", action))))
    ap.handle(_from_gcs(Link().mav.command_long_encode(1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0,
                                                       0, 0)), Link(), _view())
    ap.mode = px4.POSCTL
    ap.control(_view(2.0, (40.0, 0.0, -30.0), on_ground=False), 0.01)
    assert ap.mode == px4.POSCTL and not ap.fence_breached, "inside the fence"
    ap.control(_view(3.0, (60.0, 0.0, -30.0), on_ground=False), 0.01)
    assert ap.mode == mode and ap.fence_breached
    ap.mode = px4.POSCTL
    ap.control(_view(3.1, (61.0, 0.0, -30.0), on_ground=False), 0.01)
    assert ap.mode == px4.POSCTL, "once per breach"


def test_velocity_commands_stay_within_the_speed_parameters():
    ap = Autopilot(1, [], AutopilotSettings(params=(("MPC_XY_VEL_MAX", 2.0),)))
    vel, _ = ap._limited(np.array([3.0, 4.0, -5.0]), 0.0)
    assert np.hypot(*vel[:2]) == pytest.approx(2.0) and vel[2] == -3.0
