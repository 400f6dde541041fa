"""The constellations split among T teams and each team's visiting order, to minimise
the makespan: the longest team's flight time (paper III, d = T k UAVs).

A min-max open vehicle-routing problem with one start per team, solved two ways in
the time budget: OR-Tools' routing library (a time dimension whose global span cost is
the makespan; guided local search from two first solutions, the cheapest global arc
and the most constrained path, for diversity), and our own
cluster-first search (k-means on the constellations seeded at the team starts, each
cluster toured by :mod:`tour`'s heuristic). The better is kept and rebalanced:
constellations move from the longest team to where another takes them cheapest while
that shortens the makespan. OR-Tools wins on a block (30 constellations), our own
search on a city (464), where the solver's search is too slow for the budget
(docs/benchmarks.md). One team is the paper's fixed-start open TSP and stays with
:mod:`tour`.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from protocol.errors import PlanningError

from . import tour

TICKS_PER_S = 100               # the routing solver works in integers: centiseconds
FIRST_SOLUTIONS = ("GLOBAL_CHEAPEST_ARC", "PATH_MOST_CONSTRAINED_ARC")
SPAN_WEIGHT = 100               # the makespan against the sum of the teams' times (the tie-break)


@dataclass(frozen=True)
class TeamRoutes:
    orders: tuple[tuple[int, ...], ...]     # constellation indices per team, in visiting order
    costs_s: tuple[float, ...]              # each team's legs and captures
    method: str
    time_s: float

    @property
    def makespan_s(self) -> float:
        return max(self.costs_s, default=0.0)


def team_cost_s(cost: np.ndarray, order, capture_s: float) -> float:
    """A team's flight time along ``order``: its legs (node 0 its start) and a capture at each stop."""
    return tour.path_cost(cost, np.asarray(order, int)) + capture_s * len(order)


def route_teams(costs: list[np.ndarray], capture_s: float, time_budget_s: float = 1.0,
                points_ne: np.ndarray | None = None, starts_ne: np.ndarray | None = None) -> TeamRoutes:
    """``costs[t]``: team t's (n+1)x(n+1) leg times, node 0 its start, node i+1
    constellation i. ``points_ne`` (n, 2) and ``starts_ne`` (T, 2), the constellations'
    and the teams' positions, for our own search (without them, OR-Tools alone)."""
    t0 = time.perf_counter()
    if len(costs) == 1:
        r = tour.solve(costs[0], "auto", time_budget_s)
        return TeamRoutes((r.order,), (team_cost_s(costs[0], r.order, capture_s),), r.method,
                          time.perf_counter() - t0)
    first = None
    if points_ne is not None and starts_ne is not None:
        first = cluster_first(costs, points_ne, starts_ne, 0.2 * time_budget_s)
    left = 0.8 * time_budget_s - (time.perf_counter() - t0)
    found = [_or_tools(costs, capture_s, left / len(FIRST_SOLUTIONS), way) for way in FIRST_SOLUTIONS]
    candidates = [(_polished(costs, orders), "or-tools") for orders in found if orders is not None]
    if first is not None:
        candidates.append((first, "cluster-first"))
    if not candidates:
        raise PlanningError(f"the routing solver found no split of {costs[0].shape[0] - 1} constellations among "
                            f"{len(costs)} teams within {time_budget_s:g} s: give a longer --time-budget")
    spans = [max(team_cost_s(c, o, capture_s) for c, o in zip(costs, orders)) for orders, _ in candidates]
    orders, method = candidates[int(np.argmin(spans))]
    orders = rebalance(costs, orders, capture_s, t0 + time_budget_s)
    return TeamRoutes(orders, tuple(team_cost_s(c, o, capture_s) for c, o in zip(costs, orders)), method,
                      time.perf_counter() - t0)


def rebalance(costs: list[np.ndarray], orders, capture_s: float, deadline: float) -> tuple[tuple[int, ...], ...]:
    """Move constellations out of the longest team, each to its cheapest place in another
    team, while that shortens the makespan (and time remains); the two tours polished
    after each move."""
    orders = [list(o) for o in orders]
    while time.perf_counter() < deadline:
        spans = [team_cost_s(c, o, capture_s) for c, o in zip(costs, orders)]
        longest = int(np.argmax(spans))
        move = _best_move(costs, orders, spans, longest, capture_s)
        if move is None:
            break
        i, team, place = move
        cid = orders[longest].pop(i)
        orders[team].insert(place, cid)
        for t in (longest, team):
            orders[t] = list(_polished([costs[t]], [orders[t]])[0])
    return tuple(tuple(o) for o in orders)


