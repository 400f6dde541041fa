"""The mission planner: a scene in, a plan out (paper IV-A + IV-B). The plan file's
format is :mod:`protocol.plan`."""
from __future__ import annotations

import time
from dataclasses import replace
from functools import lru_cache
from typing import Callable

import numpy as np

from protocol.errors import PlanError, PlanningError
from protocol.plan import (DEFAULT_MIN_TEAM_SEPARATION_M, DESCENT_RADIUS_M, DESCENT_RUN, DEFAULT_TRANSITIONS, TRANSITION_MODES, Constellation,
                           Leg, Plan, PlannerInfo, Team, TransitionLimits, parse_plan)
from protocol.geodesy import to_geodetic
from protocol.flight_energy import DESCENT_M_S
from protocol.scene import Origin, Scene, building_outlines

from . import sortie_energy
from . import sorties as sortie_plan
from . import fly_through, team_routes, team_timeline, tour
from .constellation import Limits, plan_constellations_3d
from .leg_check import check_legs
from .roof_clearance import Roofs
from .surfaces import partition, visible_segments


Progress = Callable[[str, int, int], None]      # (step, done, total): for a progress bar
MAX_SEGMENTS = 50_000         # more wall segments: refused before any work (mc-gs plan --max-segments)
MAX_EXTENT_M = 5000.0          # a larger scene is refused before any work (a typo, or a city at once)
LEG_OVERLAP_WANTED = 0.7       # a leg's planned downward overlap below this: flown higher, by RAISE_M
RAISE_M, RAISES = 10.0, 3      # at most RAISES times, up to the flight altitude
WAIT_REFITS = 2                # sorties cut again, keeping energy for the waits they hover through
SORTIE_REFITS = 6              # sorties cut again when their checked legs climb more than the cut counted
FENCE_MARGIN_M = 50.0          # the fence: the farthest pose from a UAV's start, and this


