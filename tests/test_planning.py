"""Unit tests of scene loading, surfaces, the camera model, constellations and the tour."""
import json
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from ground_station import tour
from ground_station.camera_model import d_max, depth_error, l_max, match_cost, view_angle_deg
from ground_station.constellation import Limits, feasible, solve_full, solve_reduced, cost
from ground_station.plan import load_plan, make_plan, parse_plan
from ground_station.scene import Camera, load_scene, parse_scene
from ground_station.surfaces import partition, visible_segments
from protocol.errors import PlanError, PlanningError, SceneError

BASE = {"name": "t", "flight_altitude_m": 50,
        "camera": {"focal_length_mm": 4.7, "aperture_deg": 60, "resolution_px": 1024},
        "min_resolution_px_per_m": 25, "start": [[0, 0], [0, 10]],
        "cuboids": [{"center": [40, 30], "size": [20, 12], "height_m": 25}]}


def scene(**changes):
    d = json.loads(json.dumps(BASE))
    d.update(changes)
    return parse_scene(d)


def test_paper_numbers():
    cam = Camera(4.7, 60, 1024)
    assert round(d_max(cam, 25), 1) == 35.5 or abs(d_max(cam, 25) - 35.4) < 0.1
    assert abs(l_max(cam, 25) - 20.5) < 0.05


@pytest.mark.parametrize("change, needle", [
    ({"colour": 1}, "colour: unknown key"),
    ({"camera": {"focal_length_mm": 4.7, "aperture_deg": 60}}, "camera.resolution_px: missing"),
    ({"cuboids": [{"center": [0, 0], "size": [-1, 3], "height_m": 2}]}, "cuboids[0].size[0]: must be positive"),
    ({"flight_altitude_m": "high"}, "flight_altitude_m: expected a number"),
    ({"start": [[0, 0]]}, "start: needs at least two"),
    ({"start": [[40, 30], [0, 0]]}, "start[0]: [40.0, 30.0] lies inside cuboids[0]"),
    ({"cuboids": [{"center": [0, 0], "size": [1, 1], "height_m": 1, "roof": 2}]}, "cuboids[0].roof: unknown key"),
    ({"min_resolution_px_per_m": float("nan")}, "min_resolution_px_per_m"),
])
def test_scene_errors_name_the_key(change, needle):
    with pytest.raises(SceneError) as err:
        scene(**change)
    assert needle in str(err.value)


def test_shared_wall_has_no_segment_and_partial_touch_cuts_only_that_part():
    s = scene(cuboids=[{"center": [100, 0], "size": [10, 10], "height_m": 5},
                       {"center": [110, 0], "size": [10, 10], "height_m": 5},
                       {"center": [100, 10], "size": [4, 10], "height_m": 5}])
    segs = visible_segments(s)
    assert not any(abs(g.start[0] - 105) < 1e-6 and abs(g.end[0] - 105) < 1e-6 for g in segs)
    # cuboid 0's east wall (east = 5) is touched by cuboid 2 only on north 98..102
    east = sorted((g for g in segs if g.cuboid == 0 and abs(g.start[1] - 5) < 1e-6 and abs(g.end[1] - 5) < 1e-6),
                  key=lambda g: min(g.start[0], g.end[0]))
    lengths = sorted(round(g.length_m, 2) for g in east)
    assert lengths == [3.0, 3.0]
    for g in segs:
        mid = (np.add(g.start, g.end)) / 2
        assert np.dot(g.normal, mid - np.asarray(s.cuboids[g.cuboid].center)) > 0


def test_partition_fewest_equal_parts():
    s = scene(cuboids=[{"center": [100, 0], "size": [50, 10], "height_m": 5}])
    parts = partition(visible_segments(s), 20.48)
    long_parts = [p for p in parts if p.length_m > 11]
    assert len(long_parts) == 6 and all(abs(p.length_m - 50 / 3) < 1e-9 for p in long_parts)


def test_depth_error_grows_with_distance_and_shrinks_with_baseline():
    cam = Camera(4.7, 60, 1024)
    s = np.linspace(0, 10, 11)
    near = depth_error(cam, 3, 7, 10, s).mean()
    far = depth_error(cam, 3, 7, 20, s).mean()
    wide = depth_error(cam, 1, 9, 10, s).mean()
    assert far > near > wide > 0


def test_match_cost_is_zero_at_zero_and_increasing():
    assert match_cost(0.0) == 0.0
    assert match_cost(10.0) < match_cost(20.0)
    assert abs(view_angle_deg(2 * 50 * math.tan(math.radians(5)), 50) - 10) < 1e-9


