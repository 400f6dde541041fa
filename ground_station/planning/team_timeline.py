"""Every UAV's planned position over the mission, and the separation between teams.

Each team's timeline, by the plan's own time model: at t = 0 every UAV at its start at
the flight altitude; for each constellation, the leg's wait, the leg as the agents fly
it (:class:`protocol.transition.Transition`), then the hold and capture. A team that is
done lands where it captured last and counts no more once down. With sorties, the leg
to a sortie's first constellation is the flight home, the time there (landing, swap,
the leg's wait, take-off) and the flight out; the last sortie ends with the flight home.
A team on its pads (swapping, or waiting out the wait before its sortie's first leg, as
the agents do) is no one's neighbour, nor is one waiting before the mission's first
leg, which the agents wait on the ground too. Where two UAVs of
different teams come closer than the separation, the team whose leg began later waits
before that leg until the other team has finished its current step, until no two do.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.errors import PlanningError
from protocol.plan import Constellation, TransitionLimits
from protocol.scene import Capture
from protocol.transition import Transition

SAMPLE_S = 0.5
HOLD_S = 2.0                    # the paper's hold before a capture
ARRIVAL_S = 1.0                 # coming to rest on the poses, and the capture's lead
CAPTURE_S = HOLD_S + ARRIVAL_S  # a constellation's hold and capture
WAIT_STEP_S = 2.0
LANDING_S = 60.0                # from the last capture to the ground (50 m at 1 m/s, and a margin)
MAX_ROUNDS = 200


def capture_s(capture: Capture) -> float:
    """What a constellation's capture costs on top of the legs: holding, or passing (as
    if at rest, where the team holds the settle: counted for every one)."""
    return ARRIVAL_S + capture.settle_s if capture.fly_through else CAPTURE_S


@dataclass(frozen=True)
class GroundTime:
    """A sortie's time between its flight home and the next one out."""
    landing_s: float = 0.0
    on_pads_s: float = 0.0             # the swap: on the ground
    takeoff_s: float = 0.0

    @property
    def total_s(self) -> float:
        return self.landing_s + self.on_pads_s + self.takeoff_s


@dataclass(frozen=True)
class TeamTrack:
    """One team's planned motion: its UAVs' positions (N, k, 2) at times (N,), and when
    each step's leg began and its hold ended."""
    t_s: np.ndarray
    pos: np.ndarray
    leg_start_s: tuple[float, ...]
    done_s: tuple[float, ...]
    home_s: float = 0.0                 # the flight home after the last capture (sorties)
    on_pads: tuple[tuple[float, float], ...] = ()    # (from, to) on the ground before a leg

    @property
    def end_s(self) -> float:
        """When its last capture is done, or it is home after the last sortie."""
        return (self.done_s[-1] if self.done_s else 0.0) + self.home_s

    def at(self, t: np.ndarray) -> np.ndarray:
        """Positions (len(t), k, 2) at times ``t``: where it stopped until it has landed,
        then NaN (on the ground, no one's neighbour)."""
        flat = self.pos.reshape(len(self.t_s), -1)
        out = np.column_stack([np.interp(t, self.t_s, flat[:, i]) for i in range(flat.shape[1])])
        t = np.asarray(t)
        down = t > self.end_s + LANDING_S
        for a, b in self.on_pads:
            down |= (t > a) & (t < b)
        out[down] = np.nan
        return out.reshape(len(t), *self.pos.shape[1:])

    def clear_s(self, step: int, t: float) -> float:
        """When this team, at ``step`` at ``t``, is out of anyone's way: that step done,
        or sooner on its pads (a leg into a sortie lands on the way: its swap and its
        flight out are no one's wait; a conflict there is resolved on its own)."""
        if step < 0:
            return 0.0
        done = self.done_s[step]
        return min((a for a, _ in self.on_pads if t <= a < done), default=done)

    def step_at(self, t: float) -> int:
        """The step whose leg or hold is under way at ``t`` (-1: before the first leg)."""
        return int(np.searchsorted(np.asarray(self.leg_start_s), t, side="right")) - 1


