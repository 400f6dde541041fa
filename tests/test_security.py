"""MAVLink 2 signing between an agent and its autopilot: unsigned and wrongly signed
commands are refused, correctly signed ones accepted."""
import json
import signal
import subprocess
import threading
import time

import pytest
import yaml
from conftest import exe

from protocol.bus import Bus, ZenohOptions, zenoh_config
from protocol.errors import ConfigError
from protocol.mavlink_signing import load_signing_key, write_signing_key
from protocol.zenoh_security import read_password, write_fleet_security
from uav_agent.autopilot_client import AutopilotClient, mav


@pytest.mark.unit
def test_signing_key_files_are_checked(tmp_path):
    good = tmp_path / "k"
    key = write_signing_key(good)
    assert load_signing_key(good) == key and good.stat().st_mode & 0o077 == 0
    for text, problem in (("zz" * 32, "not hexadecimal"), ("ab" * 16, "16 bytes, expected 32")):
        (tmp_path / "bad").write_text(text)
        with pytest.raises(ConfigError, match=problem):
            load_signing_key(tmp_path / "bad")
    with pytest.raises(ConfigError, match="No such file"):
        load_signing_key(tmp_path / "missing")


@pytest.mark.unit
def test_a_long_lived_signer_stays_on_the_clock_for_a_receiver_that_starts_later():
    """pymavlink adds 10 us a message: an autopilot up for 10 min at 100 messages a second
    would sign 9 min in the past, and an agent restarted then refuses a stream over a minute old."""
    from pymavlink.dialects.v20 import common
    from protocol.mavlink_signing import enable_signing, signing_now
    key = bytes(range(32))

    class Sink:
        def write(self, data):
            self.data = bytes(data)
    sender = common.MAVLink(Sink(), srcSystem=1, srcComponent=1)
    enable_signing(sender, key)
    sender.signing.timestamp = signing_now() - 10 * 60 * 100_000           # as if up for 10 minutes
    sender.heartbeat_send(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, 0, 0, 0)
    receiver = common.MAVLink(Sink(), srcSystem=255, srcComponent=190)
    enable_signing(receiver, key)
    msg = receiver.parse_char(bytearray(sender.file.data))
    assert msg is not None and msg.get_type() == "HEARTBEAT", "a fresh receiver accepts it"


def _arm_with(url: str, key: bytes | None, hear: bool = True) -> AutopilotClient:
    """A client signing with ``key`` (None: unsigned) sends MAV_CMD_COMPONENT_ARM_DISARM;
    ``hear``: it first waits for the autopilot's (signed) heartbeat and then for the
    COMMAND_ACK, whose result is left in ``client.last``."""
    c = AutopilotClient(url, 1, signing_key=key)
    if hear:
        c.wait_heartbeat(10.0)
        c.armed_before = c.armed
        c.last = c.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout_s=2.0)
    else:
        for _ in range(5):
            c.send_command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            c.poll(0.2)
    c.close()
    return c


@pytest.mark.process
@pytest.mark.timeout(60)
def test_the_autopilot_refuses_unsigned_and_wrongly_signed_commands(tmp_path, popen):
    from ground_station.operations.launcher import free_port_offset
    key_file = tmp_path / "fleet.key"
    key = write_signing_key(key_file)
    (tmp_path / "signed.yaml").write_text(f"mavlink:\n  signing_key_file: {key_file}\n")
    off = free_port_offset(1)
    sim = popen([exe("mc-sim"), "--vehicles", "1", "--port-offset", str(off), "--no-gcs-link", "--connect",
                 "tcp/127.0.0.1:9", "--config", str(tmp_path / "signed.yaml"), "--out", str(tmp_path),
                 "--duration", "50"], stdout=subprocess.DEVNULL)
    url = f"udpin:127.0.0.1:{14540 + off}"
    unsigned = _arm_with(url, None)
    assert unsigned.last == -1 and not unsigned.armed, "an unsigned command is dropped"
    _arm_with(url, bytes(32), hear=False)            # it cannot hear the autopilot either
    signed = _arm_with(url, key)
    assert not signed.armed_before, "neither the unsigned nor the wrongly signed command armed it"
    assert signed.last == mav.MAV_RESULT_ACCEPTED, "a correctly signed command is accepted"
    sim.send_signal(signal.SIGTERM)
    sim.wait(10)
    stats = json.loads((tmp_path / "sim.json").read_text())
    assert stats["unsigned_rejected"]["1"] >= 6, "the unsigned and the wrongly signed ones, counted"



def _state(uav_id):
    from protocol.messages import UavState
    return UavState(uav_id=uav_id, t_s=1.0, north_m=0.0, east_m=0.0, down_m=-30.0, vn_m_s=0.0, ve_m_s=0.0,
                    vd_m_s=0.0, yaw_deg=0.0, step=0, phase="idle", pose_error_m=0.0, localization="gnss")


