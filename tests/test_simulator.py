"""The simulator: physics sanity, the MAVLink autopilot over real UDP, lockstep."""
import math
import socket
import time

import numpy as np
import pytest
from conftest import exe

from protocol import px4
from uav_agent.autopilot_client import AutopilotClient, mav

pytestmark = pytest.mark.process


def _port_offset():
    from ground_station.operations.launcher import free_port_offset
    return free_port_offset(2)


@pytest.fixture
def sim(popen, tmp_path):
    def start(*extra):
        off = _port_offset()
        p = popen([exe("mc-sim"), "--vehicles", "2", "--port-offset", str(off), "--no-gcs-link", "--connect",
                   "tcp/127.0.0.1:9", "--noise", "off", "--out", str(tmp_path / f"sim{off}"), *extra])
        client = AutopilotClient(f"udpin:127.0.0.1:{px4.offboard_port(0, off)}", 1)
        client.wait_heartbeat(20.0)
        return p, client, off, tmp_path / f"sim{off}"
    return start


@pytest.mark.timeout(60)
def test_every_command_is_acknowledged_and_offboard_needs_a_stream(sim):
    _, c, _, _ = sim("--speed", "3")
    assert c.mode == px4.HOLD and not c.armed
    assert c.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 32, 20000) == mav.MAV_RESULT_ACCEPTED
    assert c.command(mav.MAV_CMD_REQUEST_MESSAGE, 148) == mav.MAV_RESULT_ACCEPTED
    assert c.command(mav.MAV_CMD_REQUEST_MESSAGE, 242) == mav.MAV_RESULT_ACCEPTED
    assert c.command(31337) == mav.MAV_RESULT_UNSUPPORTED
    assert c.command(mav.MAV_CMD_DO_SET_MODE, 1, 6, 0) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert c.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert c.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, math.nan, math.nan, math.nan, 488.0 + 8.0) == 0
    deadline = time.monotonic() + 20
    while c.position is None or c.position.down_m > -7.5:
        c.poll(0.05)
        assert time.monotonic() < deadline, "takeoff reaches its altitude"
    t_end = time.monotonic() + 1.5
    while time.monotonic() < t_end:
        if c.poll(0.05) is not None and c.position:
            c.send_velocity(c.position.t_s, 0, 0, 0, 0)
    assert c.command(mav.MAV_CMD_DO_SET_MODE, 1, 6, 0) == mav.MAV_RESULT_ACCEPTED
    t_end = time.monotonic() + 2.0
    while time.monotonic() < t_end:
        if c.poll(0.05) is not None and c.position:
            c.send_velocity(c.position.t_s, 2.0, 0, 0, 0)
    assert c.mode == px4.OFFBOARD and c.position.vn_m_s > 1.0
    assert c.command(mav.MAV_CMD_IMAGE_START_CAPTURE, 0, 0, 1, 3) == mav.MAV_RESULT_ACCEPTED
    t_end = time.monotonic() + 2.0                     # no setpoints: failsafe to Hold after 1 s (sim time)
    while time.monotonic() < t_end and c.mode == px4.OFFBOARD:
        c.poll(0.05)
    assert c.mode == px4.HOLD
    assert any("offboard" in t.lower() for t in c.statustext)
    assert c.captured and c.captured[0].image_index == 1


@pytest.mark.timeout(60)
def test_bad_packets_and_unsafe_setpoints_are_rejected(sim):
    proc, c, off, out = sim("--speed", "3")
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    target = ("127.0.0.1", px4.autopilot_port(0, off))
    rng = np.random.default_rng(0)
    for _ in range(200):
        raw.sendto(rng.bytes(int(rng.integers(1, 300))), target)
    good = c.conn.mav.set_position_target_local_ned_encode(0, 1, 1, 1, px4.VELOCITY_YAW, 0, 0, 0, 1, 0, 0, 0, 0,
                                                             0, 0, 0).pack(c.conn.mav)
    corrupted = bytearray(good)
    corrupted[-1] ^= 0xFF
    raw.sendto(bytes(corrupted), target)
    for vx in (math.nan, math.inf, 500.0):
        c.conn.mav.set_position_target_local_ned_send(0, 1, 1, 1, px4.VELOCITY_YAW, 0, 0, 0, vx, 0, 0, 0, 0, 0, 0, 0)
    c.conn.mav.set_position_target_local_ned_send(0, 9, 1, 1, px4.VELOCITY_YAW, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0)
    t_end = time.monotonic() + 1.5
    while time.monotonic() < t_end:
        c.poll(0.05)
    assert c.link_ok and proc.poll() is None, "the simulator survives and keeps talking"
    assert abs(c.position.vn_m_s) < 0.01 and abs(c.position.north_m) < 0.01
    proc.terminate()
    proc.wait(5)
    import json
    stats = json.loads((out / "sim.json").read_text())
    assert stats["bad_packets"]["1"] >= 1
    rejected = stats["rejected"]["1"]
    assert rejected.get("setpoint with NaN or infinity", 0) == 2
    assert rejected.get("setpoint with an absurd velocity", 0) == 1
    assert rejected.get("setpoint for another system", 0) == 1


def _lockstep_flight(popen, folder) -> bytes:
    off = _port_offset()
    p = popen([exe("mc-sim"), "--vehicles", "1", "--lockstep", "--port-offset", str(off), "--no-gcs-link",
               "--connect", "tcp/127.0.0.1:9", "--seed", "5", "--sim-duration", "25", "--out", str(folder)])
    c = AutopilotClient(f"udpin:127.0.0.1:{px4.offboard_port(0, off)}", 1)
    c.wait_heartbeat(20.0)
    done = set()
    while p.poll() is None:
        msg = c.poll(0.2)
        if msg is None or msg.get_type() != "LOCAL_POSITION_NED":
            continue
        t = c.position.t_s
        for at, name, action in ((3.0, "arm", lambda: c.arm()), (3.5, "takeoff", lambda: c.takeoff(498.0)),
                                 (12.0, "offboard", lambda: c.set_mode(px4.OFFBOARD))):
            if t >= at and name not in done:
                action()
                done.add(name)
        v = (2.0, -1.0) if t >= 13.0 else (0.0, 0.0)
        c.send_velocity(t, v[0], v[1], 0.0, 0.5 if t >= 13.0 else 0.0)
    c.close()
    return (folder / "truth.csv").read_bytes()


@pytest.mark.timeout(120)
def test_lockstep_runs_are_reproducible(popen, tmp_path):
    a = _lockstep_flight(popen, tmp_path / "a")
    b = _lockstep_flight(popen, tmp_path / "b")
    assert a == b
    rows = a.decode().splitlines()
    last = rows[-1].split(",")
    assert float(last[0]) > 24.0 and float(last[2]) > 10.0, "the vehicle flew north in offboard"
