"""A stock MAVLink client flies mc-sim with nothing project-specific: MAVSDK's
native Python binding (the wheel carries its library) over UDP on loopback."""
import subprocess
import time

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

    from ground_station.launcher import free_port_offset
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
    offboard.start()
    start = telemetry.position_velocity_ned().position.north_m
    offboard.set_velocity_ned(VelocityNedYaw(2.0, 0.0, 0.0, 0.0))
    time.sleep(3.0)
    pv = telemetry.position_velocity_ned()
    assert pv.position.north_m - start > 3.0 and abs(pv.velocity.north_m_s - 2.0) < 0.3
    assert telemetry.armed()
    offboard.stop()
    action.land()


@pytest.mark.timeout(60)
def test_mavproxy_connects_on_the_ground_station_link_and_shows_the_mode(popen, tmp_path):
    mavproxy = exe("mavproxy.py")
    import os
    if not os.path.exists(mavproxy):
        pytest.skip("MAVProxy is not installed")
    from ground_station.launcher import free_port_offset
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