def _bus(endpoint: str, paths: dict, user: str | None) -> Bus:
    if user is None:
        return Bus(zenoh_config(ZenohOptions(connect=(endpoint,))))
    bus = yaml.safe_load(paths[user].read_text())["bus"]
    return Bus(zenoh_config(ZenohOptions(connect=(endpoint,), user=user,
                                         password=read_password(bus["password_file"]))))


@pytest.mark.process
@pytest.mark.timeout(90)
def test_the_router_keeps_out_strangers_and_holds_each_process_to_its_role(tmp_path, popen):
    """usrpwd authentication and the fleet's access control on the router: a client
    without the password hears nothing; an agent cannot speak for the other agent;
    the simulator cannot upload a plan; the ground station can."""
    import time

    from conftest import wait_for

    from ground_station.operations.launcher import free_tcp_port
    from protocol.codec import decode, encode
    from protocol.keys import Keys
    from protocol.messages import MissionCommand, UavState, UwbRange
    endpoint = f"tcp/127.0.0.1:{free_tcp_port()}"
    paths = write_fleet_security(tmp_path, "sec", [1, 2], endpoint)
    popen([exe("mc-router"), "--zenoh-config", str(paths["router"]), "--listen", endpoint], stdout=subprocess.DEVNULL)
    keys = Keys("sec")
    gs, uav1, uav2, sim = (_bus(endpoint, paths, u) for u in ("gs", "uav1", "uav2", "sim"))
    opened: list = []
    threading.Thread(target=lambda: opened.append(_bus(endpoint, paths, None)), daemon=True).start()
    try:
        time.sleep(3.0)
        assert opened == [], "a client without the password never gets a session"
        heard: list[UavState] = []
        gs.subscribe(keys.state("*"), UavState, heard.append)
        commands: list[bytes] = []
        uav1.queryable(keys.command(1), lambda p: commands.append(p) or b"ok")
        time.sleep(1.0)

        state = _state
        for bus, key, uav_id in ((uav2, keys.state(1), 1), (sim, keys.state(2), 2), (uav2, keys.state(2), 2)):
            bus.publisher(key, UavState).put(state(uav_id))
        assert wait_for(lambda: len(heard) >= 1, 5.0, 0.05)
        time.sleep(1.0)
        assert [(s.uav_id) for s in heard] == [2], "only uav2 speaking for itself is heard"
        start = encode(MissionCommand(mission_id="", command="start"))
        assert sim.request(keys.command(1), start, 1.5) == [], "the simulator may not command an agent"
        assert gs.request(keys.command(1), start, 3.0) == [b"ok"], "the ground station may"
        assert len(commands) == 1 and decode(MissionCommand, commands[0]).command == "start"
        # sensors: only the simulator speaks for them, and only their own UAV hears them
        ranges: dict[int, list] = {1: [], 2: []}
        uav1.subscribe(keys.uwb(1), UwbRange, ranges[1].append)
        uav2.subscribe(keys.uwb(1), UwbRange, ranges[2].append)
        time.sleep(1.0)
        forged = UwbRange(t_s=1.0, uav_a=1, uav_b=2, range_m=99.0)
        uav2.publisher(keys.uwb(1), UwbRange).put(forged)
        sim.publisher(keys.uwb(1), UwbRange).put(UwbRange(t_s=2.0, uav_a=1, uav_b=2, range_m=10.0))
        assert wait_for(lambda: ranges[1], 5.0, 0.05)
        time.sleep(1.0)
        assert [r.range_m for r in ranges[1]] == [10.0], "uav2's forged range for uav 1 is not delivered"
        assert 10.0 not in [r.range_m for r in ranges[2]], "uav2 does not hear uav 1's sensors (only, within its own " \
            "session, what it sent itself)"
        sim_hears: list = []
        sim.subscribe(keys.state("*"), UavState, sim_hears.append)
        time.sleep(1.0)
        uav1.publisher(keys.state(1), UavState).put(state(1))
        time.sleep(1.0)
        assert sim_hears == [], "the simulator hears nothing of the agents"
        other_fleet: list = []
        gs.subscribe("mc/other/uav/*/state", UavState, other_fleet.append)
        uav1.publisher("mc/other/uav/1/state", UavState).put(state(1))
        time.sleep(1.0)
        assert other_fleet == [], "nothing under another fleet's keys"
    finally:
        for bus in (gs, uav1, uav2, sim, *opened):
            bus.close()


