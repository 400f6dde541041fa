"""A run's flights and batteries, from the simulator's truth (truth.csv, battery.csv).

A flight is a leader's time off the ground; each is judged by its captures and by the
team's lowest battery at its landing. The time between a sortie's last capture and the
team back at the flight altitude on the next one (the flight home, landing, swap and
climb) is not formation flying: :func:`working_mask` leaves it out of the formation
and overlap figures.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.plan import Plan

AIRBORNE_M = 0.5               # above its pad by this much: in the air
DISARMED_S = 5.0               # a vehicle is disarmed this soon after its touchdown (PX4: COM_DISARM_LAND 2 s)
ARMED_S = 15.0                 # ... and armed at most this long before it leaves the ground


@dataclass(frozen=True)
class Flight:
    team: int
    index: int
    takeoff_s: float
    landing_s: float
    captures: tuple[int, ...]
    battery_at_landing_pct: float      # the team's lowest
    battery_used_pct: float            # the team's hungriest, armed to disarmed (as the plan counts a sortie)

    def to_doc(self) -> dict:
        return {"team": self.team, "flight": self.index + 1, "takeoff_s": round(self.takeoff_s, 2),
                "landing_s": round(self.landing_s, 2), "time_s": round(self.landing_s - self.takeoff_s, 2),
                "captures": list(self.captures), "battery_at_landing_pct": _r(self.battery_at_landing_pct),
                "battery_used_pct": _r(self.battery_used_pct)}


def _r(x: float) -> float | None:
    return None if math.isnan(x) else round(float(x), 2)


def airborne_spans(t: np.ndarray, down_m: np.ndarray) -> list[tuple[float, float]]:
    """(take-off, landing) times of each stretch off the ground."""
    up = down_m < down_m.max() - AIRBORNE_M if len(down_m) else np.zeros(0, bool)
    edges = np.flatnonzero(np.diff(up.astype(int)))
    spans, start = [], float(t[0]) if len(up) and up[0] else None
    for i in edges:
        if up[i + 1]:
            start = float(t[i + 1])
        elif start is not None:
            spans.append((start, float(t[i + 1])))
            start = None
    if start is not None:
        spans.append((start, float(t[-1])))
    return spans


def battery_at(battery: dict, uav: int, t_s: float) -> float:
    """A UAV's remaining charge (%) at ``t_s`` (NaN without battery.csv)."""
    if not len(battery.get("t_s", [])):
        return math.nan
    sel = battery["uav"] == uav
    return float(np.interp(t_s, battery["t_s"][sel], battery["remaining_pct"][sel])) if sel.any() else math.nan


def drained_pct(battery: dict, uav: int, t0_s: float, t1_s: float) -> float:
    """A UAV's charge drawn between ``t0_s`` and ``t1_s`` (% of a full pack; NaN without
    battery.csv): its samples' drops, each weighed by its share of the span. A swap, the
    one rise, counts nothing, so a span may begin before it."""
    if not len(battery.get("t_s", [])) or not (sel := battery["uav"] == uav).any():
        return math.nan
    t, pct = battery["t_s"][sel], battery["remaining_pct"][sel]
    inside = np.clip(np.minimum(t[1:], t1_s) - np.maximum(t[:-1], t0_s), 0.0, None) / np.maximum(np.diff(t), 1e-9)
    return float(np.sum(np.maximum(pct[:-1] - pct[1:], 0.0) * inside))


def flights(plan: Plan, every: dict, verdicts: list, battery: dict) -> list[Flight]:
    out = []
    for ti, team in enumerate(plan.teams):
        lead = every[team.uavs[0]]
        caps = [(v.t_s, v.constellation) for v in verdicts if v.team == ti and not math.isnan(v.t_s)]
        for k, (up, down) in enumerate(airborne_spans(lead.t, lead.pos[:, 2])):
            mine = tuple(c for t, c in sorted(caps) if up <= t <= down)
            low = min((battery_at(battery, u, down) for u in team.uavs), default=math.nan)
            used = max((drained_pct(battery, u, up - ARMED_S, down + DISARMED_S) for u in team.uavs), default=math.nan)
            out.append(Flight(ti, k, up, down, mine, low, used))
    return out


def working_mask(plan: Plan, team_index: int, lead, verdicts: list) -> np.ndarray:
    """Times the team flies its sortie in formation: all, less each stretch from a
    sortie's last capture until its leader is back at the next sortie's take-off altitude."""
    team, t = plan.teams[team_index], lead.t
    mask = np.ones(len(t), bool)
    if not team.sorties:
        return mask
    on_ground = lead.pos[:, 2] > lead.pos[:, 2].max() - AIRBORNE_M
    for v in verdicts:
        if v.team != team_index or math.isnan(v.t_s) or v.constellation not in team.sortie_ends:
            continue
        i = team.sortie_of(v.constellation)
        nxt = team.sorties[i + 1][0] if i + 1 < len(team.sorties) else v.constellation
        at_alt = np.abs(lead.pos[:, 2] + plan.cruise_altitude_m(nxt)) < 1.0
        after = t > v.t_s
        landed = np.flatnonzero(after & on_ground)
        back = np.flatnonzero((t > t[landed[0]]) & at_alt) if len(landed) else np.zeros(0, int)
        until = t[back[0]] if len(back) else math.inf
        mask[after & (t < until)] = False
    return mask


def battery_summary(plan: Plan, battery: dict, found: list[Flight], every: dict) -> dict:
    """Each UAV's lowest charge in flight (its own take-offs to DISARMED_S after each
    touchdown, by truth: a pack waiting on the ground for its swap still feeds the
    avionics, but it flies no more), the reserve, and every flight."""
    lows = {}
    for u in plan.uavs:
        sel = battery["uav"] == u if len(battery.get("t_s", [])) else np.zeros(0, bool)
        spans = airborne_spans(every[u].t, every[u].pos[:, 2]) if u in every else []
        if spans and sel.any():
            t = battery["t_s"]
            sel = sel & np.any([(t >= up) & (t <= down + DISARMED_S) for up, down in spans], axis=0)
        lows[str(u)] = round(float(battery["remaining_pct"][sel].min()), 2) if sel.any() else None
    reserve = 100.0 * plan.battery.reserve if plan.battery is not None else None
    known = [v for v in lows.values() if v is not None]
    return {"battery_min_pct": lows, "battery_reserve_pct": reserve,
            "battery_above_reserve": (min(known) >= reserve) if known and reserve is not None else None,
            "flights": [f.to_doc() for f in found]}
