"""ground_station/planning/sorties.py and the planner with a battery: a team's order cut into sorties."""
import itertools
import json
from dataclasses import replace

import numpy as np
import pytest
from conftest import DATA

from ground_station.planning import sorties as sp
from ground_station.planning.planner import make_plan
from ground_station.planning.team_timeline import closest_approach
from protocol.errors import PlanError, PlanningError
from protocol.plan import parse_plan
from protocol.scene import Battery, load_scene

pytestmark = pytest.mark.unit

MODEL = sp.SortieModel(takeoff_s=20.0, landing_s=30.0, capture_s=3.0, swap_s=60.0, budget_j=150.0, capture_j=3.0)
BUDGET_S = 200.0             # at 1 W: the energy is the time less the take-off and landing


def _times(n: int, seed: int = 3) -> sp.LegCosts:
    """Leg times between random points, node 0 the start; their energy at 1 W."""
    pts = np.random.default_rng(seed).uniform(-150, 150, (n + 1, 2))
    pts[0] = 0.0
    return sp.LegCosts.of_times(np.linalg.norm(pts[:, None] - pts[None], axis=-1) / 4.5)


def _every_cut(order, times, model) -> float:
    """Brute force: the best of every way to cut ``order``."""
    best = np.inf
    for k in range(len(order)):
        for cuts in itertools.combinations(range(1, len(order)), k):
            parts = np.split(np.array(order), cuts)
            if all(sp.sortie_energy_j(times, p, model) <= model.budget_j for p in parts):
                best = min(best, sp.total_s(parts, times, model))
    return best


def test_the_cut_of_a_tour_is_the_best_of_every_cut_and_each_sortie_fits():
    times, order = _times(9), list(range(9))
    cut = sp.split(order, times, MODEL)
    assert cut.total_s == pytest.approx(_every_cut(order, times, MODEL), abs=1e-3)
    assert [c for s in cut.sorties for c in s] == order and max(cut.times_s) <= BUDGET_S
    greedy = sp.greedy_split(order, times, MODEL)
    assert greedy.total_s >= cut.total_s - 1e-9 and max(greedy.times_s) <= BUDGET_S


def test_the_routing_search_never_does_worse_than_the_cut():
    times = _times(40, seed=5)
    order = list(range(40))
    cut = sp.split(order, times, MODEL)
    best = sp.plan_sorties(order, times, MODEL, time_budget_s=0.5)
    assert best.total_s <= cut.total_s + 1e-9 and max(best.times_s) <= BUDGET_S
    assert sorted(c for s in best.sorties for c in s) == order, "every constellation in one sortie, once"


def test_a_constellation_beyond_one_battery_is_named():
    legs = _times(5)
    legs.energy_j[0, 3] = legs.energy_j[3, 0] = 90.0        # 3 + 2 x 90 > 150
    with pytest.raises(PlanningError, match=r"constellations 2 \(122 %\) of the pack less its reserve"):
        sp.check_reachable([legs], MODEL, [0, 1, 2, 3, 4])


def test_a_plan_with_a_battery_carries_its_sorties_and_reads_back():
    plan = make_plan(load_scene(DATA / "one_building_sorties.yaml"))
    team = plan.teams[0]
    assert plan.version == 2 and len(team.sorties) == 2 and plan.battery.endurance_s == 120
    assert tuple(c for s in team.sorties for c in s) == team.order
    assert len(team.sortie_times_s) == 2 and max(team.sortie_energy_pct) <= 100 * (1 - plan.battery.reserve)
    again = parse_plan(json.loads(plan.to_json()))
    assert again.teams[0].sorties == team.sorties and again.battery == plan.battery
    firsts = {s[0] for s in team.sorties}
    legs = {leg.to: leg for leg in plan.legs}
    assert set(legs) == set(team.order) and all(legs[c].min_overlap > 0.5 for c in firsts), "legs out from home"


def test_sorties_that_do_not_make_the_order_are_refused_by_name():
    doc = json.loads(make_plan(load_scene(DATA / "one_building_sorties.yaml")).to_json())
    doc["teams"][0]["sorties"] = [doc["teams"][0]["sorties"][0]]
    with pytest.raises(PlanError, match=r"teams\[0\].sorties: the sorties must .* make the team's order"):
        parse_plan(doc)


