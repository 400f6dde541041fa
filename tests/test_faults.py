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


@pytest.mark.timeout(240)
def test_a_killed_follower_agent_rejoins_and_the_mission_resumes(stack, bus):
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
    stack.kill("agent2")
    killed_at = time.monotonic()
    assert wait_for(lambda: any(e.kind == "peer_lost" and e.uav_id == 1 for e in events), 3.0, 0.05)
    assert time.monotonic() - killed_at < 3.0, "the leader notices the follower's liveliness go"
    time.sleep(3.0)
    stack.start_agent(2, "follower")
    assert done.wait(200.0), f"the mission completes after the follower rejoins: {[(e.uav_id, e.kind, e.detail) for e in events]}"
    time.sleep(1.0)                                   # the last capture command reaches the simulator
    stack.stop("sim")
    truth, caps = rows(stack.out_dir / "truth.csv"), rows(stack.out_dir / "captures.csv")
    leader_caps = [int(c["constellation"]) for c in caps if c["uav"] == "1"]
    follower_caps = [int(c["constellation"]) for c in caps if c["uav"] == "2"]
    assert leader_caps == list(plan.order) and follower_caps == list(plan.order), "none lost, none twice"
    lost = next(e for e in events if e.kind == "peer_lost" and e.uav_id == 1)
    back = next(e for e in events if e.kind == "peer_back" and e.uav_id == 1 and e.t_s > lost.t_s)
    # from 4.5 m/s at 1.5 m/s^2 the leader needs 3 s to stop, then it holds
    lead = [r for r in truth if r["uav"] == "1" and lost.t_s + 4.0 <= float(r["t_s"]) <= back.t_s]
    speeds = [np.hypot(float(r["vn_m_s"]), float(r["ve_m_s"])) for r in lead]
    assert speeds and max(speeds) < 0.5, "the leader holds while its follower is gone"
    fol = [r for r in truth if r["uav"] == "2" and lost.t_s + 5.0 <= float(r["t_s"]) <= back.t_s]
    assert max(np.hypot(float(r["vn_m_s"]), float(r["ve_m_s"])) for r in fol) < 0.5, "the failsafe holds it"


def _try(fn) -> bool:
    try:
        fn()
        return True
    except Exception:
        return False

