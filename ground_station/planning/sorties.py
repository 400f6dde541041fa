"""A team's order cut into sorties, each within one battery (design.md: plan ``sorties``).

Each sortie takes off from the team's start, flies its constellations and lands there.
Its time and its energy are counted per part: the take-off and the leg out, the legs,
a hold and capture per constellation, the way home and the landing
(:mod:`.sortie_energy` prices them with the vehicle's power model and the wind). The
energy must fit the pack less its reserve; the mission's time, every sortie's plus a
battery swap between two, is what the cut minimises.

Two searches, the better kept: the optimal cut of the team's tour (dynamic programming
over where each sortie ends, exact for that order), and OR-Tools' routing with one
vehicle per sortie, a fixed cost of a take-off, landing and swap for each, and the
battery's energy as every vehicle's capacity, started from that cut: the order and the
cuts are optimised together.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.errors import PlanningError

TAKEOFF_SETTLE_S = 8.0           # arming, the last metres, OFFBOARD and the team ready
LANDING_SETTLE_S = 5.0           # touch-down detection and disarming
TICKS_PER_S = 100
ENERGY_TICKS = 10 ** 6           # the routing search counts a sortie's budget in this many steps


@dataclass(frozen=True)
class SortieModel:
    """What every sortie costs besides its legs: the settling on the ground, a hold and
    capture per constellation (time and energy), the swap, and the energy one may use."""
    takeoff_s: float
    landing_s: float
    capture_s: float
    swap_s: float
    budget_j: float              # the pack less its reserve
    capture_j: float = 0.0
    takeoff_j: float = 0.0       # the settling after the take-off
    pack_j: float = 0.0          # the whole pack (for shares of it)
    home_factor: float = 1.0     # a sortie fits when the way home, this much of it, and
    margin_j: float = 0.0        # ... this still fit after its last capture (the agents' rule)
    priced_climbs: bool = True   # the planner prices each sortie again with its legs' altitudes

    @property
    def overhead_s(self) -> float:
        return self.takeoff_s + self.landing_s


@dataclass(frozen=True)
class LegCosts:
    """Time and energy between a team's nodes, (m+1)x(m+1), node 0 its start: row 0 is the
    take-off and the leg out, column 0 the way home and the landing."""
    time_s: np.ndarray
    energy_j: np.ndarray

    def with_home_factor(self, factor: float) -> "LegCosts":
        e = self.energy_j.copy()
        e[:, 0] *= factor
        return LegCosts(self.time_s, e)

    def among(self, nodes) -> "LegCosts":
        idx = np.ix_(nodes, nodes)
        return LegCosts(self.time_s[idx], self.energy_j[idx])

    @classmethod
    def of_times(cls, times: np.ndarray, watts: float = 1.0) -> "LegCosts":
        """Legs whose energy is their time at a constant power (home as long as out)."""
        t = np.asarray(times, float).copy()
        t[:, 0] = t[0, :]
        return cls(t, t * watts)


@dataclass(frozen=True)
class Sorties:
    sorties: tuple[tuple[int, ...], ...]     # constellation indices per sortie, in visiting order
    times_s: tuple[float, ...]               # each sortie, take-off to landing
    energies_j: tuple[float, ...]            # each sortie's energy
    total_s: float                           # every sortie and the swaps between them
    method: str

    def margins_j(self, model: SortieModel) -> tuple[float, ...]:
        return tuple(model.budget_j - e for e in self.energies_j)


def _along(matrix: np.ndarray, sortie) -> float:
    nodes = np.concatenate([[0], np.asarray(sortie, int) + 1, [0]])           # out, along, home
    return float(matrix[nodes[:-1], nodes[1:]].sum())


def sortie_time_s(legs: LegCosts, sortie, model: SortieModel) -> float:
    """One sortie's time, take-off to landing."""
    return model.overhead_s + _along(legs.time_s, sortie) + model.capture_s * len(sortie)


def sortie_energy_j(legs: LegCosts, sortie, model: SortieModel) -> float:
    return model.takeoff_j + _along(legs.energy_j, sortie) + model.capture_j * len(sortie)


def total_s(sorties, legs: LegCosts, model: SortieModel) -> float:
    return sum(sortie_time_s(legs, s, model) for s in sorties) + model.swap_s * max(len(sorties) - 1, 0)


def check_reachable(legs: list[LegCosts], model: SortieModel, ids) -> None:
    """PlanningError naming each constellation that no team's sortie can reach and come
    back from within the battery (``legs``: each team's)."""
    alone = np.min([c.energy_j[0, 1:] + c.energy_j[1:, 0] for c in legs], axis=0) + model.capture_j + model.takeoff_j
    far = np.flatnonzero(alone > _limit_j(model))
    if len(far):
        share = lambda e: f"{100.0 * e / model.budget_j:.0f} %"
        names = ", ".join(f"{ids[i]} ({share(alone[i])})" for i in far[:5]) + (" ..." if len(far) > 5 else "")
        raise PlanningError(f"battery: constellations {names} of the pack less its reserve cannot be flown and "
                            "returned from within one battery: a larger battery, or starts nearer them")


