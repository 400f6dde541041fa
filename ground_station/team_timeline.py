"""Every UAV's planned position over the mission, and the separation between teams.

Each team's timeline, by the plan's own time model: at t = 0 every UAV at its start at
the flight altitude; for each constellation, the leg's wait, the leg as the agents fly
it (:class:`protocol.transition.Transition`), then the hold and capture. A team that is
done stays where it captured last. Where two UAVs of different teams come closer than
the separation, the team that arrived later waits longer before the leg that brought
it, until no two do.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.errors import PlanningError
from protocol.plan import Constellation, TransitionLimits
from protocol.transition import Transition

SAMPLE_S = 0.5
CAPTURE_S = 3.0                 # a constellation's hold and capture: the 2 s hold, settling and the lead
WAIT_STEP_S = 2.0
MAX_ROUNDS = 300


@dataclass(frozen=True)
class TeamTrack:
    """One team's planned motion: its UAVs' positions (N, k, 2) at times (N,), and when
    each step's leg began and its hold ended."""
    t_s: np.ndarray
    pos: np.ndarray
    leg_start_s: tuple[float, ...]
    done_s: tuple[float, ...]

    @property
    def end_s(self) -> float:
        return self.done_s[-1] if self.done_s else 0.0

    def at(self, t: np.ndarray) -> np.ndarray:
        """Positions (len(t), k, 2) at times ``t`` (after the end: where it stopped)."""
        flat = self.pos.reshape(len(self.t_s), -1)
        return np.column_stack([np.interp(t, self.t_s, flat[:, i]) for i in range(flat.shape[1])]).reshape(
            len(t), *self.pos.shape[1:])

    def step_at(self, t: float) -> int:
        """The step whose leg or hold is under way at ``t`` (-1: before the first leg)."""
        return int(np.searchsorted(np.asarray(self.leg_start_s), t, side="right")) - 1


def team_track(start_ne, steps: list[Constellation], limits: TransitionLimits, waits: dict[int, float],
               capture_s: float = CAPTURE_S) -> TeamTrack:
    start = np.asarray(start_ne, float)
    times, rows, starts, done = [0.0], [start], [], []
    lead, offs, yaws, t = start[0], start[1:] - start[0], (0.0,) * len(start), 0.0
    for c in steps:
        t += waits.get(c.id, 0.0)
        pts = np.array([p.ne for p in c.poses])
        to_yaws = tuple(math.radians(p.yaw_deg) for p in c.poses)
        leg = Transition.plan(t, lead, pts[0], offs, pts[1:] - pts[0], yaws, to_yaws, limits.speed_m_s,
                              limits.accel_m_s2, limits.yaw_rate_rad_s)
        starts.append(t)
        ts = t + np.append(np.arange(0.0, leg.duration_s, SAMPLE_S), leg.duration_s)
        r = leg.sample(ts)
        times.extend(ts)
        rows.extend(np.concatenate([r["pos"][:, None], r["pos"][:, None] + r["offsets"]], axis=1))
        t += leg.duration_s + capture_s
        times.append(t)
        rows.append(pts)
        done.append(t)
        lead, offs, yaws = pts[0], pts[1:] - pts[0], to_yaws
    return TeamTrack(np.array(times), np.array(rows), tuple(starts), tuple(done))


@dataclass(frozen=True)
class Closest:
    distance_m: float
    t_s: float
    teams: tuple[int, int]


def cross_team_distances(tracks: list[TeamTrack], dt_s: float = SAMPLE_S) -> tuple[np.ndarray, dict]:
    """Times over the mission and, per pair of teams (a, b), the least distance between
    their UAVs at each."""
    t = np.arange(0.0, max(tr.end_s for tr in tracks) + dt_s, dt_s)
    at = [tr.at(t) for tr in tracks]
    return t, {(a, b): np.linalg.norm(at[a][:, :, None] - at[b][:, None], axis=-1).min(axis=(1, 2))
               for a in range(len(tracks)) for b in range(a + 1, len(tracks))}


def closest_approach(tracks: list[TeamTrack]) -> Closest:
    """The least distance between UAVs of different teams over the mission."""
    t, pairs = cross_team_distances(tracks)
    return min((Closest(float(d.min()), float(t[int(np.argmin(d))]), ab) for ab, d in pairs.items()),
               key=lambda c: c.distance_m, default=Closest(math.inf, 0.0, (0, 0)))


def first_conflict(tracks: list[TeamTrack], separation_m: float) -> Closest | None:
    """The earliest instant two UAVs of different teams are closer than ``separation_m``."""
    t, pairs = cross_team_distances(tracks)
    hits = [Closest(float(d[i]), float(t[i]), ab) for ab, d in pairs.items()
            for i in np.flatnonzero(d < separation_m)[:1]]
    return min(hits, key=lambda c: c.t_s, default=None)


def separate(starts: list, steps: list[list[Constellation]], limits: TransitionLimits, separation_m: float,
             capture_s: float = CAPTURE_S) -> tuple[list[dict[int, float]], list[TeamTrack]]:
    """Waits before legs (per team, constellation id -> seconds) that keep every two UAVs
    of different teams ``separation_m`` apart along the planned timeline."""
    waits: list[dict[int, float]] = [{} for _ in steps]
    tracks = [team_track(s, st, limits, w, capture_s) for s, st, w in zip(starts, steps, waits)]
    for _ in range(MAX_ROUNDS):
        c = first_conflict(tracks, separation_m)
        if c is None:
            return waits, tracks
        late = _later_arrival(tracks, c)
        step = tracks[late].step_at(c.t_s)
        if step < 0:
            a, b = c.teams
            raise PlanningError(f"teams {a} and {b} start {c.distance_m:.1f} m apart, closer than the "
                                f"separation of {separation_m:g} m: move their starts apart")
        cid = steps[late][step].id
        waits[late][cid] = waits[late].get(cid, 0.0) + WAIT_STEP_S
        tracks[late] = team_track(starts[late], steps[late], limits, waits[late], capture_s)
    c = first_conflict(tracks, separation_m)
    raise PlanningError(f"teams {c.teams[0]} and {c.teams[1]} come {c.distance_m:.1f} m close at t = {c.t_s:.0f} s "
                        f"and waiting does not part them: give a smaller min_team_separation_m or other starts")


def _later_arrival(tracks: list[TeamTrack], c: Closest) -> int:
    """Of the two teams in conflict, the one whose current leg began later."""
    a, b = c.teams
    began = [tracks[i].leg_start_s[tracks[i].step_at(c.t_s)] if tracks[i].step_at(c.t_s) >= 0 else -1.0
             for i in (a, b)]
    return a if began[0] > began[1] else b
