"""protocol/plan.py: the plan file's one parser and writer, versions 1 and 2."""
from __future__ import annotations

import copy
import json

import pytest
from conftest import DATA

from ground_station.planning.planner import make_plan
from protocol.errors import PlanError
from protocol.plan import (
    DEFAULT_TRANSITIONS,
    TransitionLimits,
    load_plan,
    parse_plan,
    parse_plan_text,
)
from protocol.scene import load_scene

pytestmark = pytest.mark.unit

V1 = {"version": 1, "scene": "two-buildings",
      "camera": {"focal_length_mm": 4.7, "aperture_deg": 60, "resolution_px": 1024},
      "min_resolution_px_per_m": 25, "flight_altitude_m": 50,
      "limits": {"d_max_m": 35.47, "l_max_m": 20.48, "b_max_m": 20.48},
      "start": [[0.0, 0.0], [0.0, 10.0]],
      "segments": [{"id": 0, "start": [30.0, 24.0], "end": [50.0, 24.0], "cuboid": 0, "face": 0}],
      "constellations": [{"id": 0, "segment": 0,
                          "poses": [{"x": 34.1, "y": 2.5, "yaw_deg": 90.0}, {"x": 45.9, "y": 2.5, "yaw_deg": 90.0}],
                          "baseline_m": 11.8, "distance_m": 21.5,
                          "cost": {"depth": 0.21, "match": 0.83, "total": 1.04}}],
      "order": [0], "leader_path_m": 0.0, "cost_m": 0.0,
      "planner": {"tour": "exact", "optimal": True, "time_s": 0.01}}


def _pose(x, y):
    return {"x": x, "y": y, "yaw_deg": 90, "lat_deg": 47.39771, "lon_deg": 8.54561, "alt_amsl_m": 538.0}


V2 = {"version": 2, "scene": "trio", "views": 3, "flight_altitude_m": 50,
      "origin": {"lat_deg": 47.3977, "lon_deg": 8.5456, "alt_amsl_m": 488.0},
      "uavs": [1, 2, 3, 4, 5, 6],
      "teams": [{"id": 0, "uavs": [1, 2, 3], "start": [[0, 0], [0, 10], [0, 20]], "order": [1, 0], "cost_s": 151.2},
                {"id": 1, "uavs": [4, 5, 6], "start": [[10, 0], [10, 10], [10, 20]], "order": [2], "cost_s": 149.0}],
      "makespan_s": 151.2, "min_team_separation_m": 12.0,
      "constellations": [{"id": i, "segment": i, "poses": [_pose(i, 0), _pose(i, 5), _pose(i, 10)]}
                         for i in range(3)]}


def test_the_design_example_reads_as_one_team_of_two():
    p = parse_plan(copy.deepcopy(V1))
    assert p.version == 1 and p.views == 2 and p.uavs == (1, 2) and p.order == (0,)
    assert p.teams[0].start == ((0.0, 0.0), (0.0, 10.0))
    assert p.transitions == DEFAULT_TRANSITIONS and p.transition == TransitionLimits()
    assert p.offset(0).tolist() == pytest.approx([11.8, 0.0])
    assert p.baseline_dip(0) == 0.0 and p.planner.optimal


def test_version_2_has_teams_views_and_geodetic_poses():
    p = parse_plan(copy.deepcopy(V2))
    assert p.version == 2 and p.views == 3 and p.uavs == (1, 2, 3, 4, 5, 6)
    assert [t.order for t in p.teams] == [(1, 0), (2,)]
    assert p.team_of(5) == (p.teams[1], 1)
    assert p.constellation(2).poses[2].lat_deg == 47.39771 and p.origin.alt_amsl_m == 488.0
    assert p.min_team_separation_m == 12.0 and p.makespan_s == 151.2
    assert [c.id for c in p.steps(1)] == [2]
    with pytest.raises(PlanError, match="no UAV 9"):
        p.team_of(9)


