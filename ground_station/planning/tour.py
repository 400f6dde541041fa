"""The capturing sequence (paper IV-B): a fixed-start open TSP over constellations.

A leg's cost is the longer of the UAVs' straight-line distances. Node 0 of every
cost matrix is the start; a tour is an order of the nodes 1..n that begins after it.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import minimum_spanning_tree
from scipy.spatial import Delaunay

from protocol.transition import path_scale_m, trapezoid_duration_s, turn_duration_s

from . import tour_search

EXACT_MAX = 13
RESTART_NODES, RESTARTS_MAX = 400, 10     # the heuristic restarts 400 // n times (at most 10)
BUDGET_SHARE = 0.98           # of what is left of the budget, for the search (the rest: setting up, the result)
DENSE_MAX = 2000       # more constellations: no n x n matrices (:func:`solve_poses`)


@dataclass(frozen=True)
class TourResult:
    order: tuple[int, ...]      # constellation indices 0..n-1 in visiting order
    cost: float                 # in the cost matrix's unit: metres (paper) or seconds (smooth legs)
    method: str                 # exact | heuristic | genetic
    optimal: bool
    lower_bound: float          # the same unit
    time_s: float

    @property
    def gap(self) -> float:
        """Relative gap to the lower bound (0 when proven optimal)."""
        return 0.0 if self.optimal else (self.cost - self.lower_bound) / max(self.lower_bound, 1e-9)


def leg_costs(start: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """(n+1)x(n+1) costs: node 0 is the start, node i+1 constellation i.

    ``start`` is (k, 2): each UAV's start; ``poses`` (n, k, 2): each UAV's pose per
    constellation. Cost = the longest of the k UAVs' straight legs.
    """
    pts = np.concatenate([start[None], poses], axis=0)            # (n+1, k, 2)
    diff = pts[:, None, :, :] - pts[None, :, :, :]
    return np.sqrt((diff ** 2).sum(-1)).max(-1)


def leg_times(start: np.ndarray, poses: np.ndarray, start_yaw: np.ndarray, yaws: np.ndarray,
              speed_m_s: float, accel_m_s2: float, yaw_rate_rad_s: float) -> np.ndarray:
    """(n+1)x(n+1) flight times of smooth transitions (:mod:`protocol.transition`) of k
    UAVs, the leader first: the longest UAV path flown rest to rest under the speed and
    acceleration limits, or the heading turn, whichever takes longer."""
    pts, y = _nodes(start, poses, start_yaw, yaws)
    return np.array([_time_row(pts, y, i, speed_m_s, accel_m_s2, yaw_rate_rad_s)   # a row at a time: memory
                     for i in range(len(pts))])                                 # stays small


def with_start(times: np.ndarray, start: np.ndarray, poses: np.ndarray, start_yaw: np.ndarray, yaws: np.ndarray,
               speed_m_s: float, accel_m_s2: float, yaw_rate_rad_s: float) -> np.ndarray:
    """:func:`leg_times` from another start: only the start's row is new (the rest, between
    constellations, is every team's; a tour never returns to node 0, so its column is kept)."""
    pts, y = _nodes(start, poses, start_yaw, yaws)
    out = times.copy()
    out[0] = _time_row(pts, y, 0, speed_m_s, accel_m_s2, yaw_rate_rad_s)
    return out


def _nodes(start, poses, start_yaw, yaws) -> tuple[np.ndarray, np.ndarray]:
    """Every node's positions (n+1, k, 2) and headings (n+1, k), node 0 the start."""
    return np.concatenate([start[None], poses], axis=0), np.concatenate([start_yaw[None], yaws], axis=0)


def _time_row(pts: np.ndarray, y: np.ndarray, i: int, speed_m_s: float, accel_m_s2: float,
              yaw_rate_rad_s: float) -> np.ndarray:
    leader, offsets = pts[:, 0], pts[:, 1:] - pts[:, :1]           # (n+1, 2), (n+1, k-1, 2)
    scale = np.max([path_scale_m(leader - leader[i], np.broadcast_to(offsets[i, m], offsets[:, m].shape),
                                 offsets[:, m]) for m in range(offsets.shape[1])], axis=0)
    return np.maximum(trapezoid_duration_s(scale, speed_m_s, accel_m_s2),
                      turn_duration_s(np.broadcast_to(y[i], y.shape), y, yaw_rate_rad_s))