@pytest.mark.unit
def test_the_agent_drops_garbage_and_implausible_telemetry_from_its_autopilot():
    """Random bytes, NaN, infinite and absurd LOCAL_POSITION_NED and ATTITUDE from the
    autopilot's port: never in the client's state (so never into the estimator, the
    MPC or a setpoint), counted; valid telemetry after them is taken."""
    import math
    import random

    from conftest import agent_side_mavlink
    rng = random.Random(5)
    with agent_side_mavlink() as (client, fake, send_raw):
        for _ in range(200):
            send_raw(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))))
        bad = [(math.nan, 0, 0, 0, 0, 0), (0, math.inf, 0, 0, 0, 0), (1e9, 0, 0, 0, 0, 0), (0, 0, 0, 500.0, 0, 0)]
        for values in bad:
            fake.local_position_ned_send(1000, *values)
        fake.attitude_send(1000, math.nan, 0, 0, 0, 0, 0)
        fake.local_position_ned_send(2000, 1.0, 2.0, -30.0, 0.5, 0.0, 0.0)
        deadline = time.monotonic() + 5.0
        while client.position is None and time.monotonic() < deadline:
            client.poll(0.05)
        client.drain()
        assert client.position is not None and (client.position.north_m, client.position.east_m) == (1.0, 2.0)
        assert client.rejected["LOCAL_POSITION_NED"] == 4 and client.rejected["ATTITUDE"] == 1
        assert all(math.isfinite(a) for a in client.attitude_rad)


@pytest.mark.process
@pytest.mark.timeout(90)
def test_tls_admits_only_holders_of_a_fleet_certificate(tmp_path, popen):
    """Mutual TLS with the fleet's own CA (mc-gs secure-fleet --listen tls/...): a client
    with its fleet certificate talks; one without a certificate, one with another
    fleet's certificate and a plain-TCP one never get a session."""
    from conftest import wait_for

    from ground_station.operations.launcher import free_tcp_port
    from protocol.bus import Bus, ZenohOptions, zenoh_config
    from protocol.messages import UavState
    from protocol.tls_certificates import write_fleet_certificates
    port = free_tcp_port()
    endpoint = f"tls/127.0.0.1:{port}"
    paths = write_fleet_security(tmp_path / "fleet", "tls", [1, 2], endpoint)
    other = write_fleet_certificates(tmp_path / "other", ["gs"], ["127.0.0.1"])
    popen([exe("mc-router"), "--zenoh-config", str(paths["router"]), "--listen", endpoint], stdout=subprocess.DEVNULL)

    def client(user, ca=None, cert=None, key=None, ep=endpoint):
        import yaml
        b = yaml.safe_load(paths[user].read_text())["bus"]
        return Bus(zenoh_config(ZenohOptions(connect=(ep,), user=user, password=read_password(b["password_file"]),
                                             tls_ca_file=ca or b["tls_ca_file"],
                                             tls_cert_file=cert or b["tls_cert_file"],
                                             tls_key_file=key or b["tls_key_file"])))
    opened: list = []
    strangers = [lambda: client("sim", cert=str(other["gs"]), key=str(other["gs_key"])),
                 lambda: client("sim", ca=str(other["ca"])),
                 lambda: _bus(f"tcp/127.0.0.1:{port}", paths, "sim")]
    for open_one in strangers:
        threading.Thread(target=lambda f=open_one: opened.append(f()), daemon=True).start()
    gs, uav1 = client("gs"), client("uav1")
    try:
        heard: list = []
        gs.subscribe("mc/tls/uav/*/state", UavState, heard.append)
        time.sleep(1.0)
        uav1.publisher("mc/tls/uav/1/state", UavState).put(_state(1))
        assert wait_for(lambda: heard, 5.0, 0.05), "fleet members talk over TLS"
        time.sleep(2.0)
        assert opened == [], "no certificate of this fleet, no session"
    finally:
        for bus in (gs, uav1, *opened):
            bus.close()


