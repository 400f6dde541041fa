"""uav_agent/mission_phases.py: the executor's phase table, its drawing in
docs/architecture.md, and executors driven at random never leaving it."""
from pathlib import Path

import numpy as np
import pytest
from conftest import DATA
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ground_station.planning.planner import make_plan
from protocol.config import MissionSettings
from protocol.messages import PHASES, Phase, PredictedTrajectory, UavState
from protocol.scene import load_scene
from uav_agent import mission_phases
from uav_agent.executor import HANDLERS, ExecutorSettings, MissionExecutor, Observation

pytestmark = pytest.mark.unit
ROOT = Path(__file__).resolve().parent.parent
PLAN = make_plan(load_scene(DATA / "one_building_sorties.yaml"))       # sorties: the phases home too


def test_every_phase_has_a_handler_and_an_entry_in_the_table():
    assert set(HANDLERS) == set(PHASES) == set(mission_phases.TRANSITIONS)
    for old, nexts in mission_phases.TRANSITIONS.items():
        assert old not in nexts, f"{old}: staying is not a transition"
        if old not in (Phase.LANDING, Phase.FAILSAFE, Phase.IDLE):
            assert Phase.FAILSAFE in nexts, old
    assert not mission_phases.allowed(Phase.DONE, Phase.TRANSIT)
    assert mission_phases.allowed(Phase.PAUSED, Phase.PAUSED)


def test_docs_architecture_draws_the_table_as_it_is():
    doc = (ROOT / "docs" / "architecture.md").read_text()
    assert "```mermaid\n" + mission_phases.mermaid() + "\n```" in doc, \
        "docs/architecture.md: paste mission_phases.mermaid() into its phases section"


def _executor(role: str) -> MissionExecutor:
    settings = ExecutorSettings(horizon=10, period_s=0.05, mission=MissionSettings(capture_hold_s=0.2),
                                transitions="smooth", transition=PLAN.transition)
    return MissionExecutor(role, PLAN, "m1", settings, uav_id=PLAN.teams[0].uavs[0 if role == "leader" else 1])


STEP = st.fixed_dictionaries({
    "commands": st.lists(st.sampled_from(["start", "pause", "resume", "abort"]), max_size=1),
    "armed": st.booleans(), "in_air": st.booleans(), "offboard": st.booleans(), "peer_alive": st.booleans(),
    "on_pose": st.booleans(), "battery_low": st.booleans(), "battery_failsafe": st.booleans(),
    "peer_phase": st.sampled_from(list(Phase)), "peer_step": st.integers(0, 3),
    "height": st.sampled_from(["capture", "takeoff"]),
})


def _observation(ex: MissionExecutor, t: float, s: dict) -> Observation:
    (north, east), yaw = ex.pose()
    at = np.array([north, 0, 0, east, 0, 0]) if s["on_pose"] else np.array([north + 30, 2, 0, east, 0, 0])
    height = ex.capture_altitude_m() if s["height"] == "capture" else ex.takeoff_altitude_m
    down = -height if s["in_air"] else 0.0
    peer = UavState(uav_id=2 if ex.role == "leader" else 1, t_s=t, north_m=north, east_m=east + 5, down_m=down,
                    vn_m_s=0.0, ve_m_s=0.0, vd_m_s=0.0, yaw_deg=0.0, step=s["peer_step"], phase=s["peer_phase"],
                    pose_error_m=0.0, localization="gnss")
    pred = PredictedTrajectory(uav_id=1, t0_s=t, dt_s=0.05, step=s["peer_step"], down_m=down, yaw_deg=0.0,
                               states=np.tile(at, (10, 1)), formation=np.zeros((10, 3)))
    ob = Observation(t, at, down, yaw, s["armed"], s["offboard"], s["in_air"], peer_alive=s["peer_alive"],
                     commands=list(s["commands"]), battery_low=s["battery_low"],
                     battery_failsafe=s["battery_failsafe"], battery_left_s=5.0 if s["battery_low"] else 900.0,
                     home_ne=np.zeros(2))
    if ex.role == "leader":
        ob.follower_states = {peer.uav_id: peer}
    else:
        ob.leader_prediction, ob.leader_state = pred, peer
    return ob


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(role=st.sampled_from(["leader", "follower"]), steps=st.lists(STEP, min_size=20, max_size=120))
def test_an_executor_driven_at_random_changes_phase_only_as_the_table_says(role, steps):
    ex = _executor(role)
    for k, s in enumerate(steps):
        ex.decide(_observation(ex, 10.0 + 0.5 * k, s))
        assert ex.undeclared_transitions == 0, f"step {k}: {ex.phase}"