def split(order, legs: LegCosts, model: SortieModel) -> Sorties:
    """The cut of ``order`` into sorties with the least total time (exact for this order)."""
    order = list(order)
    n = len(order)
    nodes = np.asarray(order, int) + 1
    t_m, e_m = legs.time_s, legs.energy_j
    best = np.full(n + 1, math.inf)
    cut = np.zeros(n + 1, int)
    best[0] = 0.0
    for i in range(n):                                  # a sortie that begins with order[i]
        if not math.isfinite(best[i]):
            continue
        t, e = model.overhead_s + t_m[0, nodes[i]], model.takeoff_j + e_m[0, nodes[i]]
        for j in range(i, n):                           # ... and ends with order[j]
            if j > i:
                t, e = t + t_m[nodes[j - 1], nodes[j]], e + e_m[nodes[j - 1], nodes[j]]
            t, e = t + model.capture_s, e + model.capture_j
            if e + e_m[nodes[j], 0] > _limit_j(model):
                break
            cost = best[i] + t + t_m[nodes[j], 0] + (model.swap_s if i else 0.0)
            if cost < best[j + 1]:
                best[j + 1], cut[j + 1] = cost, i
    if not math.isfinite(best[n]):
        raise PlanningError("battery: the order cannot be cut into sorties that each fit one battery")
    sorties, j = [], n
    while j > 0:
        sorties.append(tuple(order[cut[j]:j]))
        j = cut[j]
    return _result(sorties[::-1], legs, model, "tour cut")


def greedy_split(order, legs: LegCosts, model: SortieModel) -> Sorties:
    """The baseline: fly the tour until the next constellation would not leave enough to go home."""
    sorties, current = [], []
    for c in order:
        if current and sortie_energy_j(legs, current + [c], model) > _limit_j(model):
            sorties.append(tuple(current))
            current = []
        current.append(c)
    if current:
        sorties.append(tuple(current))
    return _result(sorties, legs, model, "greedy cut")


def plan_sorties(order, legs: LegCosts, model: SortieModel, time_budget_s: float = 1.0) -> Sorties:
    """The best of the tour's optimal cut, the routing solver's sorties (started from the
    cut) and the optimal cut of the solver's order. ``legs`` may hold more constellations
    than ``order`` (a team's share): only its own are flown."""
    order = list(order)
    truth = legs.among(np.array([0, *np.asarray(order, int) + 1]))     # the team's start and its constellations
    own = truth.with_home_factor(model.home_factor)                   # ... as the agents count the way home
    check_reachable([own], model, order)
    local = list(range(len(order)))
    cut = split(local, own, model)
    best = cut
    if len(cut.sorties) >= 2 and time_budget_s > 0:
        routed = _route(cut, own, model, time_budget_s)
        found = [cut] + ([routed, split([c for s in routed.sorties for c in s], own, model)] if routed else [])
        best = min((r for r in found if _every_capture_leaves_home(r.sorties, own, model)), key=lambda r: r.total_s)
    best = _result(best.sorties, truth, model, best.method)
    return Sorties(tuple(tuple(order[c] for c in s) for s in best.sorties), best.times_s, best.energies_j,
                   best.total_s, best.method)


def _limit_j(model: SortieModel) -> float:
    return model.budget_j - model.margin_j


def _every_capture_leaves_home(sorties, legs: LegCosts, model: SortieModel) -> bool:
    """After every capture of every sortie the way home still fits (as the agents judge:
    ``legs`` with their factor on the way home), not only after its last: the routing's
    energy dimension counts a route as a whole."""
    limit = _limit_j(model) * (1 + 1e-9)
    for sortie in sorties:
        nodes = [0, *(c + 1 for c in sortie)]
        used = model.takeoff_j
        for a, b in zip(nodes[:-1], nodes[1:]):
            used += legs.energy_j[a, b] + model.capture_j
            if used + legs.energy_j[b, 0] > limit:
                return False
    return True


def _route(start: Sorties, legs: LegCosts, model: SortieModel, time_budget_s: float) -> Sorties | None:
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2
    n = legs.time_s.shape[0] - 1
    vehicles = len(start.sorties) + 1
    manager = pywrapcp.RoutingIndexManager(n + 1, vehicles, 0)
    routing = pywrapcp.RoutingModel(manager)
    scale = ENERGY_TICKS / _limit_j(model)
    ticks = np.ceil(legs.time_s * TICKS_PER_S - 1e-6).astype(np.int64)
    energy = np.ceil(legs.energy_j * scale - 1e-6).astype(np.int64)      # a sortie that fits in these fits
    capture_t = int(math.ceil(model.capture_s * TICKS_PER_S - 1e-6))
    capture_e = int(math.ceil(model.capture_j * scale - 1e-6))

    def arc(matrix: np.ndarray, capture: int):
        def cost(a: int, b: int) -> int:
            i, j = manager.IndexToNode(a), manager.IndexToNode(b)
            return int(matrix[i, j]) + (capture if j else 0)
        return routing.RegisterTransitCallback(cost)

    routing.SetArcCostEvaluatorOfAllVehicles(arc(ticks, capture_t))
    routing.SetFixedCostOfAllVehicles(int(round((model.overhead_s + model.swap_s) * TICKS_PER_S)))
    capacity = int(math.floor((_limit_j(model) - model.takeoff_j) * scale))
    routing.AddDimension(arc(energy, capture_e), 0, capacity, True, "energy")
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
    return _result(sorties, legs, model, "routing")


def _result(sorties, legs: LegCosts, model: SortieModel, method: str) -> Sorties:
    ts = tuple(round(sortie_time_s(legs, s, model), 3) for s in sorties)
    es = tuple(round(sortie_energy_j(legs, s, model), 1) for s in sorties)
    return Sorties(tuple(tuple(int(c) for c in s) for s in sorties), ts, es,
                   round(sum(ts) + model.swap_s * max(len(ts) - 1, 0), 3), method)
