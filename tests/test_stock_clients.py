"""A stock MAVLink client flies mc-sim with nothing project-specific: MAVSDK's
native Python binding (the wheel carries its library) over UDP on loopback."""
import shutil
import subprocess
import time
from pathlib import Path

import pytest
from conftest import exe

pytestmark = pytest.mark.process

mavsdk = pytest.importorskip("mavsdk")


@pytest.mark.timeout(90)
def test_mavsdk_connects_arms_takes_off_and_flies_offboard_velocity(popen):
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.offboard import Offboard, VelocityNedYaw
    from mavsdk.plugins.telemetry import Telemetry

    from ground_station.operations.launcher import free_port_offset
    off = free_port_offset(1)
    popen([exe("mc-sim"), "--vehicles", "1", "--port-offset", str(off), "--connect", "tcp/127.0.0.1:9",
           "--duration", "80"], stdout=subprocess.DEVNULL)
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    m.add_any_connection(f"udpin://127.0.0.1:{14540 + off}")
    system = m.first_autopilot(15.0)
    assert system is not None, "MAVSDK discovers the autopilot"
    action, telemetry, offboard = Action(system), Telemetry(system), Offboard(system)
    action.arm()
    action.takeoff()
    deadline = time.monotonic() + 20
    while telemetry.position_velocity_ned().position.down_m > -2.0:
        assert time.monotonic() < deadline, "takeoff climbs"
        time.sleep(0.2)
    offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    time.sleep(1.5)                                     # setpoints stream > 1 s before OFFBOARD
    _start_offboard(offboard)
    start = telemetry.position_velocity_ned().position.north_m
    offboard.set_velocity_ned(VelocityNedYaw(2.0, 0.0, 0.0, 0.0))
    time.sleep(3.0)
    pv = telemetry.position_velocity_ned()
    assert pv.position.north_m - start > 3.0 and abs(pv.velocity.north_m_s - 2.0) < 0.3
    assert telemetry.armed()
    offboard.stop()
    action.land()


def _start_offboard(offboard, timeout_s=10.0):
    """OFFBOARD is TEMPORARILY_REJECTED until the setpoints have streamed 1 s without a 0.5 s gap (as PX4 does);
    on a loaded machine the client's stream can stall, so it asks again as a ground station would."""
    from mavsdk.plugins.offboard import OffboardError
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return offboard.start()
        except OffboardError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.5)


@pytest.mark.timeout(60)
def test_mavproxy_connects_on_the_ground_station_link_and_shows_the_mode(popen, tmp_path):
    mavproxy = exe("mavproxy.py")
    import os
    if not os.path.exists(mavproxy):
        pytest.skip("MAVProxy is not installed")
    from ground_station.operations.launcher import free_port_offset
    off = free_port_offset(1)
    popen([exe("mc-sim"), "--vehicles", "1", "--port-offset", str(off), "--connect", "tcp/127.0.0.1:9",
           "--duration", "40"], stdout=subprocess.DEVNULL)
    p = popen([mavproxy, f"--master=udpin:127.0.0.1:{14550 + off}", "--non-interactive"], cwd=tmp_path)
    seen = b""
    deadline = time.monotonic() + 30
    while b"Mode LOITER" not in seen and time.monotonic() < deadline:
        line = p.stdout.readline()
        if not line:
            break
        seen += line
    assert b"Detected vehicle 1:1" in seen and b"Mode LOITER" in seen, seen.decode(errors="replace")


def _sim_for_a_ground_station(popen, duration_s=60):
    from ground_station.operations.launcher import free_port_offset
    off = free_port_offset(1)
    popen([exe("mc-sim"), "--vehicles", "1", "--port-offset", str(off), "--connect", "tcp/127.0.0.1:9",
           "--param", "GF_ACTION=3", "--duration", str(duration_s)], stdout=subprocess.DEVNULL)
    return off


