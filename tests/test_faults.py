"""Faults during a mission, judged from the simulator's ground truth."""
import csv
import threading
import time

import numpy as np
import pytest

from ground_station.operations import GroundStation, new_mission_id
from ground_station.plan import make_plan
from ground_station.scene import load_scene
from protocol.keys import Keys
from protocol.messages import MissionEvent

from conftest import DATA, wait_for

SCENE = str(DATA / "one_building.yaml")


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _fly_and_kill(stack, bus, victim: int):
    """Start a mission, SIGKILL agent ``victim`` mid-leg after the first capture,
    restart it 3 s later; the events, the plan and the kill's mission time."""
    stack.start_sim(SCENE, ["--lockstep", "--no-gnss-error"])
    stack.start_agent(1, "leader")
    stack.start_agent(2, "follower")
    plan = make_plan(load_scene(SCENE))
    (stack.out_dir / "plan.json").write_text(plan.to_json())
    gs = GroundStation(bus, Keys(stack.fleet))
    events: list[MissionEvent] = []
    done = threading.Event()

    def on_event(e):
        events.append(e)
        if e.kind == "mission_complete":
            done.set()
    gs.follow(on_event)
    mission = new_mission_id(plan)
    assert wait_for(lambda: _try(lambda: gs.upload(plan, mission, timeout_s=2.0)), 60.0, 0.5)
    gs.command("start", mission, [1, 2])
    assert wait_for(lambda: any(e.kind == "capture" and e.uav_id == 1 for e in events), 150.0, 0.2)
    time.sleep(1.0)                                   # mid-leg, on the way to the second constellation
    survivor = 3 - victim
    stack.kill(f"agent{victim}")
    killed_at = time.monotonic()
    assert wait_for(lambda: any(e.kind == "peer_lost" and e.uav_id == survivor for e in events), 2.0, 0.05), \
        "the other agent notices within 2 s"
    assert time.monotonic() - killed_at < 2.0
    time.sleep(3.0)
    stack.start_agent(victim, "leader" if victim == 1 else "follower")
    assert done.wait(200.0), f"the mission completes after the restart: {[(e.uav_id, e.kind, e.detail) for e in events]}"
    time.sleep(1.0)                                   # the last capture command reaches the simulator
    stack.stop("sim")
    lost = next(e for e in events if e.kind == "peer_lost" and e.uav_id == survivor)
    back = next(e for e in events if e.kind == "peer_back" and e.uav_id == survivor and e.t_s > lost.t_s)
    return plan, lost, back


def _check_once_each_and_held(stack, plan, lost, back):
    truth, caps = rows(stack.out_dir / "truth.csv"), rows(stack.out_dir / "captures.csv")
    for uav in ("1", "2"):
        assert [int(c["constellation"]) for c in caps if c["uav"] == uav] == list(plan.order), "none lost, none twice"
    # 1 s to the autopilot's failsafe, then from 4.5 m/s a UAV needs 3 s and more to settle; then it holds
    for uav in ("1", "2"):
        held = [np.hypot(float(r["vn_m_s"]), float(r["ve_m_s"])) for r in truth
                if r["uav"] == uav and lost.t_s + 7.0 <= float(r["t_s"]) <= back.t_s]
        assert held and max(held) < 0.5, f"uav {uav} holds while the other agent is gone"


@pytest.mark.timeout(240)
def test_a_killed_follower_agent_rejoins_and_the_mission_resumes(stack, bus):
    _check_once_each_and_held(stack, *_fly_and_kill(stack, bus, victim=2))


@pytest.mark.timeout(240)
def test_a_killed_leader_agent_restarts_and_resumes_where_it_stopped(stack, bus):
    _check_once_each_and_held(stack, *_fly_and_kill(stack, bus, victim=1))


def _try(fn) -> bool:
    try:
        fn()
        return True
    except Exception:
        return False

