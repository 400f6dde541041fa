"""The mission planner: a scene in, a plan out (paper IV-A + IV-B). The plan file's
format is :mod:`protocol.plan`."""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from protocol.errors import PlanError, PlanningError
from protocol.plan import (DEFAULT_TRANSITIONS, DEFAULT_UAVS, TRANSITION_MODES, Constellation, Leg, Plan,
                           PlannerInfo, Team, TransitionLimits, parse_plan)
from protocol.geodesy import to_geodetic
from protocol.scene import Origin, Scene

from . import tour
from .constellation import Limits, plan_constellations
from .leg_check import check_legs
from .surfaces import partition, visible_segments


MAX_EXTENT_M = 5000.0          # a larger scene is refused before any work (a typo, or a city at once)
FENCE_MARGIN_M = 50.0          # the fence: the farthest pose from a UAV's start, and this


def make_plan(scene: Scene, tour_method: str = "auto", time_budget_s: float = 1.0,
              transitions: str = DEFAULT_TRANSITIONS, uavs: tuple[int, ...] = DEFAULT_UAVS,
              limits: TransitionLimits = TransitionLimits(), max_extent_m: float = MAX_EXTENT_M) -> Plan:
    """Plan the constellations of every visible segment and their visiting order.

    ``paper``: the tour minimises distance (the longer UAV leg, paper IV-B);
    ``smooth``: it minimises the flight time of the planned transitions, turns included.
    """
    if transitions not in TRANSITION_MODES:
        raise PlanError(f"transitions: {transitions!r} is not one of {', '.join(TRANSITION_MODES)}")
    _check_supported(scene)
    _check_extent(scene, max_extent_m)
    t0 = time.perf_counter()
    lim = Limits.of(scene)
    segments = partition(visible_segments(scene), lim.l_max_m)
    consts = plan_constellations(scene, segments)
    start = np.asarray(scene.start[:2], float)
    poses = np.array([[p.ne for p in c.poses] for c in consts]).reshape(len(consts), 2, 2)
    dist = tour.leg_costs(start, poses)
    if transitions == "smooth":
        yaws = np.radians([[p.yaw_deg for p in c.poses] for c in consts]).reshape(len(consts), 2)
        cost = tour.leg_times(start, poses, np.zeros(2), yaws,   # the UAVs start facing north
                              limits.speed_m_s, limits.accel_m_s2, limits.yaw_rate_rad_s)
    else:
        cost = dist
    result = tour.solve(cost, tour_method, time_budget_s)
    leader_pts = np.concatenate([start[:1], poses[list(result.order), 0]])
    smooth = transitions == "smooth"
    if scene.origin is not None:
        consts = [_geodetic(c, scene.origin, scene.flight_altitude_m) for c in consts]
    draft = Plan(
        scene=scene.name, flight_altitude_m=scene.flight_altitude_m, constellations=tuple(consts), origin=scene.origin,
        teams=(Team(0, tuple(uavs), scene.start[:2], tuple(result.order),
                    round(result.cost, 3) if smooth else None),),
        segments=tuple(segments), camera=scene.camera, min_resolution_px_per_m=scene.min_resolution_px_per_m,
        limits=lim.for_plan(), transitions=transitions, transition=limits,
        legs=_leg_checks(scene, consts, result.order, limits) if smooth else (),
        cuboids=scene.cuboids, polygons=scene.polygons, downward_camera=scene.downward_camera,
        leader_path_m=round(float(np.linalg.norm(np.diff(leader_pts, axis=0), axis=1).sum()), 3),
        cost_m=round(tour.path_cost(dist, np.array(result.order, int)), 3),
        planner=PlannerInfo(result.method, result.optimal, "flight time (s)" if smooth else "distance (m)",
                            round(result.cost, 3), round(result.lower_bound, 3),
                            round(time.perf_counter() - t0, 4)))
    fence = max(draft.farthest_from_start(u)[0] for u in draft.uavs) + FENCE_MARGIN_M
    return parse_plan(replace(draft, fence_m=round(fence, 1)).to_doc())


def _check_extent(scene: Scene, max_extent_m: float) -> None:
    pts = np.concatenate([np.array(scene.start, float)] + [c.corners() for c in scene.cuboids]
                         + [np.array(f.points) for f in scene.polygons])
    span = pts.max(axis=0) - pts.min(axis=0)
    if span.max() > max_extent_m:
        raise PlanningError(f"the scene spans {span[0] / 1000:.1f} km north-south and {span[1] / 1000:.1f} km "
                            f"east-west, more than the {max_extent_m / 1000:g} km this planner takes (max extent): "
                            "check the coordinates, or split the area")


def _geodetic(c: Constellation, origin: Origin, altitude_m: float) -> Constellation:
    """The constellation's poses with their WGS84 coordinates at the flight altitude."""
    lat, lon, alt = to_geodetic(origin, np.array([p.north_m for p in c.poses]), np.array([p.east_m for p in c.poses]),
                                -altitude_m)
    return replace(c, poses=tuple(replace(p, lat_deg=float(a), lon_deg=float(o), alt_amsl_m=float(h))
                                  for p, a, o, h in zip(c.poses, lat, lon, alt)))


def _check_supported(scene: Scene) -> None:
    """What the scene format holds but this planner does not plan yet: a clear error."""
    unsupported = [(scene.views != 2, f"views: {scene.views} (only stereo pairs, views: 2, are planned)"),
                   (scene.teams > 1, f"start: {len(scene.start)} UAVs make {scene.teams} teams "
                                     f"(one team is planned; give {scene.views} starts)"),
                   (scene.battery is not None, "battery: sorties are not planned yet")]
    problems = [text for bad, text in unsupported if bad]
    if problems:
        raise PlanningError("this scene needs what the planner does not do yet: " + "; ".join(problems))


def _leg_checks(scene: Scene, consts: list[Constellation], order, limits: TransitionLimits) -> tuple[Leg, ...]:
    checks = check_legs(np.asarray(scene.start[:2], float), [consts[i] for i in order], scene.downward_camera,
                        scene.flight_altitude_m, limits, scene.min_baseline_m)
    return tuple(Leg(c.to_constellation, c.duration_s, c.min_overlap, c.min_separation_m, c.baseline_dip)
                 for c in checks)
