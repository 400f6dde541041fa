"""ground_station/planning/planner.py: a scene in, a plan out; and `mc-gs plan`."""
import json

import numpy as np
import pytest
from conftest import DATA

from ground_station.planning.constellation import Limits, plan_constellations
from ground_station.planning.surfaces import partition, visible_segments
from protocol.plan import _constellation_doc
from ground_station.planning.planner import make_plan
from protocol.errors import MulticoverError
from protocol.plan import parse_plan
from protocol.scene import load_scene, parse_scene

from test_scene import BASE


@pytest.mark.unit
@pytest.mark.parametrize("name", ["paper", "city_block", pytest.param("large_city", marks=pytest.mark.heavy), "sorties"])
def test_shipped_scenes_plan(name):
    s = load_scene(f"scenes/{name}.yaml")
    p = make_plan(s, time_budget_s=0.3)
    assert sorted(p.order) == [c.id for c in p.constellations]
    if name == "paper":
        assert len(p.segments) == 8 and p.planner.optimal
    if name == "large_city":
        assert len(p.constellations) >= 300
    again = parse_plan(json.loads(p.to_json()))
    assert again == p and again.to_doc() == p.to_doc(), "a planned plan round-trips exactly"


@pytest.mark.unit
@pytest.mark.parametrize("name", ["paper", "city_block"])
def test_the_stereo_plans_are_what_they_were_before_k_views(name):
    """The k = 2 constellations in the plane (what the 3D planning starts from), as the
    planner made them before k views and teams existed (tests/data); the walls' rows
    in 3D are the same segments, or halves of them among neighbours (pose_clearance)."""
    scene = load_scene(f"scenes/{name}.yaml").with_depth_model("paper")
    before = json.loads((DATA / f"plan_k2_{name}.json").read_text())
    segments = partition(visible_segments(scene), Limits.of(scene).l_max_m)
    flat = [_constellation_doc(c) for c in plan_constellations(scene, segments)]
    assert flat == before["constellations"]
    doc = make_plan(scene).to_doc()
    pieces = {(tuple(s["start"]), tuple(s["end"]), s["cuboid"], s["face"]) for s in doc["segments"]}
    for wall in before["segments"]:
        a, b = np.asarray(wall["start"]), np.asarray(wall["end"])
        along = lambda p: np.dot(np.asarray(p) - a, b - a) / np.dot(b - a, b - a)
        off = lambda p: abs(np.dot(np.asarray(p) - a, [b[1] - a[1], a[0] - b[0]]))
        on = [along(q) - along(p) for p, q, cub, face in pieces if (cub, face) == (wall["cuboid"], wall["face"])
              and max(off(p), off(q)) < 1e-6 and -1e-9 <= along(p) < along(q) <= 1 + 1e-9]
        assert sum(on) == pytest.approx(1.0, abs=1e-6), wall
    assert len(pieces) >= len(before["segments"])
    assert doc["version"] == 1 and doc["limits"] == before["limits"]


@pytest.mark.unit
@pytest.mark.parametrize("change, needle", [
    ({"views": 3, "start": [[0, 0], [0, 5]]}, "start: needs at least 3 UAVs for 3 views"),
    ({"start": [[0, 0], [0, 5], [5, 0]]}, "start: 3 UAVs do not make teams of 2"),
    ({"start": [[0, 0], [0, 5], [5, 0], [5, 5]]}, "teams 0 and 1 start 5.0 m apart"),
])
def test_teams_that_cannot_be_made_or_kept_apart_are_clear_errors(change, needle):
    with pytest.raises(MulticoverError) as err:
        make_plan(parse_scene({**BASE, **change}))
    assert needle in str(err.value)


@pytest.mark.unit
def test_a_trinocular_plan_has_three_views_with_the_leader_in_the_middle():
    p = make_plan(load_scene("scenes/trinocular.yaml"))
    assert p.version == 2 and p.views == 3 and p.teams[0].uavs == (1, 2, 3)
    again = parse_plan(json.loads(p.to_json()))
    assert again == p
    lim = p.limits
    for c in p.constellations:
        pts = np.array([q.ne for q in c.poses])
        along = (pts - pts[0]) @ (pts[2] - pts[1]) / np.linalg.norm(pts[2] - pts[1])
        assert along[1] < 0 < along[2], "the followers on either side of the leader"
        assert min(np.linalg.norm(a - b) for i, a in enumerate(pts) for b in pts[i + 1:]) >= lim.b_min_m - 1e-6
        assert np.linalg.norm(pts[1:] - pts[0], axis=1).max() <= lim.b_max_m + 1e-6
    assert all(leg.min_overlap >= 0.55 for leg in p.legs)