@pytest.mark.mission
@pytest.mark.timeout(240)
def test_a_whole_mission_flies_on_the_fleets_allow_list(stack):
    """The router's allow-list (mc-gs secure-fleet) leaves every flow a mission needs:
    plans, commands, states, predictions, features, sensors, events and histories."""
    from conftest import DATA, wait_for

    from ground_station.operations.commands import GroundStation, new_mission_id
    from ground_station.planning.planner import make_plan
    from protocol.keys import Keys
    from protocol.scene import load_scene
    paths = write_fleet_security(stack.out_dir / "fleet", stack.fleet, [1, 2], stack.endpoint)
    stack.start("router", "mc-router", ["--zenoh-config", str(paths["router"]), "--listen", stack.endpoint])
    scene = str(DATA / "one_building.yaml")
    stack.start_sim(scene, ["--no-capture-images", "--lockstep", "--config", str(paths["sim"])])
    for uav, role in ((1, "leader"), (2, "follower")):
        stack.start_agent(uav, role, ["--config", str(paths[f"uav{uav}"])])
    gs_bus = _bus(stack.endpoint, paths, "gs")
    try:
        gs, plan, events = GroundStation(gs_bus, Keys(stack.fleet)), make_plan(load_scene(scene)), []
        gs.follow(events.append)
        mission = new_mission_id(plan)

        def upload():
            try:
                gs.upload(plan, mission, timeout_s=2.0)
                return True
            except Exception:
                return False
        assert wait_for(upload, 60.0, 0.5), "the ground station uploads to both agents"
        gs.command("start", mission, [1, 2])
        assert wait_for(lambda: any(e.kind == "mission_complete" for e in events), 200.0, 0.2), \
            [(e.uav_id, e.kind) for e in events]
        captures = [e for e in events if e.kind == "capture"]
        assert sorted(e.constellation for e in captures if e.uav_id == 1) == sorted(plan.order)
        assert any("localization relative" in e.detail for e in events if e.uav_id == 2), \
            "the follower's features, frames and ranges flowed: it flew on relative localization"
        stack.stop("sim")
        sim = json.loads((stack.out_dir / "sim.json").read_text())
        assert sim["vision_misses"] <= 2, "the simulator heard the visions' answers to its frames"
    finally:
        gs_bus.close()


@pytest.mark.process
@pytest.mark.timeout(90)
def test_the_live_view_beyond_loopback_needs_tls_and_tokens_and_a_viewer_only_watches(tmp_path, popen):
    """mc-gs secure-fleet writes the live view's tokens and HTTPS certificate into the
    ground station's settings; without them mc-gs serve refuses any address beyond
    loopback; with them no token or a wrong one is 401 and a viewer's action 403."""
    import json
    import ssl
    import urllib.error
    import urllib.request

    from conftest import wait_for

    from ground_station.operations.launcher import free_tcp_port
    port, http = free_tcp_port(), free_tcp_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    r = subprocess.run([exe("mc-gs"), "secure-fleet", "--out", str(tmp_path / "fleet"), "--fleet", "web",
                        "--listen", endpoint, "--live-view-host", "127.0.0.1"], capture_output=True, text=True,
                       timeout=30)
    assert r.returncode == 0 and "live view: mc-gs serve --config" in r.stdout, r.stderr
    fleet = tmp_path / "fleet"
    tokens = {t["name"]: t["token"] for t in json.loads((fleet / "live_view_tokens.json").read_text())["tokens"]}
    popen([exe("mc-router"), "--zenoh-config", str(fleet / "router.json5"), "--listen", endpoint],
          stdout=subprocess.DEVNULL)
    r = subprocess.run([exe("mc-gs"), "serve", "--http", f"0.0.0.0:{http}", "--connect", endpoint, "--fleet", "web",
                        "--data", str(tmp_path / "gs"), "--duration", "5"], capture_output=True, text=True,
                       timeout=30)
    assert r.returncode == 2 and "beyond loopback needs TLS" in r.stderr and "tokens" in r.stderr
    popen([exe("mc-gs"), "serve", "--config", str(fleet / "gs.yaml"), "--http", f"127.0.0.1:{http}",
           "--connect", endpoint, "--data", str(tmp_path / "gs"), "--duration", "60"], stdout=subprocess.DEVNULL)
    context = ssl.create_default_context(cafile=str(fleet / "live_view_tls" / "ca.pem"))

    def call(path, token=None, body=None):
        req = urllib.request.Request(f"https://127.0.0.1:{http}{path}", data=body, method="POST" if body else "GET",
                                     headers={"Content-Type": "application/json",
                                              **({"Authorization": f"Bearer {token}"} if token else {})})
        try:
            with urllib.request.urlopen(req, context=context, timeout=5) as resp:
                return resp.status, json.loads(resp.read())
        except urllib.error.HTTPError as exc:
            return exc.code, json.loads(exc.read())
        except (urllib.error.URLError, ConnectionError):
            return None, None
    assert wait_for(lambda: call("/api/map", tokens["viewer"])[0] == 200, 30.0, 0.3), "HTTPS with the fleet's CA"
    assert call("/api/map")[0] == 401 and call("/api/map", "w" * 32)[0] == 401
    pause = json.dumps({"command": "pause"}).encode()
    assert call("/api/command", None, pause)[0] == 401
    status, doc = call("/api/command", tokens["viewer"], pause)
    assert status == 403 and "may only watch" in doc["message"]
    status, doc = call("/api/command", tokens["operator"], pause)
    assert status == 409 and "no mission" in doc["message"], "the operator may act (here: nothing to act on)"