@pytest.mark.timeout(60)
def test_pymavlink_lists_reads_and_sets_parameters_and_exchanges_a_mission(popen):
    from pymavlink import mavutil
    from pymavlink.dialects.v20 import common as mav

    from simulator.parameters import INT32, REAL32, SPECS, from_wire
    off = _sim_for_a_ground_station(popen)
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{14550 + off}", source_system=255, source_component=190)
    try:
        assert gcs.wait_heartbeat(timeout=15), "the autopilot's heartbeat on the ground-station link"
        recv = lambda kind, timeout=3.0: gcs.recv_match(type=kind, blocking=True, timeout=timeout)
        gcs.mav.param_request_list_send(1, 1)
        values = {}
        while (m := recv("PARAM_VALUE", 2.0)) is not None and len(values) < len(SPECS):
            values[m.param_index] = m
        assert sorted(values) == list(range(len(SPECS))) and {m.param_count for m in values.values()} == {len(SPECS)}
        by_name = {m.param_id: m for m in values.values()}
        assert from_wire(INT32, by_name["GF_ACTION"].param_value) == 3, "mc-sim --param sets the value at boot"
        gcs.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
        assert recv("PARAM_VALUE").param_value == pytest.approx(2.5)
        gcs.mav.param_set_send(1, 1, b"COM_OF_LOSS_T", 2.0, REAL32)
        echo = recv("PARAM_VALUE")
        assert echo.param_id == "COM_OF_LOSS_T" and echo.param_value == pytest.approx(2.0)

        gcs.mav.mission_request_list_send(1, 1)
        assert recv("MISSION_COUNT").count == 0
        waypoints = [(473977420 + 1000 * k, 85455940, 20.0 + k) for k in range(3)]
        gcs.mav.mission_count_send(1, 1, len(waypoints))
        for _ in waypoints:
            req = recv("MISSION_REQUEST_INT")
            lat, lon, alt = waypoints[req.seq]
            gcs.mav.mission_item_int_send(1, 1, req.seq, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                          mav.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0, lat, lon, alt)
        assert recv("MISSION_ACK").type == mav.MAV_MISSION_ACCEPTED
        gcs.mav.mission_request_list_send(1, 1)
        assert recv("MISSION_COUNT").count == 3
        gcs.mav.mission_request_int_send(1, 1, 2)
        item = recv("MISSION_ITEM_INT")
        assert (item.seq, item.x, item.z) == (2, waypoints[2][0], 22.0)
        gcs.mav.mission_count_send(1, 1, 1)
        recv("MISSION_REQUEST_INT")
        gcs.mav.mission_item_int_send(1, 1, 0, mav.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, 31000, 0, 1, 0, 0, 0, 0,
                                      0, 0, 10.0)
        assert recv("MISSION_ACK").type == mav.MAV_MISSION_UNSUPPORTED, "an unknown command is refused"
        gcs.mav.mission_clear_all_send(1, 1)
        assert recv("MISSION_ACK").type == mav.MAV_MISSION_ACCEPTED
        gcs.mav.mission_request_list_send(1, 1)
        assert recv("MISSION_COUNT").count == 0
    finally:
        gcs.close()


@pytest.mark.timeout(60)
def test_mavproxy_shows_and_sets_the_offboard_loss_timeout(popen, tmp_path):
    from simulator.parameters import SPECS
    mavproxy = shutil.which("mavproxy.py", path=str(Path(exe("mavproxy.py")).parent)) or pytest.skip("no MAVProxy")
    off = _sim_for_a_ground_station(popen)
    p = popen([mavproxy, f"--master=udpin:127.0.0.1:{14550 + off}"], cwd=tmp_path, stdin=subprocess.PIPE)
    received = f"Received {len(SPECS)} parameters".encode()
    seen = _read_until(p, received, 30)
    assert b"Detected vehicle 1:1" in seen and received in seen, seen.decode(errors="replace")
    p.stdin.write(b"param show COM_OF_LOSS_T\nparam set COM_OF_LOSS_T 2\n")
    p.stdin.flush()
    seen = _read_until(p, b"COM_OF_LOSS_T    1.0", 10)
    time.sleep(1.0)                                    # the PARAM_VALUE echo of the set comes back
    p.stdin.write(b"param show COM_OF_LOSS_T\nparam show GF_ACTION\n")
    p.stdin.flush()
    seen += _read_until(p, b"GF_ACTION", 10)
    text = seen.decode(errors="replace")
    assert "COM_OF_LOSS_T    1.0" in text and "COM_OF_LOSS_T    2.0" in text and "GF_ACTION        3" in text, text


def _read_until(p, needle: bytes, timeout_s: float) -> bytes:
    seen, deadline = b"", time.monotonic() + timeout_s
    while needle not in seen and time.monotonic() < deadline:
        line = p.stdout.readline()
        if not line:
            break
        seen += line
    return seen


@pytest.mark.timeout(90)
def test_mavsdk_param_plugin_gets_and_sets(popen):
    from mavsdk import ComponentType, Configuration, Mavsdk
    from mavsdk.plugins.param import Param
    off = _sim_for_a_ground_station(popen)
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    m.add_any_connection(f"udpin://127.0.0.1:{14540 + off}")
    system = m.first_autopilot(15.0)
    assert system is not None
    param = Param(system)
    assert param.get_param_float("COM_OF_LOSS_T") == pytest.approx(1.0)
    param.set_param_float("COM_OF_LOSS_T", 0.5)
    assert param.get_param_float("COM_OF_LOSS_T") == pytest.approx(0.5)
    assert param.get_param_int("GF_ACTION") == 3 and param.get_param_int("MAV_SYS_ID") == 1
