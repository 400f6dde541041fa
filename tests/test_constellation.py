"""ground_station/planning/constellation.py: the stereo pair of one segment (Eq. 5 and its constraints)."""

import numpy as np
import pytest
from test_scene import scene

from ground_station.planning.constellation import Limits, feasible, solve_full, solve_reduced
from ground_station.planning.planner import make_plan
from protocol.errors import PlanningError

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
