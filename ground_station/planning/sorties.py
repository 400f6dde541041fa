"""A team's order cut into sorties, each within one battery (design.md: plan ``sorties``).

Each sortie takes off from the team's start, flies its constellations and lands there.
Its time by the plan's own model: the climb, the legs (smooth-transition times), a
hold and capture per constellation, the leg home and the landing; it must fit the
battery's endurance less its reserve. The mission's time is every sortie's plus a
battery swap between two.

Two searches, the better kept: the optimal cut of the team's tour (dynamic programming
over where each sortie ends, exact for that order), and OR-Tools' routing with one
vehicle per sortie, a fixed cost of a take-off, landing and swap for each, and the
battery as every vehicle's time capacity, started from that cut: the order and the cuts
are optimised together.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.errors import PlanningError
from protocol.scene import Battery

TAKEOFF_SPEED_M_S = 3.0          # PX4's MPC_TKO_SPEED
TAKEOFF_SETTLE_S = 8.0           # arming, the last metres, OFFBOARD and the team ready
LANDING_SPEED_M_S = 1.0          # PX4's MPC_LAND_SPEED
LANDING_SETTLE_S = 5.0           # touch-down detection and disarming
CLIMB_ENERGY = 1.3               # a climb draws about this much more than a hover (simulator/battery.py)
TICKS_PER_S = 100


@dataclass(frozen=True)
class SortieModel:
    """The plan's time model of one sortie's parts, in seconds."""
    takeoff_s: float
    landing_s: float
    capture_s: float
    budget_s: float              # the endurance less the reserve
    swap_s: float

    @classmethod
    def of(cls, battery: Battery, altitude_m: float, capture_s: float,
           capture_altitude_m: float | None = None) -> "SortieModel":
        """``capture_altitude_m``: the lowest a capture is flown; the way home climbs from
        there to ``altitude_m`` (the home leg's), counted at a climb's power."""
        climb_home = max(altitude_m - (capture_altitude_m if capture_altitude_m is not None else altitude_m), 0.0)
        return cls(altitude_m / TAKEOFF_SPEED_M_S * CLIMB_ENERGY + TAKEOFF_SETTLE_S,
                   climb_home / TAKEOFF_SPEED_M_S * CLIMB_ENERGY + altitude_m / LANDING_SPEED_M_S + LANDING_SETTLE_S,
                   capture_s, battery.endurance_s * (1.0 - battery.reserve), battery.swap_s)

    @property
    def overhead_s(self) -> float:
        return self.takeoff_s + self.landing_s


@dataclass(frozen=True)
class Sorties:
    sorties: tuple[tuple[int, ...], ...]     # constellation indices per sortie, in visiting order
    times_s: tuple[float, ...]               # each sortie, take-off to landing
    total_s: float                           # every sortie and the swaps between them
    method: str

    def margins_s(self, model: SortieModel) -> tuple[float, ...]:
        return tuple(model.budget_s - t for t in self.times_s)


def sortie_time_s(times: np.ndarray, sortie, model: SortieModel) -> float:
    """One sortie's time: ``times`` (n+1)x(n+1) leg times, node 0 the team's start."""
    nodes = np.concatenate([[0], np.asarray(sortie, int) + 1])
    legs = float(times[nodes[:-1], nodes[1:]].sum()) + float(times[0, nodes[-1]])    # out, along, home
    return model.overhead_s + legs + model.capture_s * len(sortie)


def total_s(sorties, times: np.ndarray, model: SortieModel) -> float:
    return sum(sortie_time_s(times, s, model) for s in sorties) + model.swap_s * max(len(sorties) - 1, 0)


def check_reachable(times: list[np.ndarray], model: SortieModel, ids) -> None:
    """PlanningError naming each constellation that no team's sortie can reach and come
    back from (``times``: each team's leg times)."""
    alone = model.overhead_s + model.capture_s + 2.0 * np.min([t[0, 1:] for t in times], axis=0)
    far = np.flatnonzero(alone > model.budget_s)
    if len(far):
        names = ", ".join(f"{ids[i]} ({alone[i]:.0f} s)" for i in far[:5]) + (" ..." if len(far) > 5 else "")
        raise PlanningError(f"battery: constellations {names} cannot be flown and returned from within one "
                            f"battery ({model.budget_s:.0f} s: the endurance less the reserve): a larger battery, "
                            "or starts nearer them")


def split(order, times: np.ndarray, model: SortieModel) -> Sorties:
    """The cut of ``order`` into sorties with the least total time (exact for this order)."""
    order = list(order)
    n = len(order)
    nodes = np.asarray(order, int) + 1
    best = np.full(n + 1, math.inf)
    cut = np.zeros(n + 1, int)
    best[0] = 0.0
    for i in range(n):                                  # a sortie that begins with order[i]
        if not math.isfinite(best[i]):
            continue
        t = model.overhead_s + times[0, nodes[i]]
        for j in range(i, n):                           # ... and ends with order[j]
            if j > i:
                t += times[nodes[j - 1], nodes[j]]
            t += model.capture_s
            whole = t + times[0, nodes[j]]
            if whole > model.budget_s:
                break
            cost = best[i] + whole + (model.swap_s if i else 0.0)
            if cost < best[j + 1]:
                best[j + 1], cut[j + 1] = cost, i
    if not math.isfinite(best[n]):
        raise PlanningError("battery: the order cannot be cut into sorties that each fit one battery")
    sorties, j = [], n
    while j > 0:
        sorties.append(tuple(order[cut[j]:j]))
        j = cut[j]
    return _result(sorties[::-1], times, model, "tour cut")


def greedy_split(order, times: np.ndarray, model: SortieModel) -> Sorties:
    """The baseline: fly the tour until the next constellation would not leave enough to go home."""
    sorties, current = [], []
    for c in order:
        if current and sortie_time_s(times, current + [c], model) > model.budget_s:
            sorties.append(tuple(current))
            current = []
        current.append(c)
    if current:
        sorties.append(tuple(current))
    return _result(sorties, times, model, "greedy cut")


def plan_sorties(order, times: np.ndarray, model: SortieModel, time_budget_s: float = 1.0) -> Sorties:
    """The best of the tour's optimal cut, the routing solver's sorties (started from the
    cut, in its rounded-up centiseconds) and the optimal cut of the solver's order.
    ``times`` may hold more constellations than ``order`` (a team's share): only its own are flown."""
    order = list(order)
    nodes = np.array([0, *np.asarray(order, int) + 1])
    own = times[np.ix_(nodes, nodes)]                 # the team's start and its constellations, 0..m
    check_reachable([own], model, order)
    local = list(range(len(order)))
    cut = split(local, own, model)
    best = cut
    if len(cut.sorties) >= 2 and time_budget_s > 0:
        ticked = np.ceil(own * TICKS_PER_S) / TICKS_PER_S          # a sortie that fits in these fits in seconds
        routed = _route(split(local, ticked, model), own, model, time_budget_s)
        found = [cut] + ([routed, split([c for s in routed.sorties for c in s], own, model)] if routed else [])
        best = min((r for r in found if max(r.times_s) <= model.budget_s + 1e-9), key=lambda r: r.total_s)
    return Sorties(tuple(tuple(order[c] for c in s) for s in best.sorties), best.times_s, best.total_s, best.method)


def _route(start: Sorties, times: np.ndarray, model: SortieModel, time_budget_s: float) -> Sorties | None:
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2
    n = times.shape[0] - 1
    vehicles = len(start.sorties) + 1
    manager = pywrapcp.RoutingIndexManager(n + 1, vehicles, 0)
    routing = pywrapcp.RoutingModel(manager)
    ticks = np.ceil(times * TICKS_PER_S - 1e-6).astype(np.int64)
    capture = int(math.ceil(model.capture_s * TICKS_PER_S - 1e-6))
    home = ticks[0]                                     # a leg home takes as long as the leg out

    def transit(a: int, b: int) -> int:
        i, j = manager.IndexToNode(a), manager.IndexToNode(b)
        return int(home[i]) if j == 0 else int(ticks[i, j]) + capture

    cb = routing.RegisterTransitCallback(transit)
    routing.SetArcCostEvaluatorOfAllVehicles(cb)
    routing.SetFixedCostOfAllVehicles(int(round((model.overhead_s + model.swap_s) * TICKS_PER_S)))
    capacity = int(math.floor((model.budget_s - model.overhead_s) * TICKS_PER_S + 1e-6))
    routing.AddDimension(cb, 0, capacity, True, "time")
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    budget_s = min(time_budget_s, 0.05 + 0.01 * n)          # a small mission needs little of the budget
    params.time_limit.FromMilliseconds(max(1, int(budget_s * 1000)))
    routing.CloseModelWithParameters(params)
    initial = routing.ReadAssignmentFromRoutes([[c + 1 for c in s] for s in start.sorties] + [[]], True)
    if initial is None:
        return None
    solution = routing.SolveFromAssignmentWithParameters(initial, params)
    if solution is None:
        return None
    sorties = []
    for v in range(vehicles):
        index, route = solution.Value(routing.NextVar(routing.Start(v))), []
        while not routing.IsEnd(index):
            route.append(manager.IndexToNode(index) - 1)
            index = solution.Value(routing.NextVar(index))
        if route:
            sorties.append(tuple(route))
    rank = {c: i for i, c in enumerate(c for s in start.sorties for c in s)}
    sorties.sort(key=lambda s: min(rank[c] for c in s))          # in the cut's order, as far as it goes
    return _result(sorties, times, model, "routing")


def _result(sorties, times: np.ndarray, model: SortieModel, method: str) -> Sorties:
    ts = tuple(round(sortie_time_s(times, s, model), 3) for s in sorties)
    return Sorties(tuple(tuple(int(c) for c in s) for s in sorties), ts,
                   round(sum(ts) + model.swap_s * max(len(ts) - 1, 0), 3), method)
