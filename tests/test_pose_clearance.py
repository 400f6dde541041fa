"""ground_station/planning/pose_clearance.py: no camera inside or against a neighbour,
and sight lines that other buildings cut."""

import numpy as np
import pytest
import shapely
from test_scene import scene

from ground_station.planning.constellation import Limits, solve_views
from ground_station.planning.planner import make_plan
from ground_station.planning.pose_clearance import Surroundings
from ground_station.planning.roof_clearance import ROOF_CLEARANCE_M
from ground_station.planning.surfaces import partition, visible_segments
from protocol.scene import DEFAULT_MIN_DISTANCE_M
from ground_station.planning.wall_rows import row_penalty, solve_rows
from ground_station.reports.run_report import Track, building_distance_m

pytestmark = pytest.mark.unit

ONE = [{"center": [0, 0], "size": [10, 10], "height_m": 20}]
# city_block's inner corner: the taller building's face sticks 4 m out beyond its neighbour's
CORNER = [{"center": [34, 14], "size": [28, 28], "height_m": 25},
          {"center": [36, 42], "size": [32, 28], "height_m": 22}]
# city_block's gap: a 40 m wall with a block of 22-25 m buildings 23-27 m in front of it
GAP = [{"center": [90, 20], "size": [30, 40], "height_m": 40}] + CORNER


def test_a_pose_inside_or_beside_a_neighbour_is_unsafe_and_one_well_over_its_roof_is_not():
    around = Surroundings(scene(cuboids=ONE, start=[[-40, 0], [-40, 10]]))
    ne = [[0, 0], [6.5, 0], [5 + DEFAULT_MIN_DISTANCE_M + 1, 0], [0, 0], [0, 0]]
    alt = [15, 15, 15, 20 + ROOF_CLEARANCE_M + 1, 20 + ROOF_CLEARANCE_M - 1]
    assert around.unsafe(np.array(ne), np.array(alt)).tolist() == [True, True, False, False, True]


def test_a_sight_line_through_a_building_is_blocked_and_over_it_or_onto_its_wall_it_is_not():
    around = Surroundings(scene(cuboids=ONE, start=[[-40, 0], [-40, 10]]))
    frm = np.array([[-20, 0, -10], [-20, 0, -30], [-20, 0, -10], [-20, 0, -30]], float)
    to = np.array([[20, 0, -10], [20, 0, -30], [-5, 0, -10], [20, 0, 0]], float)
    assert around.blocked(frm, to).tolist() == [True, False, False, True]


@pytest.mark.parametrize("cuboids", [CORNER, GAP], ids=["corner", "gap"])
def test_walls_among_neighbours_are_captured_clear_of_them(cuboids):
    sc = scene(cuboids=cuboids, start=[[-20, -20], [-20, -10]], flight_altitude_m=50)
    plan = make_plan(sc)
    walls = {(s.start, s.end) for s in partition(visible_segments(sc), Limits.of(sc).l_max_m)}
    captured = {c.segment for c in plan.constellations}
    assert all(s.id in captured for s in plan.segments)
    pieces = [(s.start, s.end) for s in plan.segments]
    assert set(pieces) != walls or cuboids is CORNER, "the wall across the gap is captured in pieces"
    outlines = [(shapely.Polygon(c.corners()), c.height_m) for c in plan.cuboids]
    for c in plan.constellations:
        for p in c.poses:
            for outline, height in outlines:
                away = outline.distance(shapely.Point(p.ne))
                assert away >= sc.min_distance_m - 1e-6 or p.altitude_m >= height + ROOF_CLEARANCE_M - 1e-6, \
                    f"constellation {c.id}: a camera {away:.2f} m from a {height} m building at {p.altitude_m} m"


def test_without_the_neighbours_the_same_wall_was_planned_inside_one():
    sc = scene(cuboids=CORNER, start=[[-20, -20], [-20, -10]], flight_altitude_m=50)
    plan = make_plan(sc)
    sliver = next(s for s in plan.segments if abs(s.length_m - 4.0) < 0.01)
    lim = Limits.of(sc)
    alone = solve_rows(sc, lim, 4.0, 22.0, sc.views, solve_views(sc, 4.0, sc.views, lim))
    judge = Surroundings(sc).judge(sliver)
    assert max(row_penalty(r, judge) for r in alone) == np.inf
    assert max(row_penalty(r, judge) for r in solve_rows(sc, lim, 4.0, 22.0, sc.views,
                                                        solve_views(sc, 4.0, sc.views, lim), judge)) == 0


def test_the_run_report_measures_how_near_a_building_each_uav_flew_by_truth():
    plan = make_plan(scene(cuboids=ONE, start=[[-40, 0], [-40, 10]]))
    t = np.arange(0, 10, 0.01)
    past_the_wall = np.column_stack([np.full_like(t, -7.5), np.linspace(-20, 20, len(t)), np.full_like(t, -12)])
    over_the_roof = np.column_stack([np.zeros_like(t), np.linspace(-20, 20, len(t)), np.full_like(t, -23)])
    far = np.column_stack([np.full_like(t, -60), np.zeros_like(t), np.full_like(t, -12)])
    track = lambda pos: Track(t, pos, np.zeros_like(pos), np.zeros_like(pos))
    assert building_distance_m(plan, {1: track(past_the_wall), 2: track(far)}) == pytest.approx(2.5, abs=0.01)
    assert building_distance_m(plan, {1: track(over_the_roof)}) == pytest.approx(3.0, abs=0.01)
    assert building_distance_m(plan, {1: track(far)}) is None
