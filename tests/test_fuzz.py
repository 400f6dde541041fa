"""Fuzzing of every input path that takes outside data, beyond the zenoh decoders
(tests/test_protocol.py): the scene and plan loaders, the simulated autopilot's
MAVLink input and the agent's MAVLink telemetry input. Random documents, mutated valid
ones, truncated files, wrong types, huge and NaN numbers: a result that is finite
throughout or a MulticoverError with a message, never another exception."""
from __future__ import annotations

import copy
import json
import math
import socket
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from conftest import agent_side_mavlink
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from ground_station.operations.launcher import free_tcp_port
from ground_station.planning.planner import make_plan
from protocol import px4
from protocol.errors import MulticoverError
from protocol.plan import parse_plan, parse_plan_text
from protocol.scene import load_scene, parse_scene
from simulator.autopilot import Autopilot, AutopilotSettings, VehicleView
from simulator.mavlink_link import UdpLink

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parent.parent
PAPER_SCENE = yaml.safe_load((ROOT / "scenes" / "paper.yaml").read_text())
FUZZ = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])

nasty_numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True), st.integers(-2**70, 2**70),
    st.sampled_from([0, -1, 1e308, -1e308, 5e-324, 2**31, 2**63, float("nan"), float("inf")]))
leaves = st.one_of(st.none(), st.booleans(), nasty_numbers, st.text(max_size=12))
values = st.recursive(leaves, lambda inner: st.one_of(st.lists(inner, max_size=4),
                                                      st.dictionaries(st.text(max_size=8), inner, max_size=4)),
                      max_leaves=12)


@st.composite
def mutated(draw, doc):
    """``doc`` with one to three leaves replaced, keys deleted or unknown keys added."""
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 3))):
        path, node = [], doc
        while isinstance(node, (dict, list)) and node and draw(st.booleans()):
            key = draw(st.sampled_from(sorted(node) if isinstance(node, dict) else list(range(len(node)))))
            path.append((node, key))
            node = node[key]
        if not path:
            continue
        parent, key = path[-1]
        action = draw(st.sampled_from(["replace", "delete", "add"]))
        if action == "replace":
            parent[key] = draw(values)
        elif action == "delete":
            del parent[key]
        elif isinstance(parent, dict):
            parent[draw(st.text(min_size=1, max_size=8))] = draw(values)
        else:
            parent.append(draw(values))
    return doc


def _finite_everywhere(obj) -> bool:
    if isinstance(obj, float):
        return math.isfinite(obj)
    if isinstance(obj, np.ndarray):
        return bool(np.isfinite(obj).all())
    if isinstance(obj, (list, tuple)):
        return all(_finite_everywhere(v) for v in obj)
    if hasattr(obj, "__dataclass_fields__"):
        return all(_finite_everywhere(getattr(obj, f)) for f in obj.__dataclass_fields__)
    return True


def _accepts_or_names(parse, doc):
    try:
        result = parse(doc)
    except MulticoverError as exc:
        assert str(exc), "an error without a message"
        return None
    return result


# ----------------------------------------------------------------- scenes
@FUZZ
@given(doc=mutated(PAPER_SCENE))
def test_mutated_scenes_load_finite_or_are_refused_with_a_message(doc):
    scene = _accepts_or_names(parse_scene, doc)
    if scene is not None:
        assert _finite_everywhere(scene)


@FUZZ
@given(doc=values)
def test_random_documents_are_refused_as_scenes(doc):
    assert _accepts_or_names(parse_scene, doc) is None


@settings(max_examples=150, deadline=None)
@given(cut=st.floats(0.0, 1.0), garbage=st.binary(max_size=64))
def test_truncated_and_garbled_scene_files(tmp_path_factory, cut, garbage):
    text = (ROOT / "scenes" / "paper.yaml").read_bytes()
    path = tmp_path_factory.mktemp("scene") / "scene.yaml"
    path.write_bytes(text[:int(cut * len(text))] + garbage)
    scene = _accepts_or_names(load_scene, path)
    if scene is not None:
        assert _finite_everywhere(scene)