def make_plan(scene: Scene, tour_method: str = "auto", time_budget_s: float = 1.0,
              transitions: str = DEFAULT_TRANSITIONS, uavs: tuple[int, ...] | None = None,
              limits: TransitionLimits = TransitionLimits(), max_extent_m: float = MAX_EXTENT_M,
              min_team_separation_m: float = DEFAULT_MIN_TEAM_SEPARATION_M, max_segments: int = MAX_SEGMENTS,
              progress: Progress | None = None, sortie_energy_model: bool = True) -> Plan:
    """Plan the constellations of every visible segment (k views each) and each team's
    visiting order.

    One team: ``paper``, the tour minimises distance (the longest UAV leg, paper IV-B);
    ``smooth``, the flight time of the planned transitions, turns included. Several
    teams: the split and the orders minimise the makespan by the flight times, and
    waits before legs keep the teams ``min_team_separation_m`` apart. With the scene's
    ``battery``, each team's order is cut into sorties (:mod:`sorties`). A scene larger
    than ``max_extent_m`` or with more than ``max_segments`` wall segments is refused
    before any work; ``progress`` hears of each step's advance. ``sortie_energy_model``
    False prices sorties by time, as before the energy model (:func:`sortie_energy.by_time`).
    """
    if transitions not in TRANSITION_MODES:
        raise PlanError(f"transitions: {transitions!r} is not one of {', '.join(TRANSITION_MODES)}")
    _check_extent(scene, max_extent_m)
    lim = Limits.of(scene)
    _check_size(scene, lim.l_max_m, max_segments)
    report = progress or (lambda *_: None)
    uavs = tuple(uavs) if uavs is not None else tuple(range(1, len(scene.start) + 1))
    if len(uavs) != len(scene.start):
        raise PlanError(f"uavs: {len(uavs)} ids for the scene's {len(scene.start)} starts")
    t0 = time.perf_counter()
    segments, consts = plan_constellations_3d(scene, partition(visible_segments(scene), lim.l_max_m), report)
    k, smooth = scene.views, transitions == "smooth"
    starts = [np.asarray(scene.start[t * k:(t + 1) * k], float) for t in range(scene.teams)]
    poses = np.array([[p.ne for p in c.poses] for c in consts]).reshape(len(consts), k, 2)
    yaws = np.radians([[p.yaw_deg for p in c.poses] for c in consts]).reshape(len(consts), k)
    dense = len(consts) <= tour.DENSE_MAX
    if not dense and (scene.teams > 1 or scene.battery is not None):
        raise PlanningError(f"{len(consts)} constellations: teams and sorties are planned up to {tour.DENSE_MAX} "
                            "(split the area)")
    timed = dense and (smooth or scene.teams > 1 or scene.battery is not None)
    times = _leg_times(starts, poses, yaws, limits) if timed else []
    if scene.origin is not None:
        consts = [_geodetic(c, scene.origin, scene.flight_altitude_m) for c in consts]
    costs, model = (sortie_costs(scene, starts, consts, times, sortie_energy_model)
                    if scene.battery is not None else (None, None))
    if model is not None:
        sortie_plan.check_reachable(costs, model, [c.id for c in consts])
    if scene.teams == 1:
        report("tour", 0, 1)
        result = (tour.solve(times[0] if smooth else tour.leg_costs(starts[0], poses), tour_method, time_budget_s)
                  if dense else tour.solve_poses(starts[0], poses, time_budget_s))
        timed_tour = smooth and dense
        team = Team(0, uavs, scene.start, tuple(result.order), round(result.cost, 3) if timed_tour else None)
        info = PlannerInfo(result.method, result.optimal, "flight time (s)" if timed_tour else "distance (m)",
                           round(result.cost, 3), round(result.lower_bound, 3))
        report("tour", 1, 1)
        if model is not None:
            team, legs, info = _sorties_and_legs(scene, starts[0], consts, team, costs[0], model, limits,
                                                 time_budget_s, info, report)
        else:
            legs = _leg_checks(scene, starts[0], consts, team, limits, report) if smooth else ()
        teams = (team,)
        makespan = None
    else:
        teams, legs, makespan, info = _plan_teams(scene, starts, consts, times, uavs, limits, time_budget_s,
                                                  min_team_separation_m, model, costs)
    first = teams[0]
    leader_pts = np.concatenate([starts[0][:1], poses[list(first.order), 0]])
    draft = Plan(
        scene=scene.name, flight_altitude_m=scene.flight_altitude_m, constellations=tuple(consts), origin=scene.origin,
        teams=teams, views=k, segments=tuple(segments), camera=scene.camera,
        min_resolution_px_per_m=scene.min_resolution_px_per_m, limits=lim.for_plan(), transitions=transitions,
        transition=limits, legs=legs, cuboids=scene.cuboids, polygons=scene.polygons,
        downward_camera=scene.downward_camera, makespan_s=makespan, min_team_separation_m=min_team_separation_m,
        battery=scene.battery, wind=scene.wind, error_budget=scene.error_budget, capture=scene.capture,
        leader_path_m=round(float(np.linalg.norm(np.diff(leader_pts, axis=0), axis=1).sum()), 3),
        cost_m=round(sum(tour.route_length(s, poses, t.order) for s, t in zip(starts, teams)), 3),
        planner=replace(info, time_s=round(time.perf_counter() - t0, 4)))
    fence = max(draft.farthest_from_start(u)[0] for u in draft.uavs) + FENCE_MARGIN_M
    return parse_plan(fly_through.with_pass_speeds(replace(draft, fence_m=round(fence, 1))).to_doc())


def _leg_times(starts: list[np.ndarray], poses: np.ndarray, yaws: np.ndarray, limits: TransitionLimits):
    """Every team's leg times (the UAVs start facing north): between constellations computed once."""
    k = poses.shape[1]
    args = (limits.speed_m_s, limits.accel_m_s2, limits.yaw_rate_rad_s)
    first = tour.leg_times(starts[0], poses, np.zeros(k), yaws, *args)
    return [first] + [tour.with_start(first, s, poses, np.zeros(k), yaws, *args) for s in starts[1:]]