@pytest.mark.unit
def test_two_teams_split_the_work_and_keep_apart_on_the_planned_timeline():
    from ground_station.planning.team_timeline import closest_approach, team_track
    p = make_plan(load_scene("scenes/two_teams.yaml"), time_budget_s=0.5)
    assert [t.uavs for t in p.teams] == [(1, 2), (3, 4)] and all(t.order for t in p.teams)
    assert sorted(c for t in p.teams for c in t.order) == [c.id for c in p.constellations]
    assert p.makespan_s == max(t.cost_s for t in p.teams)
    waits = [{leg.to: leg.wait_s for leg in p.legs if leg.to in t.order} for t in p.teams]
    tracks = [team_track(t.start, p.steps(i), p.transition, w) for i, (t, w) in enumerate(zip(p.teams, waits))]
    assert closest_approach(tracks).distance_m >= p.min_team_separation_m
    one = make_plan(parse_scene({**load_scene_doc("scenes/two_teams.yaml"), "start": [[0, 0], [0, 10]]}))
    one_team_s = one.planner.objective_value + 3.0 * len(one.constellations)
    assert p.makespan_s < 0.75 * one_team_s, "two teams take well under one team's time"


def load_scene_doc(path):
    import yaml
    return yaml.safe_load(open(path))


@pytest.mark.unit
def test_a_scene_with_too_many_walls_is_refused_before_any_work(monkeypatch):
    import ground_station.planning.planner as planner
    scene = load_scene("scenes/large_city.yaml")
    monkeypatch.setattr(planner, "plan_constellations_3d", lambda *a: pytest.fail("planned anyway"))
    with pytest.raises(MulticoverError, match=r"up to \d+ wall segments.*more than the 100 .*max-segments"):
        make_plan(scene, max_segments=100)


@pytest.mark.unit
@pytest.mark.heavy
def test_walls_solved_by_several_processes_and_legs_checked_so_give_the_same_plan(monkeypatch):
    import ground_station.planning.constellation as constellation
    import ground_station.planning.leg_check as leg_check
    import ground_station.planning.tour_search as tour_search
    searched = tour_search.search                 # the tour by its kicks, not by seconds: the same on a loaded machine
    monkeypatch.setattr(tour_search, "search", lambda *a, **k: searched(*a, **k, kicks=20))
    scene = load_scene("scenes/city_block.yaml")
    serial = make_plan(scene, time_budget_s=120.0)
    monkeypatch.setattr(constellation, "PARALLEL_FROM", 1)
    monkeypatch.setattr(leg_check, "PARALLEL_FROM", 1)
    steps = []
    parallel = make_plan(scene, time_budget_s=120.0,
                         progress=lambda step, done, total: steps.append((step, done, total)))
    assert parallel.constellations == serial.constellations and parallel.legs == serial.legs
    assert parallel.teams == serial.teams
    assert {s for s, _, _ in steps} >= {"walls", "tour", "leg checks"}
    assert all(done <= total for _, done, total in steps) and steps[-1][1] == steps[-1][2]


@pytest.mark.unit
@pytest.mark.heavy
def test_past_the_dense_size_the_tour_is_planned_on_neighbour_lists_and_teams_are_refused(monkeypatch):
    import ground_station.planning.tour as tour
    scene = load_scene("scenes/city_block.yaml")
    dense = make_plan(scene, transitions="paper")
    monkeypatch.setattr(tour, "DENSE_MAX", 5)
    sparse = make_plan(scene, transitions="paper")
    assert sorted(sparse.order) == sorted(dense.order) and sparse.constellations == dense.constellations
    assert sparse.cost_m <= dense.cost_m * 1.05 and sparse.planner.lower_bound <= sparse.cost_m
    assert len(sparse.legs) == 0 and len(make_plan(scene).legs) == len(sparse.order), "smooth legs still checked"
    with pytest.raises(MulticoverError, match="teams and sorties are planned up to 5"):
        make_plan(load_scene("scenes/two_teams.yaml"))