# ----------------------------------------------------------------- plans
PAPER_PLAN = json.loads(make_plan(parse_scene(PAPER_SCENE)).to_json())


@FUZZ
@given(doc=mutated(PAPER_PLAN))
def test_mutated_plans_load_finite_or_are_refused_with_a_message(doc):
    plan = _accepts_or_names(parse_plan, doc)
    if plan is not None:
        assert _finite_everywhere(plan.constellations) and _finite_everywhere(plan.start)
        assert all(_finite_everywhere(plan.offset(c)) for c in plan.order)
        assert all(0.0 <= plan.baseline_dip(c) <= 0.9 for c in plan.order)    # what the agent reads of each leg


@settings(max_examples=150, deadline=None)
@given(cut=st.floats(0.0, 1.0), garbage=st.binary(max_size=64))
def test_truncated_and_garbled_plan_text(cut, garbage):
    text = json.dumps(PAPER_PLAN).encode()
    raw = text[:int(cut * len(text))] + garbage
    _accepts_or_names(parse_plan_text, raw.decode("utf-8", errors="replace"))


# ----------------------------------------------------------------- the autopilot's MAVLink input
COMMANDS = [mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, mavlink2.MAV_CMD_DO_SET_MODE, mavlink2.MAV_CMD_NAV_TAKEOFF,
            mavlink2.MAV_CMD_NAV_LAND, mavlink2.MAV_CMD_REQUEST_MESSAGE, mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
            mavlink2.MAV_CMD_IMAGE_START_CAPTURE, 0, 65535]
f32 = st.one_of(st.floats(width=32, allow_nan=True, allow_infinity=True),
                st.sampled_from([0.0, 1.0, -1.0, 21196.0, 1e30, -1e30]))
u8, u16, u32 = st.integers(0, 255), st.integers(0, 65535), st.integers(0, 2**32 - 1)
sysid = st.sampled_from([0, 1, 2, 255])
command_long = st.builds(lambda t, c, cmd, conf, p: mavlink2.MAVLink_command_long_message(t, c, cmd, conf, *p),
                         sysid, st.sampled_from([0, 1, 100, 200]), st.sampled_from(COMMANDS), u8,
                         st.lists(f32, min_size=7, max_size=7))
setpoint = st.builds(lambda t, frame, mask, v: mavlink2.MAVLink_set_position_target_local_ned_message(
                         1000, t, 1, frame, mask, *v),
                     sysid, st.sampled_from([1, 7, 8, 12, 0, 255]), u16, st.lists(f32, min_size=11, max_size=11))
set_mode = st.builds(lambda t, base, custom: mavlink2.MAVLink_set_mode_message(t, base, custom),
                     sysid, u8, st.one_of(u32, st.sampled_from([px4.OFFBOARD, px4.HOLD, px4.LAND, px4.TAKEOFF])))
mav_messages = st.lists(st.tuples(st.one_of(command_long, setpoint, set_mode),
                                  st.one_of(st.none(), st.tuples(st.integers(0, 300), u8))), min_size=1, max_size=8)