def _best_move(costs, orders, spans, longest: int, capture_s: float) -> tuple[int, int, int] | None:
    """(index in the longest team, team, place) of the move that shortens the makespan most."""
    best, move = max(spans), None
    others = [t for t in range(len(costs)) if t != longest]
    for i in range(len(orders[longest])):
        rest = orders[longest][:i] + orders[longest][i + 1:]
        left = team_cost_s(costs[longest], rest, capture_s)
        if left >= best - 1e-9:
            continue
        v = orders[longest][i] + 1
        for t in others:
            c, path = costs[t], np.array([0] + [x + 1 for x in orders[t]])
            nxt = np.append(path[1:], -1)
            add = c[path, v] + np.where(nxt >= 0, c[v, np.maximum(nxt, 0)] - c[path, np.maximum(nxt, 0)], 0.0)
            place = int(np.argmin(add))
            span = max([left, spans[t] + add[place] + capture_s] + [spans[u] for u in others if u != t])
            if span < best - 1e-9:
                best, move = span, (i, t, place)
    return move


def _polished(costs: list[np.ndarray], orders) -> tuple[tuple[int, ...], ...]:
    return tuple(tuple(int(i) for i in tour.local_optimum(c, np.array(o, int))) if len(o) else ()
                 for c, o in zip(costs, orders))


def cluster_first(costs: list[np.ndarray], points_ne: np.ndarray, starts_ne: np.ndarray,
                  time_budget_s: float) -> tuple[tuple[int, ...], ...]:
    """Our own split: k-means on the constellations seeded at the team starts, then
    each cluster's tour from its team's start (:func:`tour.solve`)."""
    pts, centres = np.asarray(points_ne, float), np.array(starts_ne, float)
    label = np.zeros(len(pts), int)
    for _ in range(50):
        label = np.argmin(np.linalg.norm(pts[:, None] - centres[None], axis=-1), axis=1)
        moved = np.array([pts[label == t].mean(0) if (label == t).any() else centres[t] for t in range(len(centres))])
        if np.allclose(moved, centres):
            break
        centres = moved
    orders = []
    for t, c in enumerate(costs):
        idx = np.flatnonzero(label == t)
        sub = c[np.ix_(np.r_[0, idx + 1], np.r_[0, idx + 1])]
        r = tour.solve(sub, "auto", time_budget_s / len(costs)) if len(idx) else None
        orders.append(tuple(int(idx[i]) for i in r.order) if r else ())
    return tuple(orders)


def _or_tools(costs: list[np.ndarray], capture_s: float, time_budget_s: float,
              first_solution: str) -> list[list[int]] | None:
    """OR-Tools' routes (None: no solution within the time)."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    teams, n = len(costs), costs[0].shape[0] - 1
    end = teams + n                                  # one free end for every team (open routes)
    manager = pywrapcp.RoutingIndexManager(end + 1, teams, list(range(teams)), [end] * teams)
    routing = pywrapcp.RoutingModel(manager)
    callbacks = [routing.RegisterTransitMatrix(_ticks(c, t, teams, capture_s).tolist()) for t, c in enumerate(costs)]
    for t, cb in enumerate(callbacks):
        routing.SetArcCostEvaluatorOfVehicle(cb, t)
    horizon = int(max(c.max() + capture_s for c in costs) * (n + 1) * TICKS_PER_S) + 1
    routing.AddDimensionWithVehicleTransits(callbacks, 0, horizon, True, "time")
    routing.GetDimensionOrDie("time").SetGlobalSpanCostCoefficient(SPAN_WEIGHT)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = getattr(routing_enums_pb2.FirstSolutionStrategy, first_solution)
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(max(10, int(time_budget_s * 1000)))
    solution = routing.SolveWithParameters(params)
    if solution is None:
        return None
    orders = []
    for t in range(teams):
        index, order = routing.Start(t), []
        while not routing.IsEnd(index):
            node = manager.IndexToNode(index)
            if node >= teams:
                order.append(node - teams)
            index = solution.Value(routing.NextVar(index))
        orders.append(order)
    return orders


def _ticks(cost: np.ndarray, team: int, teams: int, capture_s: float) -> np.ndarray:
    """Team ``team``'s arc times in the solver's nodes (starts, constellations, the end),
    a capture added to each arc into a constellation; other teams' starts unreachable."""
    n = cost.shape[0] - 1
    big = int(cost.max() * TICKS_PER_S * (n + 2)) + 1
    m = np.full((teams + n + 1, teams + n + 1), big, dtype=np.int64)
    inner = np.rint((cost + capture_s) * TICKS_PER_S).astype(np.int64)
    m[team, teams:teams + n] = inner[0, 1:]
    m[teams:teams + n, teams:teams + n] = inner[1:, 1:]
    m[:, teams + n] = 0
    np.fill_diagonal(m, 0)
    return m
