"""The planner's check of every smooth leg as the agents will fly it: the formation's
planned motion (:mod:`protocol.transition`) sampled along the leg, with both downward
cameras' footprints on the ground and the distance between the UAVs.

With the offset blended in polar form and both headings equal (the constellations
face their wall, both UAVs alike), the baseline's length moves monotonically between
its two ends, so a leg mostly keeps the worse of its two ends' overlaps. Not always:
a long baseline (near b_max) that turns with the headings passes, mid-leg, through
offsets diagonal to the cameras' axes, which overlap less. Such a leg gets
intermediate formations: the baseline shortened mid-leg (``baseline_dip``, the
smallest that restores the overlap while the UAVs stay b_min apart).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from protocol.downward_camera import DownwardCamera, level_footprints, overlaps
from protocol.plan import TransitionLimits
from protocol.transition import Transition

from .parallel import parallel_map

SAMPLES_PER_LEG = 41
PLANNED_OVERLAP = 0.55          # what a leg must keep as planned: a margin for the airframes' tilt
PARALLEL_FROM = 200             # legs to check: from this many, in a process per core
DIPS = (0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7)


@dataclass(frozen=True)
class LegCheck:
    to_constellation: int
    duration_s: float
    min_overlap: float              # fraction of a footprint seen by both cameras
    min_separation_m: float
    baseline_dip: float = 0.0


def check_legs(start_ne: np.ndarray, steps: list, camera: DownwardCamera, altitude_m,
               limits: TransitionLimits, min_separation_m: float = 2.0, redo: np.ndarray | None = None,
               previous: list[LegCheck] | None = None, progress: Callable[[int], None] | None = None
               ) -> list[LegCheck]:
    """One LegCheck per leg, the first from the start positions (UAVs facing north),
    with the smallest baseline dip that keeps PLANNED_OVERLAP between every follower and
    its leader (none if the direct blend does; the direct blend if no dip does).
    ``altitude_m``: the altitude the legs are flown at, one for all or one per leg.
    With ``redo`` (a mask of legs), only those are checked again; the rest are ``previous``'s."""
    alts = np.broadcast_to(np.asarray(altitude_m, float), (len(steps),))
    start_ne = np.asarray(start_ne, float)
    lead, off = start_ne[0], start_ne[1:] - start_ne[0]
    yaws = (0.0,) * len(start_ne)
    todo = []
    for i, (c, alt) in enumerate(zip(steps, alts)):
        pts = np.array([[p.north_m, p.east_m] for p in c.poses])
        to_lead, to_off = pts[0], pts[1:] - pts[0]
        to_yaws = tuple(math.radians(p.yaw_deg) for p in c.poses)
        if redo is None or redo[i]:
            todo.append((i, (c.id, lead, to_lead, off, to_off, yaws, to_yaws, float(alt))))
        lead, off, yaws = to_lead, to_off, to_yaws
    out = list(previous) if previous is not None else [None] * len(steps)
    results = parallel_map(_check_leg, [leg for _, leg in todo], (camera, limits, min_separation_m),
                           PARALLEL_FROM, chunksize=32)
    for done, ((i, _), check) in enumerate(zip(todo, results), 1):
        out[i] = check
        if progress is not None and (done % 50 == 0 or done == len(todo)):
            progress(done)
    return out


def _check_leg(leg: tuple, settings: tuple) -> LegCheck:
    cid, lead, to_lead, off, to_off, yaws, to_yaws, alt = leg
    camera, limits, min_separation_m = settings
    return _with_dip(cid, lambda dip: Transition.plan(
        0.0, lead, to_lead, off, to_off, yaws, to_yaws, limits.speed_m_s, limits.accel_m_s2,
        limits.yaw_rate_rad_s, dip), camera, alt, min_separation_m)


def _with_dip(cid: int, plan_leg, camera: DownwardCamera, altitude_m: float, min_separation_m: float) -> LegCheck:
    """The direct blend if it keeps PLANNED_OVERLAP, else the first dip that does
    with the UAVs apart enough, else the direct blend."""
    direct = None
    for dip in DIPS:
        k = _check(cid, plan_leg(dip), camera, altitude_m)
        direct = direct or k
        if k.min_overlap >= PLANNED_OVERLAP and k.min_separation_m >= min_separation_m:
            return k
    return direct


def _check(cid: int, leg: Transition, camera: DownwardCamera, altitude_m: float) -> LegCheck:
    """The least overlap of any follower's footprint with its leader's, and the least
    distance between any two UAVs of the team, along the leg."""
    r = leg.sample(np.linspace(0.0, leg.duration_s, SAMPLES_PER_LEG))
    level = lambda pos, yaw: level_footprints(camera, pos, altitude_m, np.asarray(yaw, float))
    lead = level(r["pos"], r["leader_yaw"])
    least = min(float(overlaps(lead, level(r["pos"] + r["offsets"][:, j], r["follower_yaws"][:, j])).min())
                for j in range(r["offsets"].shape[1]))
    members = np.concatenate([np.zeros((len(r["pos"]), 1, 2)), r["offsets"]], axis=1)
    gaps = np.linalg.norm(members[:, :, None] - members[:, None], axis=-1)
    gaps[:, np.arange(members.shape[1]), np.arange(members.shape[1])] = np.inf
    return LegCheck(cid, round(leg.duration_s, 3), round(least, 4), round(float(gaps.min()), 3), leg.baseline_dip)
