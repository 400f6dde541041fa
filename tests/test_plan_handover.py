"""uav_agent/plan_handover.py: which plans an agent takes, and the hand-over to a peer."""
import threading

import numpy as np

import pytest

from ground_station.planning.planner import make_plan
from protocol import codec
from protocol.keys import Keys
from protocol.messages import CommandAck, MissionCommand, MissionEvent, MissionPlan, PlanAck
from protocol.scene import load_scene
from uav_agent.plan_handover import PlanDesk

from conftest import DATA

pytestmark = pytest.mark.unit
KEYS = Keys("t")
PLAN = make_plan(load_scene(DATA / "one_building.yaml"))


class Peer:
    """The peer agent's side of the queries: its history and its plan and command answers."""
    def __init__(self, captured=(), accepts=True):
        self.captured, self.accepts, self.asked, self.payloads = captured, accepts, [], []

    def request(self, key, payload, timeout_s):
        self.asked.append(key)
        self.payloads.append(payload)
        if key == KEYS.history(2):
            return [codec.encode(MissionEvent(mission_id="m1", kind="capture", t_s=1.0, uav_id=2, step=0,
                                              constellation=c, detail="")) for c in self.captured] + [b"garbage"]
        if key == KEYS.plan(2):
            return [codec.encode(PlanAck(uav_id=2, mission_id="m1", accepted=self.accepts, reason="",
                                         role="follower", software_version="x"))]
        if key == KEYS.command(2):
            assert codec.decode(MissionCommand, payload).command == "start"
            return [codec.encode(CommandAck(uav_id=2, command="start", accepted=True, reason=""))]
        return []


def upload(mission_id="m1", plan=PLAN):
    return codec.encode(MissionPlan(mission_id=mission_id, fleet="t", plan_json=plan.to_json()))


def test_a_new_mission_is_taken_once_with_what_the_peer_captured():
    desk = PlanDesk(1, "leader", (2,), KEYS, Peer(captured=(3, 1)).request)
    ack, taken = desk.take(upload(), None)
    assert codec.decode(PlanAck, ack).accepted and taken.plan == PLAN and taken.captured == {1, 3}
    ack, again = desk.take(upload(), "transit")
    assert codec.decode(PlanAck, ack).accepted and again is None, "the same mission again: acknowledged, not restarted"


def test_another_mission_is_refused_while_one_is_flying():
    desk = PlanDesk(1, "leader", (2,), KEYS, Peer().request)
    desk.take(upload("m1"), None)
    ack = codec.decode(PlanAck, desk.take(upload("m2"), "holding")[0])
    assert not ack.accepted and "is flying (holding)" in ack.reason
    assert codec.decode(PlanAck, desk.take(upload("m2"), "done")[0]).accepted


@pytest.mark.parametrize("desk, needle", [
    (PlanDesk(2, "leader", (1,), KEYS, Peer().request), "uavs: the plan has 2 as a follower in team 0 [1, 2]"),
    (PlanDesk(1, "follower", (2,), KEYS, Peer().request), "uavs: the plan has 1 as a leader in team 0 [1, 2]"),
])
def test_a_plan_for_other_uavs_is_refused_by_name(desk, needle):
    ack = codec.decode(PlanAck, desk.take(upload(), None)[0])
    assert not ack.accepted and needle in ack.reason and desk.accepted_mission is None


TRI = make_plan(load_scene("scenes/trinocular.yaml"))


@pytest.mark.parametrize("uav, role, peers, ok", [
    (1, "leader", (2, 3), True), (3, "follower", (1,), True), (1, "leader", (2,), False),
    (3, "follower", (2,), False), (2, "leader", (1, 3), False)])
def test_a_team_member_takes_a_plan_only_with_its_team_mates(uav, role, peers, ok):
    ack = codec.decode(PlanAck, PlanDesk(uav, role, peers, KEYS, Peer().request).take(upload(plan=TRI), None)[0])
    assert ack.accepted == ok and (ok or "in team 0 [1, 2, 3]" in ack.reason)



def test_garbage_and_bad_plans_are_refused_with_the_reason():
    desk = PlanDesk(1, "leader", (2,), KEYS, Peer().request)
    assert "payload" in codec.decode(PlanAck, desk.take(b"\x00\x01", None)[0]).reason
    bad = codec.encode(MissionPlan(mission_id="m", fleet="t", plan_json='{"version": 9}'))
    assert "uploaded plan: version" in codec.decode(PlanAck, desk.take(bad, None)[0]).reason


def test_the_plan_is_handed_to_a_returning_peer_with_what_is_captured_and_started():
    """What the handing agent knows is captured goes with the plan: the returning agent's
    mates may have restarted too, and their histories begin at their own restart."""
    peer = Peer()
    assert PlanDesk(1, "leader", (2,), KEYS, peer.request).hand_over(2, "m1", PLAN, {0, 2}, threading.Event())
    assert peer.asked[-2:] == [KEYS.plan(2), KEYS.command(2)]
    handed = codec.decode(MissionPlan, peer.payloads[-2])
    assert handed.mission_id == "m1" and sorted(handed.captured.tolist()) == [0, 2]
    returning = PlanDesk(2, "follower", (1,), KEYS, Peer().request)
    assert returning.take(peer.payloads[-2], None)[1].captured == {0, 2}


def test_a_peer_that_keeps_refusing_is_given_up_on():
    peer = Peer(accepts=False)
    assert not PlanDesk(1, "leader", (2,), KEYS, peer.request).hand_over(2, "m1", PLAN, set(), threading.Event(),
                                                                        retry_s=0.0)
    assert peer.asked.count(KEYS.plan(2)) == 10 and KEYS.command(2) not in peer.asked


def test_a_plan_that_leaves_the_fence_is_refused_by_the_agent():
    from dataclasses import replace
    fenced = replace(PLAN, fence_m=10.0)
    desk = PlanDesk(1, "leader", (2,), KEYS, Peer().request)
    ack = codec.decode(PlanAck, desk.take(upload(plan=fenced), None)[0])
    assert not ack.accepted and "fence: constellation" in ack.reason and "beyond the plan's fence of 10 m" in ack.reason
    far_home = PlanDesk(1, "leader", (2,), KEYS, Peer().request, home_ne=lambda origin: np.array([500.0, 0.0]))
    ack = codec.decode(PlanAck, far_home.take(upload(plan=PLAN), None)[0])
    assert not ack.accepted and "from this UAV's home" in ack.reason, "measured from where the UAV really is"
    assert codec.decode(PlanAck, PlanDesk(1, "leader", (2,), KEYS, Peer().request).take(upload(), None)[0]).accepted


def test_a_restarted_agent_goes_on_after_what_the_ground_stations_record_holds():
    desk = PlanDesk(1, "leader", (2,), KEYS, Peer(captured=(1,)).request)
    held = codec.encode(MissionPlan(mission_id="m1", fleet="t", plan_json=PLAN.to_json(), captured=np.array([3.0])))
    ack, taken = desk.take(held, None)
    assert codec.decode(PlanAck, ack).accepted and taken.captured == {1, 3}, "the record's and the team mate's"
