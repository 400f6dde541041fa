"""Faults during a mission, judged from the simulator's ground truth."""
import csv
import signal
import threading
import time

import numpy as np
import pytest
from conftest import DATA, succeeds, wait_for

from ground_station.operations.commands import GroundStation, new_mission_id
from ground_station.planning.planner import make_plan
from protocol.bus import Bus, ZenohOptions, zenoh_config
from protocol.keys import Keys
from protocol.messages import MissionEvent
from protocol.scene import load_scene

pytestmark = pytest.mark.mission

SCENE = str(DATA / "one_building.yaml")


def rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _start_mission(stack, bus, scene=SCENE, captures=1):
    """Simulator and both agents on lockstep, a plan uploaded and started, run until
    a second after the leader's ``captures``-th capture (mid-leg); the ground station, plan, mission id,
    the events as they come, a 'complete' flag and the simulated time the agents last
    reported (a list of one)."""
    stack.start_sim(scene, ["--no-capture-images", "--lockstep", "--no-gnss-error"])
    stack.start_agent(1, "leader")
    stack.start_agent(2, "follower")
    plan = make_plan(load_scene(scene))
    (stack.out_dir / "plan.json").write_text(plan.to_json())
    gs = GroundStation(bus, Keys(stack.fleet))
    events: list[MissionEvent] = []
    done = threading.Event()
    sim_t = [0.0]

    def on_event(e):
        events.append(e)
        if e.kind == "mission_complete":
            done.set()
    gs.follow(on_event, lambda s: sim_t.__setitem__(0, max(sim_t[0], s.t_s)))
    mission = new_mission_id(plan)
    assert wait_for(lambda: succeeds(lambda: gs.upload(plan, mission, timeout_s=2.0)), 60.0, 0.5)
    gs.command("start", mission, [1, 2])
    assert wait_for(lambda: sum(e.kind == "capture" and e.uav_id == 1 for e in events) >= captures, 150.0, 0.2)
    time.sleep(1.0)                                   # mid-leg, on the way to the second constellation
    return gs, plan, mission, events, done, sim_t


def _fly_and_kill(stack, bus, kills, scene=SCENE):
    """Start a mission; for each ``(victim, captures)`` of ``kills``, SIGKILL agent
    ``victim`` mid-leg (a second after the leader's ``captures``-th capture) and restart it
    3 s later. The plan, the events, and for each kill the other agent's lost and back
    events."""
    (_, first), *_ = kills
    gs, plan, mission, events, done, _ = _start_mission(stack, bus, scene, first)
    outages = []
    for victim, captures in kills:
        assert wait_for(lambda: sum(e.kind == "capture" and e.uav_id == 1 for e in events) >= captures, 150.0, 0.2)
        time.sleep(1.0 if captures > first else 0.0)
        survivor, since = 3 - victim, time.monotonic()
        stack.kill(f"agent{victim}")
        assert wait_for(lambda: any(e.kind == "peer_lost" and e.uav_id == survivor and e.t_s > _last(outages)
                                    for e in events), 2.0, 0.05), f"agent {survivor} notices within 2 s"
        assert time.monotonic() - since < 2.0
        time.sleep(3.0)
        stack.start_agent(victim, "leader" if victim == 1 else "follower")
        lost = next(e for e in events if e.kind == "peer_lost" and e.uav_id == survivor and e.t_s > _last(outages))
        assert wait_for(lambda: any(e.kind == "peer_back" and e.uav_id == survivor and e.t_s > lost.t_s
                                    for e in events), 60.0, 0.1), f"agent {victim} is back"
        outages.append((lost, next(e for e in events if e.kind == "peer_back" and e.uav_id == survivor
                                   and e.t_s > lost.t_s)))
    assert done.wait(200.0), f"the mission completes after the restarts: {[(e.uav_id, e.kind) for e in events]}"
    time.sleep(1.0)                                   # the last capture command reaches the simulator
    stack.stop("sim")
    return plan, events, outages


def _last(outages) -> float:
    return outages[-1][1].t_s if outages else 0.0


def _check_once_each_and_held(stack, plan, lost, back):
    caps = rows(stack.out_dir / "captures.csv")
    for uav in ("1", "2"):
        assert [int(c["constellation"]) for c in caps if c["uav"] == uav] == list(plan.order), "none lost, none twice"
    _check_held(stack, lost, back)


def _check_held(stack, lost, back):
    truth = rows(stack.out_dir / "truth.csv")
    # 1 s to the autopilot's failsafe, then from 4.5 m/s a UAV needs 3 s and more to settle; then it holds
    for uav in ("1", "2"):
        held = [np.hypot(float(r["vn_m_s"]), float(r["ve_m_s"])) for r in truth
                if r["uav"] == uav and lost.t_s + 7.0 <= float(r["t_s"]) <= back.t_s]
        assert held and max(held) < 0.5, f"uav {uav} holds while the other agent is gone"