def test_every_phase_of_a_mission_is_reachable_from_planned_and_ends_on_the_ground():
    reached, todo = {Phase.PLANNED}, [Phase.PLANNED]
    while todo:
        for new in mission_phases.TRANSITIONS[todo.pop()]:
            if new not in reached:
                reached.add(new)
                todo.append(new)
    assert reached == set(PHASES) - {Phase.IDLE}, "IDLE is the agent's, before any plan"
    for phase in reached - {Phase.DONE, Phase.ABORTED}:
        assert _ends(phase), f"{phase}: no way to the ground"


def _ends(phase: Phase, seen=frozenset()) -> bool:
    if phase in (Phase.DONE, Phase.ABORTED, Phase.LANDED):
        return True
    return any(_ends(n, seen | {phase}) for n in mission_phases.TRANSITIONS[phase] if n not in seen)


@pytest.mark.parametrize("scene, on_complete", [("one_building.yaml", "land"), ("one_building.yaml", "hold"),
                                                ("one_building_sorties.yaml", "land")])
def test_a_leader_flown_through_its_whole_mission_stays_in_the_table(scene, on_complete):
    """Start, take off, every constellation held and captured with its follower, then
    the end the settings say (land, hold, or home after the last sortie)."""
    plan = make_plan(load_scene(DATA / scene))
    settings = ExecutorSettings(horizon=10, period_s=0.05, mission=MissionSettings(on_complete=on_complete),
                                transitions="paper", transition=plan.transition)
    ex = MissionExecutor("leader", plan, "m1", settings)
    seen, t = {ex.phase}, 10.0
    for k in range(4000):
        t += 0.05
        (north, east), yaw = ex.pose()
        if ex.phase in (Phase.RETURNING, Phase.LANDING):                 # flown home at once
            (north, east), (fn, fe) = plan.teams[0].start
        else:
            fn, fe = north, east + 6
        at = np.array([north, 0, 0, east, 0, 0])
        airborne = ex.phase not in (Phase.PLANNED, Phase.DONE, Phase.LANDED, Phase.ABORTED) or k < 2
        down = -ex.capture_altitude_m() if ex.phase != Phase.TAKEOFF else -ex.takeoff_altitude_m
        fol = UavState(uav_id=2, t_s=t, north_m=fn, east_m=fe, down_m=down, vn_m_s=0.0, ve_m_s=0.0,
                       vd_m_s=0.0, yaw_deg=0.0, step=ex.step,
                       phase="capturing" if ex.phase == Phase.CAPTURING else "holding", pose_error_m=0.0,
                       localization="gnss")
        landed = ex.phase in (Phase.LANDING, Phase.RETURNING) and k % 200 == 0
        ob = Observation(t, at, down, yaw, not landed, not landed, airborne and not landed,
                         commands=["start"] if ex.phase in (Phase.PLANNED, Phase.LANDED) else [],
                         follower_states={2: fol}, home_ne=np.zeros(2))
        ex.decide(ob)
        seen.add(ex.phase)
        assert ex.undeclared_transitions == 0, f"step {k}: {ex.phase}"
        if ex.phase in (Phase.DONE, Phase.ABORTED) and not ex.remaining:
            break
    assert {Phase.TAKEOFF, Phase.HOLDING, Phase.CAPTURING} <= seen and not ex.remaining