def path_cost(cost: np.ndarray, order: np.ndarray) -> float:
    nodes = np.concatenate([[0], np.asarray(order) + 1])
    return float(cost[nodes[:-1], nodes[1:]].sum())


def lower_bound(cost: np.ndarray) -> float:
    """Minimum spanning tree weight: every open path from the start is a spanning tree."""
    w = cost + 1e-12
    np.fill_diagonal(w, 0.0)
    return float(minimum_spanning_tree(w).sum())


def exact(cost: np.ndarray) -> tuple[np.ndarray, float]:
    """Held-Karp dynamic programme over subsets, vectorised per subset size."""
    n = cost.shape[0] - 1
    if n == 0:
        return np.zeros(0, int), 0.0
    c = cost[1:, 1:]
    full = 1 << n
    dp = np.full((full, n), np.inf)
    parent = np.full((full, n), -1, dtype=np.int16)
    for j in range(n):
        dp[1 << j, j] = cost[0, j + 1]
    masks = np.arange(full)
    popcount = np.array([bin(m).count("1") for m in range(full)])
    for size in range(2, n + 1):
        for mask in masks[popcount == size]:
            members = [j for j in range(n) if mask >> j & 1]
            for j in members:
                prev = mask ^ (1 << j)
                cand = dp[prev] + c[:, j]
                k = int(np.argmin(cand))
                dp[mask, j], parent[mask, j] = cand[k], k
    last = int(np.argmin(dp[full - 1]))
    best = float(dp[full - 1, last])
    order, mask = [], full - 1
    while last >= 0:
        order.append(last)
        prev = int(parent[mask, last])
        mask ^= 1 << last
        last = prev
    return np.array(order[::-1]), best


def local_optimum(cost: np.ndarray, order: np.ndarray) -> np.ndarray:
    """``order`` (of any of the matrix's nodes) improved by 2-opt and Or-opt until no move
    on the neighbour lists helps."""
    order = np.asarray(order, int)
    if len(order) < 3:
        return order
    nodes = np.concatenate([[0], order + 1])
    sub = tour_search.EdgeCosts.of_matrix(cost[np.ix_(nodes, nodes)])
    return order[tour_search.search(sub, np.arange(len(order)), 0.0)[0]]