def sortie_costs(scene: Scene, starts: list[np.ndarray], consts: list[Constellation], times: list[np.ndarray],
                  by_energy: bool) -> tuple[list[sortie_plan.LegCosts], sortie_plan.SortieModel]:
    """Each team's sortie legs in time and energy, and what every sortie costs besides."""
    alts = np.array([_pose_alts(scene, c) for c in consts], float)
    if not by_energy:
        lowest = float(alts.min()) if alts.size and alts.min() < scene.flight_altitude_m else None
        pairs = [sortie_energy.by_time(t, scene.battery, scene.flight_altitude_m, lowest,
                                       team_timeline.capture_s(scene.capture))
                 for t in times]
        return [c for c, _ in pairs], pairs[0][1]
    conditions = _conditions(scene.battery, scene.wind)
    roofs = Roofs(scene)
    poses = np.array([[p.ne for p in c.poses] for c in consts])
    costs = []
    for start, t in zip(starts, times):
        home = np.array([sortie_energy.home_altitude_m(roofs, ne, start, scene.flight_altitude_m) for ne in poses])
        costs.append(sortie_energy.leg_costs(start, poses, alts, home, t, conditions))
    return costs, sortie_energy.sortie_model(scene.battery, conditions, team_timeline.capture_s(scene.capture)
                                                          + sortie_energy.HOLD_S_PER_GUST_M_S * conditions.gust_m_s)


def _sorties_and_legs(scene: Scene, start: np.ndarray, consts: list[Constellation], team: Team,
                      costs: sortie_plan.LegCosts, model: sortie_plan.SortieModel, limits: TransitionLimits,
                      time_budget_s: float, info: PlannerInfo | None = None, report: Progress = lambda *_: None):
    """The team's sorties and its legs checked. A leg flown higher than its ends climbs
    more than ``costs`` count, and may hover while it descends: the tour's own legs and
    every leg out are priced over the roofs before the cut; then each sortie is priced
    with its checked legs (raised for the downward overlap too) and, if one no longer
    fits, cut again with those legs at their checked costs (and, that failing, with the
    budget less the excess)."""
    if not model.priced_climbs:
        planned, planned_info = _with_sorties(team, costs, model, time_budget_s, info)
        return planned, _leg_checks(scene, start, consts, planned, limits, report), planned_info
    fit, cut_costs = model, _over_the_roofs(costs, scene, start, consts, team.order, limits)
    best = None
    for attempt in range(SORTIE_REFITS):
        try:
            planned, planned_info = _with_sorties(team, cut_costs, fit, time_budget_s, info)
        except PlanningError:
            if best is None:
                raise
            break                                      # the budget less the excess leaves some out of reach
        legs = _leg_checks(scene, start, consts, planned, limits, report)
        planned = _priced_with_legs(planned, legs, consts, scene, model, limits, costs, start)
        excess_j = _excess_j(planned, costs, model)
        if best is None or excess_j < best[0]:
            best = (excess_j, planned, legs, planned_info)
        if excess_j <= 0:
            break
        cut_costs = _as_checked(cut_costs, costs, planned, legs, consts, scene, start, limits)
        if attempt >= 1:                               # the checked costs did not do: a budget less the excess
            fit = replace(fit, budget_j=fit.budget_j - excess_j)
    return best[1:]


def _as_checked(cut: sortie_plan.LegCosts, costs: sortie_plan.LegCosts, team: Team, legs: tuple[Leg, ...],
                consts: list[Constellation], scene: Scene, start: np.ndarray,
                limits: TransitionLimits) -> sortie_plan.LegCosts:
    """``cut`` with the legs the team's sorties fly, and their ways home, at their checked costs."""
    by_to = {leg.to: leg for leg in legs}
    t, e = cut.time_s.copy(), cut.energy_j.copy()
    for sortie in team.sorties:
        node, before = 0, 0.0
        for cid in sortie:
            leg, here = by_to[cid], _capture_alt(scene, consts[cid])
            if leg.cruise_altitude_m is not None:
                dt, de = _leg_extra(scene, before, here, leg.cruise_altitude_m, leg.descent_radius_m or 0.0, limits)
                t[node, cid + 1], e[node, cid + 1] = costs.time_s[node, cid + 1] + dt, costs.energy_j[node, cid + 1] + de
            node, before = cid + 1, here
        leg = by_to[sortie[-1]]
        if leg.home_altitude_m is not None:
            t[node, 0], e[node, 0] = _home_from(scene, start, consts[sortie[-1]], leg.home_altitude_m, costs)
    return sortie_plan.LegCosts(t, e)


