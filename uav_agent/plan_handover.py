"""Plans arriving at an agent and handed between peers.

The ground station uploads a plan to every agent; an agent takes it only if it names
this UAV in this role in a team with these team mates, and takes the same mission id
once (an upload after an outage is acknowledged, not restarted). An agent that
restarts mid-mission learns what is already captured from the upload (the ground
station's record) and from its team mates' event histories; an agent whose team mate
comes back mid-mission hands it the plan, what it knows to be captured (its own captures
and what it learned when it took the plan: a history holds only the events since its
agent started) and the start.
"""
from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from protocol import codec
from protocol.errors import PlanError, ProtocolError
from protocol.keys import Keys
from protocol.messages import (Command, EventKind, MissionCommand, MissionEvent, MissionPlan, PlanAck, Phase,
                               Role)
from protocol.plan import Plan, parse_plan_text
from protocol.scene import Origin
from protocol.shell import VERSION

log = logging.getLogger(__name__)
Request = Callable[[str, bytes, float], list[bytes]]     # zenoh query: key, payload, timeout -> replies
HANDOVER_TRIES = 10


@dataclass(frozen=True)
class AcceptedPlan:
    mission_id: str
    plan: Plan
    captured: frozenset[int]        # constellations already captured in this mission (the ground station's
                                    # record and the team mates' histories)


def check_flyable(plan: Plan, uav_id: int, role: Role, peer_ids: tuple[int, ...], home_ne=None) -> None:
    """PlanError unless this agent can fly ``plan`` as ``role`` of ``uav_id`` with ``peer_ids``
    (a leader's followers, a follower's leader), and no pose of it is beyond the plan's
    fence from ``home_ne`` (its home; default the plan's start for it)."""
    team, member = plan.team_of(uav_id)
    planned_role = Role.LEADER if member == 0 else Role.FOLLOWER
    mates = team.uavs[1:] if member == 0 else team.uavs[:1]
    if planned_role != role or tuple(mates) != tuple(peer_ids):
        raise PlanError(f"uavs: the plan has {uav_id} as a {planned_role} in team {team.id} {list(team.uavs)} "
                        f"(leader first), this is the {role} agent {uav_id} with {list(peer_ids)}")
    if plan.fence_m is not None:
        farthest, cid = plan.farthest_from_start(uav_id, home_ne)
        if farthest > plan.fence_m:
            raise PlanError(f"fence: constellation {cid} is {farthest:.0f} m from this UAV's home, beyond the "
                            f"plan's fence of {plan.fence_m:.0f} m")


class PlanDesk:
    """Takes plans for one agent and hands them over to its peer."""

    def __init__(self, uav_id: int, role: Role, peer_ids: tuple[int, ...], keys: Keys, request: Request,
                 home_ne: Callable[[Origin | None], np.ndarray | None] = lambda origin: None) -> None:
        """``home_ne(origin)``: this UAV's home in the mission frame around ``origin`` (None:
        not known yet, the plan's start for it is taken)."""
        self.uav_id, self.role, self.peer_ids = uav_id, Role(role), tuple(peer_ids)
        self.keys, self.request, self.home_ne = keys, request, home_ne
        self.accepted_mission: str | None = None

    def take(self, payload: bytes, phase: Phase | None) -> tuple[bytes, AcceptedPlan | None]:
        """The acknowledgement to an upload and, for a new mission, the plan to fly.
        ``phase``: the current mission's phase (None: none)."""
        try:
            msg = codec.decode(MissionPlan, payload)
            plan = parse_plan_text(msg.plan_json, "uploaded plan")
            check_flyable(plan, self.uav_id, self.role, self.peer_ids, self.home_ne(plan.origin))
            accepted = None
            if msg.mission_id != self.accepted_mission:
                if phase is not None and phase not in (Phase.PLANNED, Phase.DONE, Phase.ABORTED):
                    raise PlanError(f"mission {self.accepted_mission} is flying ({phase})")
                self.accepted_mission = msg.mission_id
                held = {int(c) for c in msg.captured}
                accepted = AcceptedPlan(msg.mission_id, plan, frozenset(held | self.peer_captures(msg.mission_id)))
            return self._ack(msg.mission_id, True, ""), accepted
        except (ProtocolError, PlanError) as exc:
            log.warning("refused a plan: %s", exc)
            return self._ack("", False, str(exc)[:500]), None

    def _ack(self, mission_id: str, accepted: bool, reason: str) -> bytes:
        return codec.encode(PlanAck(uav_id=self.uav_id, mission_id=mission_id, accepted=accepted, reason=reason,
                                    role=self.role, software_version=VERSION))

    def peer_captures(self, mission_id: str) -> set[int]:
        """Constellations the team mates have captured in this mission (their event
        histories): non-empty when this agent restarts mid-mission."""
        done = set()
        for peer in self.peer_ids:
            for payload in self.request(self.keys.history(peer), b"", 1.0):
                try:
                    e = codec.decode(MissionEvent, payload)
                except ProtocolError:
                    continue
                if e.kind == EventKind.CAPTURE and e.mission_id == mission_id:
                    done.add(e.constellation)
        if done:
            log.info("team mates %s have captured %s of mission %s", list(self.peer_ids), sorted(done), mission_id)
        return done

    def hand_over(self, peer_id: int, mission_id: str, plan: Plan, captured: set[int], stop: threading.Event,
                  retry_s: float = 0.5) -> bool:
        """Team mate ``peer_id`` came (back) during the mission: hand it the plan and what
        is ``captured``, and start it; it adds the team's histories and joins in."""
        payload = codec.encode(MissionPlan(mission_id=mission_id, fleet=self.keys.fleet, plan_json=plan.to_json(),
                                           captured=np.array(sorted(captured), dtype=float)))
        for _ in range(HANDOVER_TRIES):
            if stop.is_set():
                return False
            acks = []
            for reply in self.request(self.keys.plan(peer_id), payload, 2.0):
                try:
                    acks.append(codec.decode(PlanAck, reply))
                except ProtocolError as exc:
                    log.warning("bad plan acknowledgement from agent %d: %s", peer_id, exc)
            if acks and acks[0].accepted:
                start = codec.encode(MissionCommand(mission_id=mission_id, command=Command.START))
                self.request(self.keys.command(peer_id), start, 2.0)
                log.info("agent %d rejoined mission %s", peer_id, mission_id)
                return True
            time.sleep(retry_s)
        log.warning("agent %d did not take the plan back", peer_id)
        return False