def heuristic(cost: np.ndarray, time_budget_s: float = 1.0, seed: int = 0) -> tuple[np.ndarray, float]:
    """Nearest neighbour, then iterated local search on neighbour lists (:mod:`tour_search`);
    a small problem's budget is split over restarts from random orders (it gets stuck
    sooner than a large one), the best kept."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    costs = tour_search.EdgeCosts.of_matrix(cost)
    n = cost.shape[0] - 1
    starts = max(1, min(RESTARTS_MAX, RESTART_NODES // max(n, 1)))
    best, best_cost = None, np.inf
    for k in range(starts):
        left = time_budget_s - (time.perf_counter() - t0)
        first = tour_search.nearest_neighbour(costs) if k == 0 else rng.permutation(n)
        order, c = tour_search.search(costs, first, max(left, 0.0) / (starts - k), seed + k)
        if c < best_cost:
            best, best_cost = order, c
    return best, path_cost(cost, best)


def genetic(cost: np.ndarray, time_budget_s: float = 1.0, population: int = 100,
            seed: int = 0) -> tuple[np.ndarray, float]:
    """The paper's baseline [22]: a fixed-start open-path GA. The population is
    shuffled into groups of four; each group's best survives and spawns flip, swap
    and slide mutants."""
    rng = np.random.default_rng(seed)
    n = cost.shape[0] - 1
    population = max(4, population - population % 4)
    pop = np.array([rng.permutation(n) for _ in range(population)])
    best, best_cost = pop[0].copy(), np.inf
    t_end = time.perf_counter() + time_budget_s
    while time.perf_counter() < t_end:
        nodes = np.concatenate([np.zeros((population, 1), int), pop + 1], axis=1)
        costs = cost[nodes[:, :-1], nodes[:, 1:]].sum(1)
        k = int(np.argmin(costs))
        if costs[k] < best_cost:
            best, best_cost = pop[k].copy(), float(costs[k])
        if n < 2:
            break
        new = np.empty_like(pop)
        for g, idx in enumerate(rng.permutation(population).reshape(-1, 4)):
            parent = pop[idx[np.argmin(costs[idx])]]
            i, j = sorted(rng.choice(n, 2, replace=False))
            flip, swap, slide = parent.copy(), parent.copy(), parent.copy()
            flip[i:j + 1] = parent[i:j + 1][::-1]
            swap[[i, j]] = parent[[j, i]]
            slide[i:j + 1] = np.roll(parent[i:j + 1], -1)
            new[4 * g:4 * g + 4] = (parent, flip, swap, slide)
        pop = new
    return best, best_cost


def solve(cost: np.ndarray, method: str = "auto", time_budget_s: float = 1.0, seed: int = 0) -> TourResult:
    """Order the constellations; ``auto`` is exact up to EXACT_MAX nodes, else heuristic."""
    n = cost.shape[0] - 1
    if method == "auto":
        method = "exact" if n <= EXACT_MAX else "heuristic"
    if method not in ("exact", "heuristic", "genetic"):
        raise ValueError(f"unknown tour method {method!r} (exact, heuristic, genetic, auto)")
    t0 = time.perf_counter()
    lb = None if method == "exact" else lower_bound(cost)
    left = BUDGET_SHARE * (time_budget_s - (time.perf_counter() - t0))     # the whole call within the budget
    if method == "exact":
        order, c = exact(cost)
    elif method == "heuristic":
        order, c = heuristic(cost, left, seed)
    else:
        order, c = genetic(cost, left, seed=seed)
    return TourResult(tuple(int(i) for i in order), c, method, method == "exact", c if lb is None else lb,
                      time.perf_counter() - t0)


def solve_poses(start: np.ndarray, poses: np.ndarray, time_budget_s: float = 1.0, seed: int = 0) -> TourResult:
    """The tour by distance (the longest UAV leg) from the poses themselves, for any
    number of constellations: neighbour lists from a k-d tree, nothing n x n."""
    pts = np.concatenate([np.asarray(start, float)[None], np.asarray(poses, float)], axis=0)
    t0 = time.perf_counter()
    costs = tour_search.EdgeCosts.of_poses(pts)
    first = tour_search.nearest_neighbour(costs, pts)
    order, c = tour_search.search(costs, first, time_budget_s, seed)
    return TourResult(tuple(int(i) for i in order), c, "heuristic", False, spanning_bound(pts[:, 0]),
                      time.perf_counter() - t0)


def route_length(start: np.ndarray, poses: np.ndarray, order) -> float:
    """The tour's distance: the longest UAV leg of each leg, summed."""
    pts = np.concatenate([np.asarray(start, float)[None], np.asarray(poses, float)[np.asarray(order, int)]], axis=0)
    return float(np.linalg.norm(np.diff(pts, axis=0), axis=-1).max(axis=-1).sum())


def spanning_bound(points: np.ndarray) -> float:
    """A lower bound of any open path through ``points`` (n, 2) from the first: their
    Euclidean minimum spanning tree (on the Delaunay triangulation's edges); the
    leader's legs alone are that long at least."""
    if len(points) < 4:
        return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()) if len(points) > 1 else 0.0
    tri = Delaunay(points, qhull_options="QJ")
    edges = np.concatenate([tri.simplices[:, [0, 1]], tri.simplices[:, [1, 2]], tri.simplices[:, [0, 2]]])
    edges = np.unique(np.sort(edges, axis=1), axis=0)          # each once: a sparse matrix adds duplicates
    w = np.linalg.norm(points[edges[:, 0]] - points[edges[:, 1]], axis=1) + 1e-12
    graph = sp.coo_matrix((w, (edges[:, 0], edges[:, 1])), shape=(len(points),) * 2).tocsr()
    return float(minimum_spanning_tree(graph).sum())