class _Wire:
    """Packs messages as a ground station would and sends them to a port."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.port = port
        self.mav = mavlink2.MAVLink(self, srcSystem=255, srcComponent=190)
        self.packets: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.packets.append(bytes(buf))

    def send(self, msg, flip: tuple[int, int] | None = None) -> None:
        self.mav.send(msg)
        buf = bytearray(self.packets.pop())
        if flip is not None:
            buf[flip[0] % len(buf)] ^= flip[1] or 1
        self.sock.sendto(bytes(buf), ("127.0.0.1", self.port))


@pytest.fixture(scope="module")
def autopilot_link():
    port = free_tcp_port()
    link = UdpLink("offboard", ("127.0.0.1", port), ("127.0.0.1", free_tcp_port()), 1)
    wire = _Wire(port)
    yield link, wire
    link.close()
    wire.sock.close()


def _receive(link: UdpLink, expected: int) -> list:
    out, deadline = [], time.monotonic() + 0.3
    while time.monotonic() < deadline:
        out += link.receive()
        if len(out) + link.bad_packets >= expected:
            break
        time.sleep(0.001)
    return out


@FUZZ
@given(msgs=mav_messages, airborne=st.booleans(), offboard=st.booleans())
@pytest.mark.heavy
def test_the_autopilot_survives_fuzzed_commands_and_setpoints(autopilot_link, msgs, airborne, offboard):
    """Whatever arrives (NaN and infinite parameters, unknown modes and frames, bit
    flips), the autopilot answers or rejects it and its velocity and yaw stay finite."""
    link, wire = autopilot_link
    ap = Autopilot(1, [link], AutopilotSettings())
    view = VehicleView(10.0, np.array([1.0, 2.0, -30.0 if airborne else 0.0]), np.array([1.0, 0.0, 0.0]),
                       np.zeros(3), np.zeros(3), not airborne)
    if airborne:
        ap.armed, ap.mode = True, px4.OFFBOARD if offboard else px4.HOLD
    link.bad_packets = 0
    link.mav = mavlink2.MAVLink(link, srcSystem=1, srcComponent=1)    # no partial packet left from before
    link.mav.robust_parsing = True
    for msg, flip in msgs:
        wire.send(msg, flip)
    received = _receive(link, len(msgs))
    if all(flip is None for _, flip in msgs):     # a flipped length byte may keep the parser waiting
        assert received or link.bad_packets, "the packets reached the autopilot's input"
    for m in received:
        ap.handle(m, link, view)
        vel, yaw = ap.control(view, 0.01)
        assert np.isfinite(vel).all() and math.isfinite(yaw) and np.linalg.norm(vel) < 100.0
        ap.telemetry(view)


# ----------------------------------------------------------------- the agent's telemetry input
telemetry = st.one_of(
    st.builds(lambda t, v: mavlink2.MAVLink_local_position_ned_message(t, *v), u32,
              st.lists(f32, min_size=6, max_size=6)),
    st.builds(lambda t, v: mavlink2.MAVLink_attitude_message(t, *v), u32, st.lists(f32, min_size=6, max_size=6)),
    st.builds(lambda mode, base: mavlink2.MAVLink_heartbeat_message(2, 12, base, mode, 4, 3), u32, u8),
    st.builds(lambda c, r: mavlink2.MAVLink_command_ack_message(c, r, 0, 0, 255, 0), u16, u8),
    st.builds(lambda v, land: mavlink2.MAVLink_extended_sys_state_message(v, land), u8, u8))


@pytest.fixture(scope="module")
def agent_client():
    with agent_side_mavlink() as (client, autopilot, _):
        yield client, autopilot


@FUZZ
@given(msgs=st.lists(telemetry, min_size=1, max_size=8))
def test_the_agent_keeps_only_finite_plausible_telemetry(agent_client, msgs):
    client, autopilot = agent_client
    for m in msgs:
        autopilot.send(m)
    autopilot.statustext_send(6, b"end of batch")
    deadline, heard = time.monotonic() + 2.0, False
    while not heard and time.monotonic() < deadline:
        msg = client.poll(0.05)
        heard = msg is not None and msg.get_type() == "STATUSTEXT" and msg.text == "end of batch"
    assert heard, "the batch went through the agent's input"
    if client.position is not None:
        p = client.position
        assert all(math.isfinite(v) for v in (p.t_s, p.north_m, p.east_m, p.down_m, p.vn_m_s, p.ve_m_s, p.vd_m_s))
    assert all(math.isfinite(a) for a in client.attitude_rad)