def test_two_teams_with_a_battery_fly_sorties_and_stay_apart():
    scene = load_scene("scenes/two_teams.yaml")
    plan = make_plan(replace(scene, battery=Battery(180.0, 0.2, 30.0)), time_budget_s=0.5)
    assert all(t.sorties and tuple(c for s in t.sorties for c in s) == t.order for t in plan.teams)
    assert any(len(t.sorties) > 1 for t in plan.teams)
    from ground_station.planning.team_timeline import GroundTime, home_leg, team_legs, track_of
    tracks = []
    for t in plan.teams:
        steps = [plan.by_id[c] for c in t.order]
        cuts = frozenset(s[0] for s in t.sorties[1:])
        waits = {leg.to: leg.wait_s for leg in plan.legs if leg.to in t.order}
        tracks.append(track_of(t.start, team_legs(t.start, steps, plan.transition, cuts, GroundTime(35.0, 30.0, 15.0)), waits,
                               home=home_leg(t.start, steps, plan.transition)))
    assert closest_approach(tracks).distance_m >= plan.min_team_separation_m - 1e-6


def test_a_teams_sorties_fly_only_its_own_share_of_the_constellations():
    times = _times(30, seed=7)
    share = list(range(0, 30, 2))                      # the other half is another team's
    best = sp.plan_sorties(share, times, MODEL, time_budget_s=0.5)
    assert sorted(c for s in best.sorties for c in s) == share and len(best.sorties) >= 2
    assert best.total_s < 0.9 * sp.split(share, times, MODEL).total_s, "reordered: the share's order is a bad one"


def priced_by_time_in_the_wind(scene) -> tuple[list[float], object]:
    """The time-based plan's sorties priced by the energy model in the scene's wind (% of a
    pack), and that plan."""
    from ground_station.planning import planner
    by_time = make_plan(scene, sortie_energy_model=False)
    starts, consts = [np.asarray(scene.start, float)], list(by_time.constellations)
    poses = np.array([[q.ne for q in c.poses] for c in consts])
    yaws = np.radians([[q.yaw_deg for q in c.poses] for c in consts])
    times = planner._leg_times(starts, poses, yaws, by_time.transition)
    (legs,), model = planner.sortie_costs(scene, starts, consts, times, True)
    return [100 * sp.sortie_energy_j(legs, s, model) / model.pack_j for s in by_time.teams[0].sorties], by_time


def test_in_8_m_s_of_wind_the_plan_by_time_would_land_below_the_reserve_and_by_energy_it_does_not():
    """280 m out into 8 m/s of wind on a 310 s pack: the plan by time flies the building in
    one sortie that, priced in the wind, uses more than the pack less its reserve; the plan
    by energy cuts two that fit."""
    scene = load_scene(DATA / "far_building_wind.yaml")
    priced, by_time = priced_by_time_in_the_wind(scene)
    assert len(by_time.teams[0].sorties) == 1 and max(priced) > 80.0
    plan = make_plan(scene)
    assert len(plan.teams[0].sorties) == 2 and max(plan.teams[0].sortie_energy_pct) < 80.0


def test_a_sortie_is_priced_with_the_waits_it_hovers_through_not_the_one_before_it_on_the_ground():
    from ground_station.planning.planner import _hovering_through
    from protocol.plan import Team
    model = replace(MODEL, pack_j=200.0)                          # 1 W of hover (3 J a 3 s capture)
    team = Team(0, (1, 2), ((0.0, 0.0), (0.0, 4.0)), (0, 1, 2, 3), sorties=((0, 1), (2, 3)),
                sortie_times_s=(100.0, 90.0), sortie_energy_pct=(40.0, 35.0))
    priced = _hovering_through(team, {1: 20.0, 2: 50.0}, model)
    assert priced.sortie_times_s == (120.0, 90.0), "the wait before sortie 2's first leg is on the pads"
    assert priced.sortie_energy_pct == (50.0, 35.0), "20 s of hover at 1 W is 10 % of a 200 J pack"