@pytest.mark.timeout(300)
def test_killed_agents_rejoin_mid_pass_and_mid_leg_and_nothing_is_captured_twice_or_out_of_sync(stack, bus):
    """A fly-through (the long wall), two agents killed in turn and restarted:
    - the follower's, on the way to a pass at speed (the third constellation, after a
      corner at rest). The pass is dropped (no camera fires alone); once the follower is
      back the team captures that constellation holding and flies on. Its rows
      (navigation, localization) go on after the restart;
    - then the leader's, on a leg to a hold: it restarts and resumes where it stopped.
    Both UAVs hold while either agent is gone."""
    from ground_station.reports.run_report import summarize
    plan, events, outages = _fly_and_kill(stack, bus, ((2, 2), (1, 4)), scene=str(DATA / "long_wall.yaml"))
    assert plan.capture.fly_through
    assert plan.leg_to(plan.order[2]).pass_speed_m_s > 0 and plan.leg_to(plan.order[5]).pass_speed_m_s == 0
    for lost, back in outages:
        _check_once_each_and_held(stack, plan, lost, back)
    assert any(e.kind == "warning" and "pass missed" in e.detail for e in events), "the pass is dropped, said so"
    summary, verdicts = summarize(stack.out_dir, gnss_error=False)
    assert summary["captures_within_tolerance"] == summary["constellations"], \
        [(v.constellation, v.problems) for v in verdicts if not v.ok]
    (lost, back), _ = outages
    for name in ("navigation_uav2.csv", "localization.csv"):
        times = [float(r["t_s"]) for r in rows(stack.out_dir / name)]
        assert min(times) < lost.t_s - 5.0 and max(times) > back.t_s + 5.0, f"{name}: the rows go on after a restart"


@pytest.fixture
def short_lease(tmp_path, stack):
    """A stack whose processes declare a 1 s zenoh lease (a frozen one is gone in
    about a second) and a ground-station bus on its router."""
    config = tmp_path / "short_lease.yaml"
    config.write_text("bus:\n  lease_ms: 1000\n")
    stack.config_file = str(config)
    stack.start_router()
    b = Bus(zenoh_config(ZenohOptions(connect=(stack.endpoint,))))
    yield stack, b
    b.close()


@pytest.mark.timeout(300)
def test_a_frozen_follower_and_then_a_dead_router_are_held_through_and_the_mission_resumes(short_lease):
    """Two faults in one mission, each held through:
    - SIGSTOP of the follower's agent: the autopilot's offboard-loss failsafe holds the
      vehicle, the leader sees the frozen agent go within the (short) lease and holds;
      SIGCONT: the agent catches up with its telemetry and the team flies on;
    - then the router killed and restarted: the agents lose each other (they hold),
      reconnect by themselves and finish the mission; the ground station catches up with
      what it missed from the agents' histories.
    Every capture once."""
    stack, b = short_lease
    gs, plan, mission, events, done, sim_t = _start_mission(stack, b)
    stack.kill("agent2", signal.SIGSTOP)
    frozen_at = time.monotonic()
    assert wait_for(lambda: any(e.kind == "peer_lost" and e.uav_id == 1 for e in events), 4.0, 0.05), \
        "the leader notices the frozen follower within the lease"
    noticed_s = time.monotonic() - frozen_at
    time.sleep(max(0.0, 4.0 - noticed_s))
    lost = next(e for e in events if e.kind == "peer_lost" and e.uav_id == 1)
    assert wait_for(lambda: sim_t[0] > lost.t_s + 9.0, 30.0, 0.1), "frozen long enough to see the hold (sim time)"
    stack.kill("agent2", signal.SIGCONT)
    assert wait_for(lambda: sum(e.kind == "capture" and e.uav_id == 1 for e in events) >= 2, 150.0, 0.2), \
        f"the team captures again after SIGCONT: {[(e.uav_id, e.kind) for e in events]}"
    back = next(e for e in events if e.kind == "peer_back" and e.uav_id == 1 and e.t_s > lost.t_s)
    time.sleep(1.0)                                   # mid-leg again
    stack.kill("router")
    stack.procs["router"].wait(5)
    time.sleep(3.0)
    stack.start_router()
    finish_after_outage(stack, gs, plan, done, 200.0, after_t_s=back.t_s)
    _check_held(stack, lost, back)
    assert "failsafe to Hold" in (stack.out_dir / "logs" / "sim.log").read_text()


def finish_after_outage(stack, gs, plan, done, timeout_s: float, after_t_s: float = 0.0) -> None:
    """The mission completes (seen live or in the agents' histories: what was sent
    during the outage never reached the ground station live); then every capture
    once, and both UAVs held while the leader had lost its follower (the first loss
    after ``after_t_s``)."""
    assert wait_for(lambda: done.is_set() or any(e.kind == "mission_complete" for e in _history(gs)),
                    timeout_s, 1.0), "the mission completes once the network is back"
    time.sleep(1.0)
    history = _history(gs)
    stack.stop("sim")
    lost = next(e for e in history if e.kind == "peer_lost" and e.uav_id == 1 and e.t_s > after_t_s)
    back = next(e for e in history if e.kind == "peer_back" and e.uav_id == 1 and e.t_s > lost.t_s)
    _check_once_each_and_held(stack, plan, lost, back)


def _history(gs) -> list[MissionEvent]:
    """The agents' event histories (what was published while the router was down
    never reached the ground station live)."""
    seen: list[MissionEvent] = []
    count = gs.catch_up(seen.append)
    wait_for(lambda: len(seen) >= count, 5.0, 0.05)   # handed over on the bus thread
    return seen