@dataclass(frozen=True)
class PlannedLeg:
    """One leg's motion from its start: times (n,), positions (n, k, 2), where it ends.
    A wait before the leg is spent at sample ``wait_at`` (0: where it starts; a sortie's
    first leg: on the pads after the swap, as the agents wait), ``landed_at`` the sample
    from which it is on its pads until then (None: never)."""
    cid: int
    t_s: np.ndarray
    pos: np.ndarray
    wait_at: int = 0
    landed_at: int | None = None


def _flown(cid: int, a: np.ndarray, b: np.ndarray, yaws_a, yaws_b, limits: TransitionLimits) -> PlannedLeg:
    """The formation from positions ``a`` (k, 2) to ``b``, rest to rest."""
    leg = Transition.plan(0.0, a[0], b[0], a[1:] - a[0], b[1:] - b[0], yaws_a, yaws_b, limits.speed_m_s,
                          limits.accel_m_s2, limits.yaw_rate_rad_s)
    ts = np.append(np.arange(0.0, leg.duration_s, SAMPLE_S), leg.duration_s)
    r = leg.sample(ts)
    return PlannedLeg(cid, ts, np.concatenate([r["pos"][:, None], r["pos"][:, None] + r["offsets"]], axis=1))


def _joined(first: PlannedLeg, ground: GroundTime, second: PlannedLeg) -> PlannedLeg:
    """Home, down, on the pads (swapped, then the wait), up and out again: one leg."""
    home, n = first.t_s[-1], len(first.t_s)
    t = np.concatenate([first.t_s, [home + ground.landing_s, home + ground.landing_s + ground.on_pads_s],
                        home + ground.total_s + second.t_s])
    pads = np.repeat(first.pos[-1:], 2, axis=0)
    return PlannedLeg(second.cid, t, np.concatenate([first.pos, pads, second.pos]), wait_at=n + 2, landed_at=n)


def team_legs(start_ne, steps: list[Constellation], limits: TransitionLimits, sortie_starts=frozenset(),
              ground: GroundTime = GroundTime()) -> list[PlannedLeg]:
    """Every leg of a team as the agents fly it, from rest to rest (waits only shift
    them). ``sortie_starts``: the constellations a sortie after the first begins with;
    ``ground``: the landing, swap and take-off between two sorties."""
    start = np.asarray(start_ne, float)
    rest = (0.0,) * len(start)                          # on the ground: facing north
    here, yaws, out = start, rest, []
    for c in steps:
        pts = np.array([p.ne for p in c.poses])
        to_yaws = tuple(math.radians(p.yaw_deg) for p in c.poses)
        if c.id in sortie_starts and out:
            out.append(_joined(_flown(c.id, here, start, yaws, rest, limits), ground,
                               _flown(c.id, start, pts, rest, to_yaws, limits)))
        else:
            out.append(_flown(c.id, here, pts, yaws, to_yaws, limits))
        here, yaws = pts, to_yaws
    return out


def home_leg(start_ne, steps: list[Constellation], limits: TransitionLimits) -> PlannedLeg:
    """The flight home after the last constellation."""
    last = steps[-1]
    start = np.asarray(start_ne, float)
    return _flown(-1, np.array([p.ne for p in last.poses]), start,
                  tuple(math.radians(p.yaw_deg) for p in last.poses), (0.0,) * len(start), limits)


def track_of(start_ne, legs: list[PlannedLeg], waits: dict[int, float], capture_s: float = CAPTURE_S,
             home: PlannedLeg | None = None) -> TeamTrack:
    """The team's timeline: each leg after its wait, then the hold and capture; then the
    flight ``home``, if any."""
    times, rows, starts, done, t = [np.zeros(1)], [np.asarray(start_ne, float)[None]], [], [], 0.0
    pads = []
    for i, leg in enumerate(legs):
        wait, h = waits.get(leg.cid, 0.0), leg.wait_at
        if leg.landed_at is not None:
            pads.append((t + leg.t_s[leg.landed_at], t + wait + leg.t_s[h - 1]))
        elif i == 0 and wait > 0:
            pads.append((0.0, wait))
        starts.append(t if h else t + wait)
        times += [t + leg.t_s[:h], t + wait + leg.t_s[h:]]
        rows += [leg.pos[:h], leg.pos[h:]]
        t += wait + leg.t_s[-1] + capture_s
        times.append(np.array([t]))
        rows.append(leg.pos[-1:])
        done.append(t)
    if home is not None and legs:
        times.append(t + home.t_s)
        rows.append(home.pos)
    return TeamTrack(np.concatenate(times), np.concatenate(rows), tuple(starts), tuple(done),
                     float(home.t_s[-1]) if home is not None and legs else 0.0, tuple(pads))


