"""ground_station/planning/team_routes.py: the constellations split among teams for the least makespan."""
import numpy as np
import pytest

from ground_station.planning import tour
from ground_station.planning.team_routes import route_teams, team_cost_s

pytestmark = pytest.mark.unit


def _costs(starts, points):
    return [tour.leg_costs(np.array([s]), np.array(points)[:, None]) / 5.0 for s in starts]    # 5 m/s


def test_two_teams_take_the_two_clusters_near_their_starts():
    rng = np.random.default_rng(3)
    west = rng.uniform([0, -200], [50, -150], (10, 2))
    east = rng.uniform([0, 150], [50, 200], (10, 2))
    costs = _costs([(0, -100), (0, 100)], np.vstack([west, east]))
    r = route_teams(costs, capture_s=3.0, time_budget_s=0.5)
    assert sorted(r.orders[0]) == list(range(10)) and sorted(r.orders[1]) == list(range(10, 20))
    assert r.makespan_s == pytest.approx(max(team_cost_s(c, o, 3.0) for c, o in zip(costs, r.orders)))
    single = route_teams(costs[:1], capture_s=3.0)
    assert r.makespan_s < 0.6 * single.makespan_s


def test_one_team_is_the_single_tour():
    pts = np.random.default_rng(0).uniform(0, 100, (9, 2))
    costs = _costs([(0, 0)], pts)
    r = route_teams(costs, capture_s=0.0)
    assert r.method == "exact" and r.costs_s[0] == pytest.approx(tour.solve(costs[0]).cost)
