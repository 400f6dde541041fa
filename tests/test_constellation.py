"""ground_station/planning/constellation.py: the stereo pair of one segment (Eq. 5 and its constraints)."""

import numpy as np
import pytest
from test_scene import scene

from ground_station.planning.constellation import Limits, feasible, solve_full, solve_reduced
from ground_station.planning.planner import make_plan

pytestmark = pytest.mark.unit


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


def test_optimum_moves_the_right_way_with_the_papers_bound():
    paper = {"model": "paper"}
    base = solve_reduced(scene(weights={"depth": 1.0, "match": 0.2}, error_budget=paper), 10.0)
    more_match = solve_reduced(scene(weights={"depth": 1.0, "match": 2.0}, error_budget=paper), 10.0)
    assert more_match.x2 - more_match.x1 < base.x2 - base.x1
    low_res = scene(weights={"depth": 1.0, "match": 0.2}, error_budget=paper,
                    camera={"focal_length_mm": 4.7, "aperture_deg": 60, "resolution_px": 512})
    low = solve_reduced(low_res, 10.0)
    assert low.x2 - low.x1 > base.x2 - base.x1


def test_with_the_whole_budget_a_worse_relative_position_asks_for_a_longer_baseline():
    b = lambda **kw: (lambda r: r.x2 - r.x1)(solve_reduced(scene(**kw), 10.0))
    assert b(error_budget={"baseline_m": 0.005}) < b() < b(error_budget={"baseline_m": 0.04})
    assert b(weights={"depth": 1.0, "match": 2.0}) < b()
    assert b() > 2 * b(error_budget={"model": "paper"}), "the budget's pose terms fall with the baseline"


def test_the_budget_trades_the_baseline_against_the_downward_overlap_on_one_wall():
    from ground_station.planning.wall_rows import ALTITUDE_STEP_M, min_altitude_for_overlap
    wall = [{"center": [40.0, 30.0], "size": [12.0, 30.0], "height_m": 12.0}]
    wide, narrow = (make_plan(scene(downward_camera={"hfov_deg": h}, cuboids=wall)) for h in (60.0, 20.0))
    reach = lambda p: max(c.baseline_m for c in p.constellations)
    assert reach(narrow) < 0.85 * reach(wide), "a narrow downward view keeps the pair closer"
    s = scene(downward_camera={"hfov_deg": 20.0}, cuboids=wall)
    for c in narrow.constellations:
        least = min_altitude_for_overlap(s, c.baseline_m)
        assert least - 1e-6 <= narrow.altitude_m(c.poses[0]) <= least + 2 * ALTITUDE_STEP_M, \
            "the longest baseline that the downward overlap allows at the capture altitude"
