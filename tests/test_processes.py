"""The real executables over a real router: messages both ways, liveliness, shutdown."""
import signal
import time

import pytest
from conftest import DATA, exe, wait_for

from protocol import codec
from protocol.keys import Keys
from protocol.messages import PlanAck, UavState, UwbRange

pytestmark = pytest.mark.process

SCENE = str(DATA / "one_building.yaml")


@pytest.mark.timeout(90)
def test_processes_talk_die_and_stop(stack, bus):
    keys = Keys(stack.fleet)
    stack.start_sim(SCENE, ["--no-capture-images", "--speed", "1"])
    stack.start_agent(1, "leader")
    states, ranges, alive = [], [], {}
    bus.subscribe(keys.state(1), UavState, states.append)
    bus.subscribe(keys.uwb(1), UwbRange, ranges.append)
    bus.watch_liveliness(keys.root + "/alive/**", lambda k, a: alive.__setitem__(Keys.alive_id(k), a))
    assert wait_for(lambda: states and ranges, 30.0), "agent state and sim UWB ranges arrive"
    assert states[-1].uav_id == 1 and states[-1].phase == "idle"
    assert abs(ranges[-1].range_m - 6.0) < 0.5           # the two start positions are 6 m apart
    replies = bus.request(keys.plan(1), b"not a plan", 3.0)
    ack = codec.decode(PlanAck, replies[0])
    assert not ack.accepted and "payload" in ack.reason and ack.role == "leader"
    assert wait_for(lambda: alive.get(("agent", "1")) and alive.get(("sim", "0")), 5.0)

    t0 = time.monotonic()
    stack.kill("agent1", signal.SIGKILL)
    assert wait_for(lambda: alive.get(("agent", "1")) is False, 1.0), "a killed agent's token is gone within 1 s"
    assert time.monotonic() - t0 < 1.0

    for name in ("sim", "router"):
        t0 = time.monotonic()
        stack.procs[name].send_signal(signal.SIGTERM)
        code = stack.procs[name].wait(2.5)
        assert code == 0 and time.monotonic() - t0 < 2.0, f"{name} ends within 2 s of SIGTERM"


@pytest.mark.timeout(30)
def test_commands_stop_on_sigterm_while_waiting_for_the_router(popen, tmp_path):
    p = popen([exe("mc-agent"), "--id", "1", "--role", "leader", "--connect", "tcp/127.0.0.1:9",
               "--port-offset", "2900"])
    time.sleep(1.5)
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    assert p.wait(3) in (0, 2) and time.monotonic() - t0 < 2.0


@pytest.mark.timeout(30)
def test_bad_arguments_and_config_are_clear_errors(popen, tmp_path):
    bad = tmp_path / "c.yaml"
    bad.write_text("control: {horizon: soon}\n")
    p = popen([exe("mc-router"), "--config", str(bad), "--listen", "tcp/127.0.0.1:0"])
    out = p.communicate(timeout=20)[0].decode()
    assert p.returncode == 2 and "control.horizon" in out
    p = popen([exe("mc-router"), "--listen", "tcp/10.1.2.3:7447"])
    out = p.communicate(timeout=20)[0].decode()
    assert p.returncode == 2 and "127.0.0.1" in out