def team_track(start_ne, steps: list[Constellation], limits: TransitionLimits, waits: dict[int, float],
               capture_s: float = CAPTURE_S) -> TeamTrack:
    return track_of(start_ne, team_legs(start_ne, steps, limits), waits, capture_s)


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
    gap = lambda a, b: np.nan_to_num(np.linalg.norm(at[a][:, :, None] - at[b][:, None], axis=-1), nan=np.inf)
    return t, {(a, b): gap(a, b).min(axis=(1, 2)) for a in range(len(tracks)) for b in range(a + 1, len(tracks))}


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
             capture_s: float = CAPTURE_S, sortie_starts: list[frozenset] | None = None,
             ground: GroundTime = GroundTime()) -> tuple[list[dict[int, float]], list[TeamTrack], list[dict[int, tuple[int, int]]]]:
    """Waits before legs (per team, constellation id -> seconds) that keep every two UAVs
    of different teams ``separation_m`` apart along the planned timeline. At each
    conflict one of the two teams waits before its current leg until the other has
    finished its current step: the one whose wait puts the next conflict later (then
    the shorter makespan). Also, per team, what each wait is for: constellation id ->
    (the other team's index, the constellation it must have finished)."""
    cuts = sortie_starts if sortie_starts is not None else [None] * len(steps)
    legs = [team_legs(s, st, limits, cut or frozenset(), ground) for s, st, cut in zip(starts, steps, cuts)]
    homes = [home_leg(s, st, limits) if cut is not None and st else None for s, st, cut in zip(starts, steps, cuts)]
    waits: list[dict[int, float]] = [{} for _ in steps]
    waits_for: list[dict[int, tuple[int, int]]] = [{} for _ in steps]
    track = lambda t, w: track_of(starts[t], legs[t], w, capture_s, homes[t])
    tracks = [track(t, w) for t, w in enumerate(waits)]
    c = first_conflict(tracks, separation_m)
    for _ in range(MAX_ROUNDS):
        if c is None:
            return waits, tracks, waits_for
        options = []
        for late, other in (c.teams, c.teams[::-1]):
            step = tracks[late].step_at(c.t_s)
            if step < 0:
                continue                                # at its start: waiting there does not move it away
            theirs = tracks[other].step_at(c.t_s)
            clear = tracks[other].clear_s(theirs, c.t_s)
            cid = steps[late][step].id
            w = {**waits[late], cid: waits[late].get(cid, 0.0) + max(WAIT_STEP_S, clear - tracks[late].leg_start_s[step])}
            trial = tracks[:late] + [track(late, w)] + tracks[late + 1:]
            nxt = first_conflict(trial, separation_m)
            after = (other, steps[other][theirs].id) if theirs >= 0 else None
            options.append(((nxt.t_s if nxt else math.inf), -max(tr.end_s for tr in trial), late, w, trial, nxt,
                            cid, after))
        if not options:
            a, b = c.teams
            raise PlanningError(f"teams {a} and {b} start {c.distance_m:.1f} m apart, closer than the "
                                f"separation of {separation_m:g} m: move their starts apart")
        *_, late, w, tracks, c, cid, after = max(options, key=lambda o: o[:2])
        waits[late] = w
        if after is not None:
            waits_for[late][cid] = after
    raise PlanningError(f"teams {c.teams[0]} and {c.teams[1]} come {c.distance_m:.1f} m close at t = {c.t_s:.0f} s "
                        f"and waiting does not part them: give a smaller min_team_separation_m or other starts")
