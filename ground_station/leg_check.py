"""The planner's check of every smooth leg as the agents will fly it: the formation's
planned motion (:mod:`protocol.transition`) sampled along the leg, with both downward
cameras' footprints on the ground and the distance between the UAVs.

With the offset blended in polar form and both headings equal (the constellations
face their wall, both UAVs alike), the baseline's length moves monotonically between
its two ends, so a leg keeps the worse of its two ends' overlaps; the check is what
proves it for each leg of a plan, and names any leg that does not.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.downward_camera import DownwardCamera, footprint, polygon_overlap
from protocol.transition import Transition

SAMPLES_PER_LEG = 41


@dataclass(frozen=True)
class LegCheck:
    to_constellation: int
    duration_s: float
    min_overlap: float              # fraction of a footprint seen by both cameras
    min_separation_m: float


def check_legs(start_ne: np.ndarray, steps: list, camera: DownwardCamera, altitude_m: float,
               transition: dict) -> list[LegCheck]:
    """One LegCheck per leg, the first from the start positions (UAVs facing north)."""
    out = []
    lead, off = np.asarray(start_ne[0], float), np.asarray(start_ne[1], float) - np.asarray(start_ne[0], float)
    yaws = (0.0, 0.0)
    for c in steps:
        to_lead = np.array([c.poses[0].north_m, c.poses[0].east_m])
        to_off = np.array([c.poses[1].north_m, c.poses[1].east_m]) - to_lead
        to_yaws = tuple(math.radians(p.yaw_deg) for p in c.poses)
        leg = Transition.plan(0.0, lead, to_lead, off, to_off, yaws, to_yaws, transition["speed_m_s"],
                              transition["accel_m_s2"], math.radians(transition["yaw_rate_deg_s"]))
        out.append(_check(c.id, leg, camera, altitude_m))
        lead, off, yaws = to_lead, to_off, to_yaws
    return out


def _check(cid: int, leg: Transition, camera: DownwardCamera, altitude_m: float) -> LegCheck:
    r = leg.sample(np.linspace(0.0, leg.duration_s, SAMPLES_PER_LEG))
    overlaps = []
    for pos, off, yl, yf in zip(r["pos"], r["offset"], r["leader_yaw"], r["follower_yaw"]):
        a = footprint(camera, np.array([*pos, -altitude_m]), np.array([0.0, 0.0, yl]))
        b = footprint(camera, np.array([*(pos + off), -altitude_m]), np.array([0.0, 0.0, yf]))
        overlaps.append(polygon_overlap(a, b))
    return LegCheck(cid, round(leg.duration_s, 3), round(float(min(overlaps)), 4),
                    round(float(np.linalg.norm(r["offset"], axis=1).min()), 3))
