"""The constellations split among T teams and each team's visiting order, to minimise
the makespan: the longest team's flight time (paper III, d = T k UAVs).

A min-max open vehicle-routing problem with one start per team: solved with OR-Tools'
routing library (a time dimension whose global span cost is the makespan, guided local
search within the time budget). One team is the paper's fixed-start open TSP and stays
with :mod:`tour`.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from protocol.errors import PlanningError

from . import tour

TICKS_PER_S = 100               # the routing solver works in integers: centiseconds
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


def route_teams(costs: list[np.ndarray], capture_s: float, time_budget_s: float = 1.0) -> TeamRoutes:
    """``costs[t]``: team t's (n+1)x(n+1) leg times, node 0 its start, node i+1 constellation i."""
    t0 = time.perf_counter()
    if len(costs) == 1:
        r = tour.solve(costs[0], "auto", time_budget_s)
        return TeamRoutes((r.order,), (team_cost_s(costs[0], r.order, capture_s),), r.method,
                          time.perf_counter() - t0)
    orders = _or_tools(costs, capture_s, time_budget_s)
    orders = tuple(tuple(int(i) for i in tour.or_opt(c, tour.two_opt(c, np.array(o, int)))) if o else ()
                   for c, o in zip(costs, orders))
    return TeamRoutes(orders, tuple(team_cost_s(c, o, capture_s) for c, o in zip(costs, orders)),
                      "or-tools", time.perf_counter() - t0)


def _or_tools(costs: list[np.ndarray], capture_s: float, time_budget_s: float) -> list[list[int]]:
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
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(max(10, int(time_budget_s * 1000)))
    solution = routing.SolveWithParameters(params)
    if solution is None:
        raise PlanningError(f"the routing solver found no split of {n} constellations among {teams} teams")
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
