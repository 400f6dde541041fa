"""The ground crew of a simulated mission with sorties: when a team is home and landed,
its batteries are swapped after the plan's ``swap_s`` (simulated time) and its next
sortie started, so that a multi-sortie mission runs with one command (mc-demo).

Events and status arrive on the bus thread and are only noted; :meth:`BatteryCrew.work`
does the swapping and starting from the caller's thread.
"""
from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, field

from protocol.messages import AgentStatus, EventKind, MissionEvent, Phase
from protocol.plan import Plan

log = logging.getLogger(__name__)
STALE_STATUS_S = 5.0           # a status this soon after a start may still say "landed"
FRUITLESS_SORTIES = 2          # sorties in a row that captured nothing: the team is not started again


@dataclass
class _TeamGround:
    landed: dict[int, float] = field(default_factory=dict)   # UAV -> when it said its sortie ended
    captured: set[int] = field(default_factory=set)
    captured_at_start: int = 0          # of them, those captured when its sortie began
    fruitless: int = 0                  # its sorties in a row that captured nothing


class BatteryCrew:
    def __init__(self, gs, plan: Plan, mission_id: str, say=print) -> None:
        self.gs, self.plan, self.mission_id, self.say = gs, plan, mission_id, say
        self.swap_s = plan.battery.swap_s if plan.battery is not None else 0.0
        self.teams = {t.id: _TeamGround() for t in plan.teams}
        self.now_s = 0.0
        self.swaps = 0
        self.started_s: dict[int, float] = {}        # team -> when this crew last started it
        self.given_up: dict[int, str] = {}          # team -> why it is not started again
        self._lock = threading.Lock()

    def on_event(self, e: MissionEvent) -> None:
        if e.mission_id != self.mission_id or e.kind not in (EventKind.SORTIE_COMPLETE, EventKind.CAPTURE):
            return
        team, member = self.plan.team_of(e.uav_id)
        with self._lock:
            if e.kind == EventKind.CAPTURE and member == 0:
                self.teams[team.id].captured.add(e.constellation)
            elif e.kind == EventKind.SORTIE_COMPLETE:
                self.teams[team.id].landed[e.uav_id] = e.t_s

    def on_status(self, s: AgentStatus) -> None:
        """The clock; and a UAV landed between sorties whose event this crew missed (it
        started after it, or the link was down), once its team's last start is well past."""
        self.now_s = max(self.now_s, s.t_s)
        if s.mission_id != self.mission_id or s.uav_id not in self.plan.uavs:
            return
        team, _ = self.plan.team_of(s.uav_id)
        with self._lock:
            ground = self.teams[team.id]
            landed = ground.landed
            down = s.phase == Phase.LANDED or (s.phase == Phase.PLANNED and ground.captured)   # PLANNED: uploaded again
            if down and s.t_s > self.started_s.get(team.id, -1.0) + STALE_STATUS_S:
                landed.setdefault(s.uav_id, s.t_s)
            elif not down and s.t_s > landed.get(s.uav_id, s.t_s) + STALE_STATUS_S:
                del landed[s.uav_id]                   # it took off again: someone else started it

    def restore(self, held) -> None:
        """What the mission's record holds captured (a crew started after the mission)."""
        with self._lock:
            for t in self.plan.teams:
                ground = self.teams[t.id]
                ground.captured |= {c for c in held if c in t.order}
                ground.captured_at_start = len(ground.captured)

    def due(self) -> list[int]:
        """The teams whose every UAV is home and landed, and whose swap time is over."""
        with self._lock:
            return [t.id for t in self.plan.teams if len(self.teams[t.id].landed) == len(t.uavs)
                    and len(self.teams[t.id].captured) < len(t.order) and t.id not in self.given_up
                    and self.now_s >= max(self.teams[t.id].landed.values()) + self.swap_s]

    def work(self) -> None:
        """Swap and start every team that is due (zenoh queries: not from the bus thread);
        a team whose last sorties captured nothing is given up instead (``given_up``)."""
        for tid in self.due():
            team = self.plan.teams[tid]
            with self._lock:
                ground = self.teams[tid]
                ground.landed.clear()
                if self._fruitless(tid):
                    continue
                ground.captured_at_start = len(ground.captured)
                self.started_s[tid] = self.now_s
            self.gs.swap_batteries(list(team.uavs))
            self.gs.command("start", self.mission_id, list(team.uavs))
            self.swaps += 1
            self.say(f"  t={self.now_s:7.2f} s  team {tid}: batteries swapped, next sortie started", flush=True)

    def done(self) -> bool:
        """Every team has captured its share or is given up."""
        with self._lock:
            return all(len(self.teams[t.id].captured) >= len(t.order) or t.id in self.given_up
                       for t in self.plan.teams)

    def _fruitless(self, tid: int) -> bool:
        """Count a sortie that captured nothing; after FRUITLESS_SORTIES in a row the team is
        given up: its next constellation is out of a pack's reach in these conditions."""
        ground = self.teams[tid]
        ground.fruitless = ground.fruitless + 1 if len(ground.captured) == ground.captured_at_start else 0
        if ground.fruitless < FRUITLESS_SORTIES:
            return False
        team = self.plan.teams[tid]
        left = next(c for c in team.order if c not in ground.captured)
        self.given_up[tid] = (f"team {tid}: {ground.fruitless} sorties in a row captured nothing (constellation "
                              f"{left} is out of a pack's reach in this wind or on these packs): not started again")
        log.warning(self.given_up[tid])
        self.say(f"  t={self.now_s:7.2f} s  {self.given_up[tid]}", flush=True)
        return True
