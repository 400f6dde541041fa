"""uav_agent/vehicle_frame.py: a vehicle's own frame and clock into the mission's."""
import math

import numpy as np
import pytest

from protocol import px4
from protocol.geodesy import PX4_SITL_HOME, LocalFrame, origin_at
from uav_agent.autopilot_client import Telemetry
from uav_agent.vehicle_frame import VehicleClock, VehicleFrame

pytestmark = pytest.mark.unit


def test_boot_time_maps_to_the_common_clock():
    booted_before_s = 7.0                          # booted 7 s before the common clock's t = 0
    clock = VehicleClock.from_system_time(int((px4.COMMON_EPOCH_UNIX_S + 12.34) * 1e6),
                                          int((12.34 + booted_before_s) * 1000))
    assert clock.common_s(19.34) == 12.34 and clock.boot_s(12.34) == pytest.approx(19.34)


def test_telemetry_and_setpoints_cross_between_the_frames():
    ekf = origin_at(PX4_SITL_HOME, 150.0, -80.0, -2.5)        # booted 150 m north, 80 m west, on a 2.5 m pad
    frame = VehicleFrame.of(ekf, (0.0, 0.0, 0.0), PX4_SITL_HOME)
    clock = VehicleClock(-7.0)
    raw = Telemetry(20.0, 10.0, 5.0, -47.5, 1.0, 0.0, 0.0)
    tel = frame.telemetry(raw, clock)
    assert tel.t_s == 13.0
    assert np.allclose([tel.north_m, tel.east_m, tel.down_m], [160.0, -75.0, -50.0], atol=0.01)
    assert np.allclose(frame.home_ned_m, [150.0, -80.0, -2.5], atol=1e-6)
    vn, ve, vd, yaw = frame.setpoint_to_local(2.0, 0.0, 0.0, 0.5)
    back = frame.local.vector_to_mission((vn, ve, vd))
    assert np.allclose(back, [2.0, 0.0, 0.0], atol=1e-12) and abs(frame.heading_to_mission(yaw) - 0.5) < 1e-12
    assert frame.takeoff_amsl_m(50.0) == pytest.approx(PX4_SITL_HOME.alt_amsl_m + 50.0)


def test_far_apart_frames_differ_by_the_meridians_convergence():
    far = origin_at(PX4_SITL_HOME, 0.0, 5000.0)
    f = LocalFrame.of(far, PX4_SITL_HOME)
    expected = 5000.0 / 6.378e6 * math.tan(math.radians(PX4_SITL_HOME.lat_deg))    # about 0.05 deg
    assert f.yaw_offset_rad == pytest.approx(-expected, rel=0.05), "east of the origin, its north leans west"


def test_a_takeoff_from_a_low_home_still_clears_it():
    ekf = origin_at(PX4_SITL_HOME, 0.0, 0.0, -60.0)           # a home 60 m above the mission's ground
    frame = VehicleFrame.of(ekf, (0.0, 0.0, 0.0), PX4_SITL_HOME)
    assert frame.takeoff_amsl_m(50.0) == pytest.approx(ekf.alt_amsl_m + 2.0)
