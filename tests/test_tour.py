"""ground_station/planning/tour.py: the fixed-start open TSP (paper IV-B)."""
import numpy as np
import pytest

from ground_station.planning import tour

pytestmark = pytest.mark.unit


@pytest.mark.parametrize("n", [1, 2, 5, pytest.param(9, marks=pytest.mark.heavy)])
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
    assert abs(tour.path_cost(c, np.array(r.order)) - r.cost) < 1e-6
    assert r.cost >= r.lower_bound - 1e-9


def test_heuristic_is_near_optimal_on_12():
    for seed in range(5):
        c = _instance(12, 100 + seed)
        _, opt = tour.exact(c)
        assert tour.solve(c, "heuristic", time_budget_s=0.1).cost <= opt * 1.01


def test_leg_cost_is_the_longer_uav_leg():
    c = tour.leg_costs(np.array([[0.0, 0.0], [0.0, 10.0]]), np.array([[[3.0, 4.0], [0.0, 30.0]]]))
    assert c[0, 1] == 20.0


def _instance(n, seed):
    rng = np.random.default_rng(seed)
    lead = rng.uniform(0, 300, (n, 2))
    poses = np.stack([lead, lead + rng.uniform(-8, 8, (n, 2))], 1)
    return tour.leg_costs(np.array([[0.0, 0.0], [0.0, 10.0]]), poses)


def test_another_start_changes_only_the_start_row_of_the_leg_times():
    import math
    rng = np.random.default_rng(4)
    poses = rng.uniform(0, 100, (7, 2, 2))
    yaws = rng.uniform(-math.pi, math.pi, (7, 2))
    args = (np.zeros(2), yaws, 4.5, 1.2, math.radians(30))
    a, b = np.array([[0.0, 0.0], [0.0, 10.0]]), np.array([[50.0, -20.0], [50.0, -10.0]])
    direct = tour.leg_times(b, poses, *args)
    moved = tour.with_start(tour.leg_times(a, poses, *args), b, poses, *args)
    assert np.array_equal(moved[:, 1:], direct[:, 1:]), "what a tour from b can use is the same"


def test_the_tour_from_poses_alone_is_as_good_as_on_the_full_matrix_and_above_its_bound():
    from ground_station.planning import tour_search
    rng = np.random.default_rng(3)
    lead = rng.uniform(0, 800, (400, 2))
    poses = np.stack([lead, lead + rng.uniform(-10, 10, (400, 2))], 1)
    start = np.array([[0.0, 0.0], [0.0, 10.0]])
    matrix = tour.leg_costs(start, poses)
    pts = np.concatenate([start[None], poses])
    # the same search on either costs, 100 kicks each: the same work on a loaded machine
    sparse_costs, dense_costs = tour_search.EdgeCosts.of_poses(pts), tour_search.EdgeCosts.of_matrix(matrix)
    _, sparse_cost = tour_search.search(sparse_costs, tour_search.nearest_neighbour(sparse_costs, pts), 60.0, kicks=100)
    _, dense_cost = tour_search.search(dense_costs, tour_search.nearest_neighbour(dense_costs), 60.0, kicks=100)
    assert sparse_cost <= dense_cost * 1.03
    planned = tour.solve_poses(start, poses, time_budget_s=0.3)
    assert sorted(planned.order) == list(range(400))
    assert planned.cost == pytest.approx(tour.route_length(start, poses, planned.order))
    assert tour.lower_bound(matrix) * 0.8 <= planned.lower_bound <= min(planned.cost, dense_cost)


def test_the_local_search_keeps_its_cost_and_polishes_a_subset():
    from ground_station.planning import tour_search
    c = _instance(60, 5)
    costs = tour_search.EdgeCosts.of_matrix(c)
    order, cost = tour_search.search(costs, np.arange(60)[::-1], 0.2, seed=2)
    assert sorted(order) == list(range(60)) and cost == pytest.approx(tour.path_cost(c, order))
    subset = np.array([7, 3, 40, 12, 55, 21, 9])
    polished = tour.local_optimum(c, subset)
    assert sorted(polished) == sorted(subset) and tour.path_cost(c, polished) <= tour.path_cost(c, subset) + 1e-9


def test_the_start_is_left_by_its_row_whatever_its_column_holds():
    """Another team's start: its row is new, its column the first team's (never entered)."""
    c = _instance(30, 8)
    c[1:, 0] = 0.5 * c[1:, 0] + 7.0
    r = tour.solve(c, "heuristic", time_budget_s=0.1)
    assert r.cost == pytest.approx(tour.path_cost(c, np.array(r.order)))
    order = np.array([4, 9, 2, 17, 11, 0, 23])
    polished = tour.local_optimum(c, order)
    assert tour.path_cost(c, polished) <= tour.path_cost(c, order) + 1e-9