def _leg_extra(scene: Scene, from_alt_m: float, to_alt_m: float, cruise_m: float, descent_radius_m: float,
               limits: TransitionLimits) -> tuple[float, float]:
    """(seconds, joules) a leg at ``cruise_m`` costs over one at its ends' altitudes: the
    climb above the higher end, and the hover while the descent outlasts the run in."""
    conditions = _conditions(scene.battery, scene.wind)
    climb_s = (max(cruise_m - from_alt_m, 0.0) - max(to_alt_m - from_alt_m, 0.0)) / sortie_energy.CLIMB_M_S
    wait_s = max((cruise_m - to_alt_m) / DESCENT_M_S - descent_radius_m / limits.speed_m_s, 0.0)
    return (climb_s + wait_s, climb_s * conditions.vertical_w(-sortie_energy.CLIMB_M_S)
            + wait_s * conditions.vertical_w(DESCENT_M_S))


def _pose_alts(scene: Scene, c: Constellation) -> np.ndarray:
    return np.array([scene.flight_altitude_m if p.altitude_m is None else p.altitude_m for p in c.poses])


def _capture_alt(scene: Scene, c: Constellation) -> float:
    return float(_pose_alts(scene, c).max())


_conditions = lru_cache(maxsize=8)(sortie_energy.Conditions.of)     # priced once per scene, not per leg


def _over_the_roofs(costs: sortie_plan.LegCosts, scene: Scene, start: np.ndarray, consts: list[Constellation],
                    order, limits: TransitionLimits) -> sortie_plan.LegCosts:
    """``costs`` with each leg out from the start and each leg of the tour at the altitude
    that clears the roofs under it (as :func:`_leg_checks` flies them), and the way home
    from each constellation at the altitude the agents fly it from the tour's leg to it."""
    roofs = Roofs(scene)
    ne = lambda c: np.array([p.ne for p in c.poses])
    t, e = costs.time_s.copy(), costs.energy_j.copy()
    pairs = [(None, c) for c in range(len(consts))] + list(zip(order[:-1], order[1:]))
    for a, b in pairs:
        from_ne, from_alt = (np.asarray(start, float), 0.0) if a is None else (ne(consts[a]), _capture_alt(scene, consts[a]))
        to_alt = _capture_alt(scene, consts[b])
        cruise = roofs.cruise_altitude_m(from_ne, ne(consts[b]), from_alt, to_alt)
        dt, de = _leg_extra(scene, from_alt, to_alt, cruise, _descent_radius(roofs, consts[b], cruise), limits)
        i = 0 if a is None else a + 1
        t[i, b + 1] += dt
        e[i, b + 1] += de
        if a is not None:
            home = sortie_energy.home_altitude_m(roofs, np.concatenate([from_ne, ne(consts[b])]), start,
                                                 scene.flight_altitude_m)
            t[b + 1, 0], e[b + 1, 0] = _home_from(scene, start, consts[b], home, costs)
    return sortie_plan.LegCosts(t, e)


def _home_from(scene: Scene, start: np.ndarray, c: Constellation, home_alt_m: float,
               costs: sortie_plan.LegCosts) -> tuple[float, float]:
    """(seconds, joules) of the way home from ``c`` at ``home_alt_m``, landed."""
    conditions = _conditions(scene.battery, scene.wind)
    ne = np.array([p.ne for p in c.poses])
    alt = _pose_alts(scene, c)
    fly_s = costs.time_s[0, c.id + 1] - alt.max() / sortie_energy.CLIMB_M_S      # the leg out, less its climb
    return sortie_energy.way_home(np.asarray(start, float), ne, alt, fly_s, home_alt_m, conditions)


def _home_as_flown(scene: Scene, start: np.ndarray, c: Constellation, leg: Leg,
                   costs: sortie_plan.LegCosts) -> tuple[float, float]:
    """What the way home from ``c`` at its leg's home altitude (what the agents fly)
    costs over ``costs``' way home."""
    if leg.home_altitude_m is None:
        return 0.0, 0.0
    t, e = _home_from(scene, start, c, leg.home_altitude_m, costs)
    return t - costs.time_s[c.id + 1, 0], e - costs.energy_j[c.id + 1, 0]


