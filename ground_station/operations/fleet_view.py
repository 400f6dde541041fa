"""What the live view shows, as plain data: every UAV's last state and status, each
team's progress and time left, the mission's state and its recent events.

:class:`FleetView` is fed from the bus (any thread) and read by the server at its push
rate; :meth:`FleetView.snapshot` is one JSON-ready frame of the page.
"""
from __future__ import annotations

import json
import math
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from protocol.messages import AgentStatus, MissionEvent, UavState
from protocol.plan import Plan

from ..planning.team_timeline import capture_s
from .record import MissionRecord

STALE_AFTER_S = 1.0          # no message from the fleet for this long: the link is stale
EVENTS_KEPT = 200
MISSION_REFRESH_S = 1.0
FAILED_COVERAGE = 0.5


@dataclass(frozen=True)
class UavSeen:
    """One UAV as last heard: its state (every control step) and status (about 2 Hz)."""
    state: UavState | None = None
    status: AgentStatus | None = None
    state_wall_s: float = 0.0


def time_left_s(plan: Plan, held: frozenset[int]) -> dict[int, float]:
    """Each team's planned time for what it has not captured: its legs, waits and holds."""
    legs = {leg.to: leg for leg in plan.legs}
    out = {}
    for team in plan.teams:
        rest = [c for c in team.order if c not in held]
        out[team.id] = sum((legs[c].duration_s + legs[c].wait_s) if c in legs else 0.0 for c in rest) + \
            capture_s(plan.capture) * len(rest)
    return out


def failed_walls(folder: Path) -> list[int]:
    """The constellations whose images the run folder's assessment (quality.json) could
    not turn into their wall: no match, or under ``FAILED_COVERAGE`` of it."""
    try:
        walls = json.loads((folder / "quality.json").read_text())["walls"]
        return sorted(int(w["constellation"]) for w in walls
                      if w.get("reason") or float(w.get("coverage", 1.0)) < FAILED_COVERAGE)
    except (OSError, ValueError, KeyError, TypeError):
        return []                        # not assessed (yet), or not a file this version reads


def _uav_doc(uav: int, seen: UavSeen, team: int | None, now: float) -> dict:
    s, st = seen.state, seen.status
    doc = {"id": uav, "team": team, "role": st.role.value if st else ("leader" if team is None else None),
           "age_s": round(now - seen.state_wall_s, 2) if s else None}
    if s is not None:
        doc.update(t_s=s.t_s, north_m=round(s.north_m, 3), east_m=round(s.east_m, 3),
                   alt_m=round(-s.down_m, 2), heading_deg=round(s.yaw_deg % 360.0, 1),
                   speed_m_s=round(math.hypot(s.vn_m_s, s.ve_m_s), 2), phase=s.phase.value,
                   battery_pct=round(s.battery_pct, 1), battery_low=s.battery_low,
                   localization=s.localization.value)
    if st is not None:
        doc.update(role=st.role.value, link_ok=st.link_ok, peer_ok=st.peer_ok,
                   formation_error_m=round(st.formation_error_m, 3), sortie=st.sortie)
    return doc


def _separations(uavs: list[dict], limit_m: float | None) -> None:
    """Each UAV's distance to the nearest UAV of another team, and whether it holds."""
    for u in uavs:
        others = [math.hypot(u["north_m"] - v["north_m"], u["east_m"] - v["east_m"]) for v in uavs
                  if v["team"] != u["team"] and "north_m" in v and "north_m" in u]
        if others and limit_m is not None:
            u["separation_m"] = round(min(others), 1)
            u["separation_ok"] = min(others) >= limit_m - 1.0


def _geodetic(uavs: list[dict], origin) -> None:
    """Latitude and longitude beside north and east, for a map in WGS84."""
    from protocol.geodesy import to_geodetic
    placed = [u for u in uavs if "north_m" in u]
    if not placed:
        return
    lat, lon, _ = to_geodetic(origin, np.array([u["north_m"] for u in placed]),
                              np.array([u["east_m"] for u in placed]))
    for u, a, o in zip(placed, np.atleast_1d(lat), np.atleast_1d(lon)):
        u["lat_deg"], u["lon_deg"] = round(float(a), 8), round(float(o), 8)


