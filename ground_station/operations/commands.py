"""Ground-station operations over zenoh: upload a plan to the agents, command the
mission (start, pause, resume, abort), follow its events and the agents' status."""
from __future__ import annotations

import logging
import threading
import time
import uuid
from dataclasses import dataclass
from typing import Callable

import numpy as np

from protocol import codec
from protocol.errors import LinkError, ProtocolError
from protocol.keys import Keys
from protocol.messages import AgentStatus, CommandAck, MissionCommand, MissionEvent, MissionPlan, PlanAck

from protocol.plan import Plan

log = logging.getLogger(__name__)


def plan_agents(plan: Plan) -> list[int]:
    """The UAV ids a plan names, leaders first within each team."""
    return list(plan.uavs)


def new_mission_id(plan: Plan) -> str:
    return f"{plan.scene}-{uuid.uuid4().hex[:8]}"


@dataclass
class GroundStation:
    bus: object
    keys: Keys

    def _ask(self, key: str, payload: bytes, cls, timeout_s: float):
        for reply in self.bus.request(key, payload, timeout_s):
            try:
                return codec.decode(cls, reply)
            except ProtocolError as exc:
                log.warning("bad reply on %s: %s", key, exc)
        return None

    def _answers(self, agents: list[int], key_of, payload: bytes, cls, what: str,
                 timeout_s: float) -> tuple[dict, list[str], list[str]]:
        """Ask every agent: the acknowledgements by id, who did not answer, who refused (and why)."""
        acks, silent, refused = {}, [], []
        for uav in agents:
            ack = self._ask(key_of(uav), payload, cls, timeout_s)
            if ack is None:
                silent.append(f"agent {uav} did not answer within {timeout_s:g} s")
            elif not ack.accepted:
                refused.append(f"agent {uav} refused {what}: {ack.reason}")
            else:
                acks[uav] = ack
        return acks, silent, refused

    def _ask_each(self, agents: list[int], key_of, payload: bytes, cls, what: str, timeout_s: float) -> dict:
        """Ask every agent; raise LinkError naming each that did not answer or refused."""
        acks, silent, refused = self._answers(agents, key_of, payload, cls, what, timeout_s)
        if silent or refused:
            raise LinkError(f"{what} failed: " + "; ".join(silent + refused))
        return acks

    def upload(self, plan: Plan, mission_id: str, timeout_s: float = 5.0,
               captured: frozenset[int] | set[int] = frozenset()) -> dict[int, PlanAck]:
        """Send the plan to every agent it names and collect their acknowledgements,
        waiting up to ``timeout_s`` for agents still starting (LinkError naming each that
        never came, did not answer or refused). ``captured``: what the record holds of
        this mission id (agents go on after it)."""
        deadline = time.monotonic() + timeout_s
        agents = plan_agents(plan)
        self.wait_for_agents(agents, timeout_s)
        msg = codec.encode(MissionPlan(mission_id=mission_id, fleet=self.keys.fleet, plan_json=plan.to_json(),
                                       captured=np.array(sorted(captured), float)))
        acks: dict[int, PlanAck] = {}
        while True:                          # an agent alive may take a moment to answer its first query
            wait = min(max(deadline - time.monotonic(), 0.5), 2.0)
            got, silent, refused = self._answers([u for u in agents if u not in acks], self.keys.plan, msg,
                                                 PlanAck, "the plan", wait)
            acks.update(got)
            if refused or (silent and time.monotonic() >= deadline):
                raise LinkError("the plan failed: " + "; ".join(silent + refused))
            if not silent:
                return acks

    def wait_for_agents(self, uavs: list[int], timeout_s: float) -> None:
        """Until every agent of ``uavs`` is alive on the bus; LinkError naming those that never came."""
        alive: set[int] = set()
        all_up = threading.Event()

        def seen(key: str, up: bool) -> None:
            ident = Keys.alive_id(key)[1]
            if ident.isdigit():
                (alive.add if up else alive.discard)(int(ident))
            if set(uavs) <= alive:
                all_up.set()
        stop = self.bus.watch_liveliness(self.keys.alive("agent", "*"), seen)
        try:
            all_up.wait(timeout_s)
        finally:
            stop()
        missing = sorted(set(uavs) - alive)
        if missing:
            who = "agent" + "s" * (len(missing) > 1) + " " + ", ".join(map(str, missing))
            raise LinkError(f"{who} never came within {timeout_s:g} s: is mc-agent --id N running, on this "
                            f"fleet ({self.keys.fleet}) and router?")

    def swap_batteries(self, uavs: list[int], timeout_s: float = 3.0) -> None:
        """The operator's battery swap on each simulated vehicle (only on the ground, disarmed);
        LinkError naming each that refused or did not answer."""
        from protocol.messages import BatterySwapAck
        problems = []
        for uav in uavs:
            ack = self._ask(self.keys.battery_swap(uav), b"", BatterySwapAck, timeout_s)
            if ack is None or not ack.accepted:
                problems.append(f"vehicle {uav}: " + (ack.reason if ack else f"no answer within {timeout_s:g} s"))
        if problems:
            raise LinkError("battery swap failed: " + "; ".join(problems))

    def command(self, command: str, mission_id: str, agents: list[int], timeout_s: float = 3.0) -> dict[int, CommandAck]:
        msg = codec.encode(MissionCommand(mission_id=mission_id, command=command))
        return self._ask_each(agents, self.keys.command, msg, CommandAck, command, timeout_s)

    def catch_up(self, on_event: Callable[[MissionEvent], None], timeout_s: float = 2.0) -> int:
        """Hand the agents' event histories to ``on_event`` on the bus thread, oldest
        first (what happened while this ground station was not listening); the count."""
        events = []
        for payload in self.bus.request(self.keys.history("*"), b"", timeout_s):
            try:
                events.append(codec.decode(MissionEvent, payload))
            except ProtocolError as exc:
                log.warning("dropped a history reply: %s", exc)
        for e in sorted(events, key=lambda e: e.t_s):
            self.bus.call_soon(lambda e=e: on_event(e))
        return len(events)

    def follow(self, on_event: Callable[[MissionEvent], None],
               on_status: Callable[[AgentStatus], None] | None = None) -> None:
        self.bus.subscribe(self.keys.events, MissionEvent, on_event)
        self.catch_up(on_event)
        if on_status is not None:
            self.bus.subscribe(self.keys.status("*"), AgentStatus, on_status)