def _priced_with_legs(team: Team, legs: tuple[Leg, ...], consts: list[Constellation], scene: Scene,
                      model: sortie_plan.SortieModel, limits: TransitionLimits,
                      costs: sortie_plan.LegCosts, start: np.ndarray) -> Team:
    """Each sortie's time and energy by ``costs`` and its checked legs' cruise altitudes."""
    by_to = {leg.to: leg for leg in legs}
    times, shares = [], []
    for sortie in team.sorties:
        t_s, e_j, before = sortie_plan.sortie_time_s(costs, sortie, model), \
            sortie_plan.sortie_energy_j(costs, sortie, model), 0.0
        for cid in sortie:
            leg, here = by_to[cid], _capture_alt(scene, consts[cid])
            if leg.cruise_altitude_m is not None:
                dt, de = _leg_extra(scene, before, here, leg.cruise_altitude_m, leg.descent_radius_m or 0.0, limits)
                t_s, e_j = t_s + dt, e_j + de
            before = here
        dt, de = _home_as_flown(scene, start, consts[sortie[-1]], by_to[sortie[-1]], costs)
        t_s, e_j = t_s + dt, e_j + de
        times.append(round(t_s, 3))
        shares.append(round(100.0 * e_j / model.pack_j, 2))
    return replace(team, sortie_times_s=tuple(times), sortie_energy_pct=tuple(shares),
                   cost_s=round(sum(times) + model.swap_s * max(len(times) - 1, 0), 3))


def _with_sorties(team: Team, costs: sortie_plan.LegCosts, model, time_budget_s: float,
                  info: PlannerInfo | None = None) -> tuple[Team, PlannerInfo | None]:
    """The team's order cut into sorties (and, by the routing search, reordered)."""
    s = sortie_plan.plan_sorties(team.order, costs, model, time_budget_s)
    team = replace(team, order=tuple(c for sortie in s.sorties for c in sortie), sorties=s.sorties,
                   sortie_times_s=s.times_s, cost_s=s.total_s,
                   sortie_energy_pct=tuple(round(100.0 * e / model.pack_j, 2) for e in s.energies_j))
    if info is not None:
        info = replace(info, tour=f"{info.tour}, sorties by {s.method}", optimal=False,
                       objective="mission time with sorties (s)", objective_value=s.total_s, lower_bound=None)
    return team, info


def _plan_teams(scene: Scene, starts: list[np.ndarray], consts: list[Constellation], times: list[np.ndarray],
                uavs: tuple[int, ...], limits: TransitionLimits, time_budget_s: float, separation_m: float,
                model=None, costs=None):
    """Several teams: the split and orders (:mod:`team_routes`), sorties with a battery,
    every leg checked, and the waits that keep the teams apart (:mod:`team_timeline`)."""
    k = scene.views
    routes = team_routes.route_teams(times, team_timeline.capture_s(scene.capture), time_budget_s,
                                     np.array([c.poses[0].ne for c in consts]), np.array([s[0] for s in starts]))
    routed = [Team(t, uavs[t * k:(t + 1) * k], tuple(map(tuple, starts[t].tolist())), tuple(order))
              for t, order in enumerate(routes.orders)]
    held_j = [0.0] * len(routed)                       # per team: what its sorties keep for hovering through waits
    for attempt in range(WAIT_REFITS + 1):
        try:
            teams, checked = _fitted(scene, starts, consts, routed, costs, model, limits, time_budget_s, held_j)
        except PlanningError:
            if attempt == 0:
                raise
            break                                      # keeping more leaves some out of reach: as it was
        waits, tracks, waits_for = _kept_apart(scene, starts, consts, teams, limits, separation_m, model)
        if model is None:
            best = teams, checked, waits, tracks, waits_for
            break
        teams = [_hovering_through(t, waits[t.id], model) for t in teams]
        best = teams, checked, waits, tracks, waits_for
        over = [_excess_j(t, costs[t.id], model) for t in teams]
        if max(over) <= 0:
            break
        held_j = [h + max(o, 0.0) for h, o in zip(held_j, over)]
    teams, checked, waits, tracks, waits_for = best
    legs = []
    for team_legs, wait, why in zip(checked, waits, waits_for):
        legs += [replace(leg, wait_s=round(wait.get(leg.to, 0.0), 3), wait_for=why.get(leg.to)) for leg in team_legs]
    teams = tuple(replace(t, cost_s=round(tracks[t.id].end_s + (model.overhead_s if model else 0.0), 3))
                  for t in teams)
    makespan = round(max(t.cost_s for t in teams), 3)
    info = PlannerInfo(routes.method + (", sorties" if model else ""), False, "makespan (s)", makespan, None)
    return teams, tuple(legs), makespan, info