@pytest.mark.parametrize("doc", [V1, V2], ids=["v1", "v2"])
def test_plans_round_trip(doc):
    p = parse_plan(copy.deepcopy(doc))
    assert parse_plan(json.loads(p.to_json())) == p


@pytest.mark.parametrize("change, needle", [
    ({"version": 3}, "version: expected one of [1, 2]"),
    ({"version": True}, "version"),
    ({"order": [0, 0]}, "order: every constellation id"),
    ({"uavs": [1, 1]}, "uavs: expected 2 different"),
    ({"uavs": [1, 2, 3]}, "uavs: expected 2 different"),
    ({"start": [[0, 0]]}, "start: needs the start of each of its 2 UAVs"),
    ({"transitions": "teleport"}, "transitions: 'teleport' is not one of paper, smooth"),
    ({"transition": {"speed_m_s": 0}}, "transition.speed_m_s: must be positive"),
    ({"legs": [{"to": 0, "baseline_dip": 2.0}]}, "legs[0].baseline_dip: 2 is above 0.9"),
    ({"flight_altitude_m": -5}, "flight_altitude_m: must be positive"),
    ({"constellations": [{"id": 0, "poses": [{"x": 1, "y": 2, "yaw_deg": 0}]}]}, "constellations[0].poses: expected 2"),
])
def test_v1_errors_name_the_field(change, needle):
    doc = {**copy.deepcopy(V1), **change}
    with pytest.raises(PlanError) as err:
        parse_plan(doc)
    assert needle in str(err.value)


@pytest.mark.parametrize("mutate, needle", [
    (lambda d: d["teams"][1].update(uavs=[3, 5, 6]), "teams: a UAV is in more than one team"),
    (lambda d: d["teams"][1].update(order=[2, 0]), "every constellation id must be in exactly one order"),
    (lambda d: d["teams"][0].update(uavs=[1, 2]), "teams[0].uavs: expected 3 different"),
    (lambda d: d["teams"][0].update(colour="red"), "teams[0].colour: unknown key"),
    (lambda d: d.update(uavs=[1, 2, 3]), "uavs: [1, 2, 3] are not the teams' UAVs"),
    (lambda d: d["constellations"][0]["poses"][0].update(lat_deg=123.0), "poses[0].lat_deg: 123.0 is not a latitude"),
    (lambda d: d.update(views=5), "views: 5 is above 4"),
])
def test_v2_errors_name_the_field(mutate, needle):
    doc = copy.deepcopy(V2)
    mutate(doc)
    with pytest.raises(PlanError) as err:
        parse_plan(doc)
    assert needle in str(err.value)


def test_plan_files_name_the_file(tmp_path):
    bad = tmp_path / "p.json"
    bad.write_text("{not json")
    with pytest.raises(PlanError, match="p.json: not valid JSON"):
        load_plan(bad)
    with pytest.raises(PlanError, match="missing.json"):
        load_plan(tmp_path / "missing.json")
    with pytest.raises(PlanError, match="^upload: version"):
        parse_plan_text(json.dumps({**V1, "version": 0}), "upload")


def test_a_plan_of_the_test_scene_names_its_pair():
    p = make_plan(load_scene(DATA / "one_building.yaml"), uavs=(3, 4))
    assert p.uavs == (3, 4) and p.teams[0].uavs == (3, 4) and len(p.legs) == len(p.order)


def test_plan_loader_names_bad_fields(tmp_path):
    p = make_plan(load_scene("scenes/paper.yaml"))
    doc = json.loads(p.to_json())
    doc["constellations"][0]["poses"][0]["x"] = "far"
    with pytest.raises(PlanError, match=r"constellations\[0\].poses\[0\].x"):
        parse_plan(doc)
    doc = json.loads(p.to_json())
    doc["order"] = doc["order"][:-1]
    with pytest.raises(PlanError, match="order"):
        parse_plan(doc)
    f = tmp_path / "trunc.json"
    f.write_text(p.to_json()[:100])
    with pytest.raises(PlanError, match="not valid JSON"):
        load_plan(f)
