"""The real executables over a real router: messages both ways, liveliness, shutdown."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import DATA, exe, read_until, wait_for

from protocol import codec
from protocol.keys import Keys
from protocol.messages import DownwardFrame, FeatureSet, PlanAck, RelativeFixReport, UavState, UwbRange
from uav_agent.vision_process import RESTARTS, VisionProcess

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
        code = stack.procs[name].wait(3.5)
        took_s = time.monotonic() - t0
        assert code == 0 and took_s < 3.0, f"{name} ends within 3 s of SIGTERM: exit {code} after {took_s:.2f} s"


@pytest.mark.timeout(30)
def test_commands_stop_on_sigterm_while_waiting_for_the_router(popen, tmp_path):
    p = popen([exe("mc-agent"), "--id", "1", "--role", "leader", "--connect", "tcp/127.0.0.1:9",
               "--port-offset", "2900"])
    said = read_until(p, "waiting for the zenoh router", 20.0)      # past its imports, in the wait
    assert "waiting for the zenoh router" in said, said
    t0 = time.monotonic()
    p.send_signal(signal.SIGTERM)
    code = p.wait(3.5)
    took_s = time.monotonic() - t0
    assert code in (0, 2) and took_s < 3.0, f"exit {code} after {took_s:.2f} s"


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


class Frames:
    """Downward frames of both UAVs 50 m up and 6 m apart, and their UWB range, sent as
    the simulator would (it renders none on the ground)."""

    def __init__(self, bus, keys: Keys) -> None:
        from protocol.downward_camera import DownwardCamera
        from simulator.camera import GroundRenderer
        cam = DownwardCamera()
        renderer = GroundRenderer(cam)
        self.keys, self.t_s = keys, 100.0
        self.frame_pubs = {u: bus.publisher(keys.camera(u), DownwardFrame) for u in (1, 2)}
        self.range_pub = bus.publisher(keys.uwb(2), UwbRange)
        self.images = {u: renderer.render(np.array([0.0, 6.0 * (u - 1), -50.0]), np.zeros(3)).tobytes()
                       for u in (1, 2)}
        self.cam = cam

    def send(self) -> bool:
        self.t_s += 0.2
        self.range_pub.put(UwbRange(t_s=self.t_s, uav_a=1, uav_b=2, range_m=6.0))
        for u, pub in self.frame_pubs.items():
            pub.put(DownwardFrame(uav_id=u, t_s=self.t_s, width_px=self.cam.width_px, height_px=self.cam.height_px,
                                  hfov_deg=self.cam.hfov_deg, roll_deg=0.0, pitch_deg=0.0, yaw_deg=0.0,
                                  image=self.images[u]))
        return True


def _children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (from /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


@pytest.mark.timeout(90)
def test_each_agent_runs_its_vision_in_a_process_that_ends_with_it(stack, bus):
    """The leader's features and the follower's fixes come from the agents' vision
    processes (below the agents' priority); one that dies is started again, and one
    whose agent is killed ends by itself."""
    keys = Keys(stack.fleet)
    stack.start_sim(SCENE, ["--no-capture-images", "--speed", "1"])
    stack.start_agent(1, "leader", ["--rt-priority", "10"])       # the follower at its default
    stack.start_agent(2, "follower")
    features, fixes, alive = [], [], {}
    bus.subscribe(keys.features(1), FeatureSet, features.append)
    bus.subscribe(keys.relative_fix(2), RelativeFixReport, fixes.append)
    bus.watch_liveliness(keys.root + "/alive/vision/*", lambda k, a: alive.__setitem__(Keys.alive_id(k)[1], a))
    announced = []
    bus.watch_liveliness(keys.root + "/alive/*/*", lambda k, a: a and announced.append(Keys.alive_id(k)))
    frames = Frames(bus, keys)
    assert wait_for(lambda: frames.send() and features and any(f.valid for f in fixes), 40.0, step_s=0.2), \
        f"the leader's features and the follower's fixes arrive: {fixes[-1:]}"
    for u in ("1", "2"):
        assert announced.index(("vision", u)) < announced.index(("agent", u)), \
            f"agent {u} announces itself (and takes a plan) once its vision is up: {announced}"
    fix = next(f for f in fixes if f.valid)
    assert fix.uav_id == 2 and fix.leader_id == 1, fix
    agents = {u: stack.procs[f"agent{u}"].pid for u in (1, 2)}
    vision = {u: _children(pid) for u, pid in agents.items()}
    assert all(len(v) == 1 for v in vision.values()), vision
    assert all(os.getpriority(os.PRIO_PROCESS, v[0]) >= os.getpriority(os.PRIO_PROCESS, agents[u]) + 10
               for u, v in vision.items()), "the vision runs below its agent"
    _the_control_loop_alone_is_real_time(stack, agents[1])
    _the_control_loop_alone_is_real_time(stack, agents[2], 20)   # by default, at real time

    os.kill(vision[1][0], signal.SIGKILL)
    assert wait_for(lambda: _children(agents[1]) and _children(agents[1]) != vision[1], 5.0), "started again"
    assert wait_for(lambda: alive.get("1"), 15.0)
    n = len(features)
    assert wait_for(lambda: frames.send() and len(features) > n + 2, 15.0, step_s=0.2), "its features flow again"

    os.kill(agents[2], signal.SIGKILL)                   # the agent alone, not its process group
    assert wait_for(lambda: not Path(f"/proc/{vision[2][0]}").exists() or
                    Path(f"/proc/{vision[2][0]}/stat").read_text().split(")")[1].split()[0] == "Z", 10.0), \
        "the vision of a killed agent ends by itself"
    log = (stack.out_dir / "logs" / "agent1.log").read_text()
    assert "vision process ended (exit code -9): restarted" in log
    _the_control_loop_alone_is_real_time(stack, agents[1])      # the vision started again: ordinary too


def _policy(tid: int) -> int:
    return os.sched_getscheduler(tid) & ~os.SCHED_RESET_ON_FORK


def _the_control_loop_alone_is_real_time(stack, agent: int, priority: int = 10) -> None:
    """The agent's main thread (its control loop) in SCHED_FIFO; its other threads and
    its vision process in the ordinary class (or, without the privilege, the log says
    why not)."""
    if os.geteuid() != 0:
        logs = "".join(p.read_text() for p in (stack.out_dir / "logs").glob("agent*.log"))
        assert f"real-time priority {priority} not granted" in logs
        return
    assert wait_for(lambda: _policy(agent) == os.SCHED_FIFO, 5.0), "the control loop is real-time"
    assert os.sched_getparam(agent).sched_priority == priority
    others = [int(t.name) for t in Path(f"/proc/{agent}/task").iterdir() if int(t.name) != agent]
    assert others and all(_policy(t) == os.SCHED_OTHER for t in others), "the bus's threads are not"
    assert all(_policy(v) == os.SCHED_OTHER for v in _children(agent)), "nor is the vision process"


@pytest.mark.timeout(30)
def test_a_vision_process_that_keeps_dying_is_given_up_after_its_restarts():
    vision = VisionProcess([sys.executable, "-c", "raise SystemExit(3)"])
    news = []
    assert wait_for(lambda: news.append(vision.check()) or any(n and "not restarted" in n for n in news), 20.0)
    restarted = [n for n in news if n and "restarted" in n and "not" not in n]
    assert len(restarted) == RESTARTS and "exit code 3" in restarted[0]
    assert vision.check() is None, "said once"
    vision.close()


@pytest.mark.timeout(120)
def test_an_upload_started_before_the_agents_waits_for_them_and_names_those_that_never_came(stack, tmp_path):
    plan = tmp_path / "plan.json"
    subprocess.run([exe("mc-gs"), "plan", str(DATA / "one_building.yaml"), "--out", str(plan)], check=True,
                   timeout=60, capture_output=True)
    stack.start_router()
    common = ["--data", str(tmp_path / "gs"), *stack.common()]
    early = subprocess.Popen([exe("mc-gs"), "upload", str(plan), "--timeout", "60", *common], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        time.sleep(3.0)
        assert early.poll() is None, "still waiting for the agents"
        stack.start_sim(str(DATA / "one_building.yaml"), ["--no-capture-images"])
        stack.start_agent(1, "leader")
        stack.start_agent(2, "follower")
        out, err = early.communicate(timeout=70)
    finally:
        if early.poll() is None:
            os.killpg(early.pid, signal.SIGKILL)
    assert early.returncode == 0, err
    assert "agent 1: accepted as leader" in out and "agent 2: accepted as follower" in out
    stack.stop("agent2")
    r = subprocess.run([exe("mc-gs"), "upload", str(plan), "--timeout", "3", *common], capture_output=True, text=True,
                       timeout=30)
    assert r.returncode == 1 and "agent 2 never came within 3 s" in r.stderr, r.stderr
