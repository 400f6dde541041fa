"""Fly-through capture: the team's speed through each constellation.

A team passes a constellation without stopping where the legs before and after it
run on one line (within ``COLLINEAR_DEG``) at one altitude, with no wait and no sortie
boundary between them; elsewhere it passes at rest (the heading may turn, the line
bends). The speed is the scene's ``capture.pass_speed_m_s``, no faster than the
transitions and than the speed at which the exposure blurs the image by
``BLUR_MAX_PX`` at the closest capture distance.
"""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from protocol.errors import PlanError
from protocol.plan import Plan, Team
from protocol.scene import Camera

COLLINEAR_DEG = 10.0
BLUR_MAX_PX = 0.5
SHORTEST_LEG_M = 0.5
LEVEL_M = 0.1


def blur_px(speed_m_s: float, exposure_ms: float, camera: Camera, depth_m: float) -> float:
    """How far the image of a wall ``depth_m`` away moves during the exposure (pixels)."""
    return speed_m_s * exposure_ms * 1e-3 * camera.focal_px / max(depth_m, 1e-6)


def pass_speed_limit_m_s(plan: Plan) -> float:
    """The fastest pass the plan allows: its capture setting, the transitions', the blur's."""
    speed = min(plan.capture.pass_speed_m_s, plan.transition.speed_m_s)
    if plan.camera is not None and plan.limits is not None:
        one_px = blur_px(1.0, plan.capture.exposure_ms, plan.camera, plan.limits.d_min_m)
        speed = min(speed, BLUR_MAX_PX / max(one_px, 1e-12))
    return speed


def with_pass_speeds(plan: Plan) -> Plan:
    """The plan with each leg's ``pass_speed_m_s`` (unchanged unless it flies through)."""
    if not plan.capture.fly_through:
        return plan
    if plan.transitions != "smooth" or not plan.legs:
        raise PlanError("capture.mode: fly_through needs smooth transitions (the legs are planned motions)")
    speed = pass_speed_limit_m_s(plan)
    passing = {b for team in plan.teams for b in _passable(plan, team)}
    return replace(plan, legs=tuple(replace(leg, pass_speed_m_s=round(speed, 3) if leg.to in passing else 0.0)
                                    for leg in plan.legs))


def _passable(plan: Plan, team: Team) -> list[int]:
    """The constellations the team passes at speed: the middle ones of three in a line."""
    out = []
    for chain in team.sorties or (team.order,):
        for a, b, c in zip(chain, chain[1:], chain[2:]):
            after = plan.leg_to(c)
            if _in_line(plan, a, b, c) and after.wait_s == 0.0 and after.wait_for is None:  # as the executor chains
                out.append(b)
    return out


def _in_line(plan: Plan, a: int, b: int, c: int) -> bool:
    pa, pb, pc = (plan.constellation(i).poses[0] for i in (a, b, c))
    first, second = pb.ne - pa.ne, pc.ne - pb.ne
    n1, n2 = float(np.linalg.norm(first)), float(np.linalg.norm(second))
    if min(n1, n2) < SHORTEST_LEG_M:
        return False
    alts = [plan.altitude_m(p) for p in (pa, pb, pc)]
    cruise = [plan.leg_to(i).cruise_altitude_m for i in (b, c)]
    level = max(alts) - min(alts) <= LEVEL_M and all(x is None or abs(x - alts[1]) <= LEVEL_M for x in cruise)
    angle = math.degrees(math.acos(float(np.clip(first @ second / (n1 * n2), -1.0, 1.0))))
    return level and angle <= COLLINEAR_DEG