@pytest.mark.parametrize("seed", range(60))
def test_constraints_hold_on_random_segments(seed):
    rng = np.random.default_rng(seed)
    s = scene(weights={"depth": float(rng.uniform(0.1, 5)), "match": float(rng.uniform(0.1, 5))},
              flight_altitude_m=float(rng.uniform(20, 100)))
    lim = Limits.of(s)
    length = float(rng.uniform(0.5, lim.l_max_m))
    sol = solve_reduced(s, length, lim)
    assert feasible(lim, length, sol.x1, sol.y1, sol.x2)
    full = solve_full(s, length, lim, start=(0.0, lim.d_max_m * 0.9, length))
    assert sol.total <= full.total * (1 + 1e-3) + 1e-9


def test_optimum_moves_the_right_way():
    base = solve_reduced(scene(weights={"depth": 1.0, "match": 0.2}), 10.0)
    more_match = solve_reduced(scene(weights={"depth": 1.0, "match": 2.0}), 10.0)
    assert more_match.x2 - more_match.x1 < base.x2 - base.x1
    low_res = scene(weights={"depth": 1.0, "match": 0.2},
                    camera={"focal_length_mm": 4.7, "aperture_deg": 60, "resolution_px": 512})
    low = solve_reduced(low_res, 10.0)
    assert low.x2 - low.x1 > base.x2 - base.x1


def test_infeasible_segment_is_reported():
    s = scene(min_distance_m=40.0)
    with pytest.raises(PlanningError, match="segment"):
        make_plan(s)


def _instance(n, seed):
    rng = np.random.default_rng(seed)
    lead = rng.uniform(0, 300, (n, 2))
    poses = np.stack([lead, lead + rng.uniform(-8, 8, (n, 2))], 1)
    return tour.leg_costs(np.array([[0.0, 0.0], [0.0, 10.0]]), poses)


@pytest.mark.parametrize("n", [1, 2, 5, 9])
def test_exact_matches_brute_force(n):
    import itertools
    c = _instance(n, n)
    best = min(tour.path_cost(c, np.array(p)) for p in itertools.permutations(range(n)))
    order, value = tour.exact(c)
    assert abs(value - best) < 1e-9 and abs(tour.path_cost(c, order) - best) < 1e-9


@pytest.mark.parametrize("method", ["heuristic", "genetic"])
def test_tours_are_permutations_and_above_lower_bound(method):
    c = _instance(40, 3)
    r = tour.solve(c, method, time_budget_s=0.2)
    assert sorted(r.order) == list(range(40))
    assert abs(tour.path_cost(c, np.array(r.order)) - r.cost_m) < 1e-6
    assert r.cost_m >= r.lower_bound_m - 1e-9


def test_heuristic_is_near_optimal_on_12():
    for seed in range(5):
        c = _instance(12, 100 + seed)
        _, opt = tour.exact(c)
        assert tour.solve(c, "heuristic", time_budget_s=0.1).cost_m <= opt * 1.01


def test_leg_cost_is_the_longer_uav_leg():
    c = tour.leg_costs(np.array([[0.0, 0.0], [0.0, 10.0]]), np.array([[[3.0, 4.0], [0.0, 30.0]]]))
    assert c[0, 1] == 20.0


@pytest.mark.parametrize("name", ["paper", "city_block", "large_city"])
def test_shipped_scenes_plan(name):
    s = load_scene(f"scenes/{name}.yaml")
    p = make_plan(s, time_budget_s=0.3)
    assert sorted(p.order) == [c.id for c in p.constellations]
    if name == "paper":
        assert len(p.segments) == 8 and p.raw["planner"]["optimal"]
    if name == "large_city":
        assert len(p.constellations) >= 300
    again = parse_plan(json.loads(p.to_json()))
    assert again.order == p.order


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


def test_mc_gs_plan_cli(tmp_path):
    out, png = tmp_path / "p.json", tmp_path / "p.png"
    r = subprocess.run([sys.executable, "-m", "ground_station.cli", "plan", "scenes/paper.yaml",
                        "--out", str(out), "--plot", str(png)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["version"] == 1 and png.stat().st_size > 10_000
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**BASE, "cuboids": "none"}))
    r = subprocess.run([sys.executable, "-m", "ground_station.cli", "plan", str(bad), "--out",
                        str(tmp_path / "x.json")], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "cuboids: expected a list" in r.stderr
    assert not (tmp_path / "x.json").exists()