class FleetView:
    """The fleet as the ground station hears it; thread-safe."""

    def __init__(self, record: MissionRecord, clock: Callable[[], float] = time.monotonic,
                 records: bool = True) -> None:
        self.record = record
        self.records = records          # False: someone else writes what the bus says into the record
        self._clock = clock
        self._lock = threading.Lock()
        self._seen: dict[int, UavSeen] = {}
        self._events: deque[dict] = deque(maxlen=EVENTS_KEPT)
        self._event_seq = 0
        self._heard_s = -math.inf
        self._mission: dict = {}
        self._mission_at = -math.inf
        self._recorded_events()

    def _recorded_events(self) -> None:
        """The latest mission's events from the record, for a page opened mid-mission."""
        m = self.record.latest_mission()
        for t, uav, kind, _step, constellation, detail in (self.record.events(m.id)[-EVENTS_KEPT:] if m else []):
            self.note(kind, detail or "", uav=uav, t_s=t, constellation=constellation)

    # ------------------------------------------------------------ from the bus
    def on_state(self, s: UavState) -> None:
        with self._lock:
            seen = self._seen.get(s.uav_id, UavSeen())
            self._seen[s.uav_id] = UavSeen(s, seen.status, self._clock())
            self._heard_s = self._clock()

    def on_status(self, s: AgentStatus) -> None:
        if self.records:
            self.record.add_status(s)
        with self._lock:
            seen = self._seen.get(s.uav_id, UavSeen())
            self._seen[s.uav_id] = UavSeen(seen.state, s, seen.state_wall_s)
            self._heard_s = self._clock()

    def on_event(self, e: MissionEvent) -> None:
        if self.records:
            self.record.add_event(e)
        self.note(e.kind.value, e.detail, uav=e.uav_id, t_s=e.t_s, constellation=e.constellation)
        self._mission_at = -math.inf

    def note(self, kind: str, detail: str, **extra) -> None:
        """An event for the page's log (the fleet's, or an operator's action)."""
        with self._lock:
            self._event_seq += 1
            self._events.append({"seq": self._event_seq, "kind": kind, "detail": detail, **extra})

    def mission_changed(self) -> None:
        self._mission_at = -math.inf

    # ------------------------------------------------------------ to the page
    def latest_t_s(self) -> float | None:
        """The fleet's clock as last heard (the newest state's time)."""
        with self._lock:
            times = [s.state.t_s for s in self._seen.values() if s.state is not None]
        return max(times, default=None)

    def link(self) -> str:
        return "ok" if self._clock() - self._heard_s <= STALE_AFTER_S else "stale"

    def _mission_doc(self) -> dict:
        now = self._clock()
        if now - self._mission_at < MISSION_REFRESH_S:
            return self._mission
        m = self.record.latest_mission()
        doc: dict = {"id": None, "state": "none"}
        if m is not None:
            plan = self.record.plan(m.id)
            held = self.record.held(m.id)
            doc = {"id": m.id, "scene": m.scene, "state": m.state, "captured": sorted(held),
                   "constellations": m.steps_total, "failed": failed_walls(self.record.path.parent)}
            if plan is not None:
                left = time_left_s(plan, held)
                doc["teams"] = [{"id": t.id, "uavs": list(t.uavs), "captured": sum(1 for c in t.order if c in held),
                                 "constellations": len(t.order), "time_left_s": round(left[t.id], 1)}
                                for t in plan.teams]
                doc["time_left_s"] = round(max(left.values(), default=0.0), 1)
        self._mission, self._mission_at = doc, now
        return doc

    def snapshot(self, after_event: int = 0) -> dict:
        """One frame of the page; ``after_event``: the last event sequence it has."""
        mission = self._mission_doc()
        plan = self.record.plan(mission["id"]) if mission.get("id") else None
        team_of = {u: t.id for t in plan.teams for u in t.uavs} if plan is not None else {}
        now = self._clock()
        with self._lock:
            seen = dict(self._seen)
            events = [e for e in self._events if e["seq"] > after_event]
        ids = sorted(set(seen) | set(team_of))
        uavs = [_uav_doc(u, seen.get(u, UavSeen()), team_of.get(u), now) for u in ids]
        if plan is not None and len(plan.teams) > 1:
            _separations(uavs, plan.min_team_separation_m)
        if plan is not None and plan.origin is not None:
            _geodetic(uavs, plan.origin)
        return {"link": self.link(), "wall_s": time.time(), "mission": mission, "uavs": uavs, "events": events}