def _fitted(scene: Scene, starts: list[np.ndarray], consts: list[Constellation], routed: list[Team], costs,
            model, limits: TransitionLimits, time_budget_s: float, held_j: list[float]):
    """Each team's sorties (with a battery: its budget less ``held_j``) and checked legs."""
    if model is None:
        return routed, [_leg_checks(scene, start, consts, team, limits) for start, team in zip(starts, routed)]
    fitted = [_sorties_and_legs(scene, starts[t.id], consts, t, costs[t.id],
                                replace(model, budget_j=model.budget_j - held_j[t.id]), limits,
                                time_budget_s / len(routed)) for t in routed]
    return [f[0] for f in fitted], [f[1] for f in fitted]


def _kept_apart(scene: Scene, starts: list[np.ndarray], consts: list[Constellation], teams: list[Team],
                limits: TransitionLimits, separation_m: float, model):
    """The waits that keep the teams apart, their tracks and what each wait is for."""
    steps = [[consts[i] for i in t.order] for t in teams]
    cuts = [frozenset(consts[s[0]].id for s in t.sorties[1:]) for t in teams] if model is not None else None
    ground = team_timeline.GroundTime(model.landing_s, model.swap_s, model.takeoff_s) if model \
        else team_timeline.GroundTime()
    return team_timeline.separate(starts, steps, limits, separation_m, team_timeline.capture_s(scene.capture),
                                  sortie_starts=cuts, ground=ground)


def _excess_j(team: Team, costs: sortie_plan.LegCosts, model: sortie_plan.SortieModel) -> float:
    """How far the team's most costly sortie is over what the agents' rule for going home
    lets it use (negative: within)."""
    return max(pct / 100.0 * model.pack_j + (model.home_factor - 1.0) * costs.energy_j[s[-1] + 1, 0]
               for s, pct in zip(team.sorties, team.sortie_energy_pct)) + model.margin_j - model.budget_j


def _hovering_through(team: Team, waits: dict[int, float], model: sortie_plan.SortieModel) -> Team:
    """Each sortie's time and energy with the waits it hovers through (the wait before a
    sortie's first leg is waited on the ground)."""
    hover_w = model.capture_j / model.capture_s if model.capture_s > 0 else 0.0
    air = [sum(waits.get(c, 0.0) for c in s[1:]) for s in team.sorties]
    return replace(team, sortie_times_s=tuple(round(t + a, 3) for t, a in zip(team.sortie_times_s, air)),
                   sortie_energy_pct=tuple(round(e + 100.0 * a * hover_w / model.pack_j, 2)
                                           for e, a in zip(team.sortie_energy_pct, air)))


def _check_extent(scene: Scene, max_extent_m: float) -> None:
    pts = np.concatenate([np.array(scene.start, float)]
                         + [ring for ring, _ in building_outlines(scene.cuboids, scene.polygons)])
    span = pts.max(axis=0) - pts.min(axis=0)
    if span.max() > max_extent_m:
        raise PlanningError(f"the scene spans {span[0] / 1000:.1f} km north-south and {span[1] / 1000:.1f} km "
                            f"east-west, more than the {max_extent_m / 1000:g} km this planner takes (max extent): "
                            "check the coordinates, or split the area")


def _check_size(scene: Scene, l_max_m: float, max_segments: int) -> None:
    """The wall segments the scene can have at most (every outline edge cut at l_max), against the limit."""
    count = sum(int(np.ceil(np.linalg.norm(np.roll(r, -1, axis=0) - r, axis=1) / l_max_m - 1e-9).sum())
                for r, _ in building_outlines(scene.cuboids, scene.polygons))
    if count > max_segments:
        raise PlanningError(f"the scene has up to {count} wall segments to plan (its outlines cut at l_max "
                            f"{l_max_m:.1f} m), more than the {max_segments} this planner takes at once (max "
                            "segments, mc-gs plan --max-segments): split the area, or raise the limit")


def _geodetic(c: Constellation, origin: Origin, altitude_m: float) -> Constellation:
    """The constellation's poses with their WGS84 coordinates at their altitude (default the flight altitude)."""
    lat, lon, alt = to_geodetic(origin, np.array([p.north_m for p in c.poses]), np.array([p.east_m for p in c.poses]),
                                -np.array([altitude_m if p.altitude_m is None else p.altitude_m for p in c.poses]))
    return replace(c, poses=tuple(replace(p, lat_deg=float(a), lon_deg=float(o), alt_amsl_m=float(h))
                                  for p, a, o, h in zip(c.poses, lat, lon, alt)))


def _leg_checks(scene: Scene, start: np.ndarray, consts: list[Constellation], team: Team,
                limits: TransitionLimits, report: Progress = lambda *_: None) -> tuple[Leg, ...]:
    """Every leg of the team checked at its cruise altitude; each sortie's first leg from the start."""
    flights = team.sorties or (team.order,)
    roofs = Roofs(scene)
    out = []
    for flight in flights:
        steps = [consts[i] for i in flight]
        done = len(out)
        tick = lambda i: report("leg checks", done + i, len(team.order))
        args = (start, steps, scene.downward_camera)
        cruise = np.array(_cruise_altitudes(scene, roofs, start, steps))
        checks = check_legs(*args, cruise, limits, scene.min_baseline_m, progress=tick)
        for _ in range(RAISES):                  # a leg low on overlap is flown higher: wider footprints
            low = np.array([c.min_overlap < LEG_OVERLAP_WANTED for c in checks]) & (cruise < scene.flight_altitude_m)
            if not low.any():
                break
            cruise = np.where(low, np.minimum(cruise + RAISE_M, scene.flight_altitude_m), cruise)
            checks = check_legs(*args, cruise, limits, scene.min_baseline_m, redo=low, previous=checks)
        ne = [np.asarray(start, float)] + [np.array([p.ne for p in c.poses]) for c in steps]
        home = [sortie_energy.home_altitude_m(roofs, np.concatenate(pair), start, scene.flight_altitude_m)
                for pair in zip(ne[:-1], ne[1:])]          # the way home from anywhere on the leg
        out += [Leg(c.to_constellation, c.duration_s, c.min_overlap, c.min_separation_m, c.baseline_dip,
                    cruise_altitude_m=round(float(a), 2), descent_radius_m=round(_descent_radius(roofs, step, a), 2),
                    home_altitude_m=round(h, 2))
                for c, a, step, h in zip(checks, cruise, steps, home)]
    return tuple(out)


def _descent_radius(roofs: Roofs, c: Constellation, cruise_m: float) -> float:
    """How far from its pose the team may begin the descent from ``cruise_m`` (docs/captures.md)."""
    alt = c.poses[0].altitude_m if c.poses[0].altitude_m is not None else cruise_m
    return roofs.descent_radius_m(np.array([p.ne for p in c.poses]), alt,
                                  DESCENT_RADIUS_M + DESCENT_RUN * max(cruise_m - alt, 0.0))


def _cruise_altitudes(scene: Scene, roofs: Roofs, start: np.ndarray, steps: list[Constellation]) -> list[float]:
    """Each leg's altitude; the first is the take-off's (from the ground)."""
    ne = lambda c: np.array([p.ne for p in c.poses])
    alt = lambda c: scene.flight_altitude_m if c.poses[0].altitude_m is None else c.poses[0].altitude_m
    prev_ne, prev_alt, out = np.asarray(start, float), 0.0, []
    for c in steps:
        out.append(roofs.cruise_altitude_m(prev_ne, ne(c), prev_alt, alt(c)))
        prev_ne, prev_alt = ne(c), alt(c)
    return out
