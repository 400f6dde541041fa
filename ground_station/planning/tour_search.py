"""Local search for the fixed-start open tour on neighbour lists, at any size.

Node 0 is the start and stays first; the path's end is free. Moves are 2-opt
(a segment reversed) and Or-opt (a run of 1..3 nodes moved, either way round), each
tried only towards a node's nearest neighbours, with a queue of nodes whose
surroundings changed (don't-look bits). Iterated: a double bridge within a short
window of the path, the local search from its ends, kept if the path got shorter.
Costs come from an :class:`EdgeCosts`: a full matrix for small problems, the poses
themselves for large ones (no n x n anything).
"""
from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass
from typing import Callable

import numpy as np
from scipy.spatial import cKDTree

NEIGHBOURS = 10
OR_RUNS = (1, 2, 3)
OR_NEIGHBOURS = 6
KICK_WINDOW = 50                 # positions: a kick's three cuts lie this close together
SIDEWAYS = 1e-9                  # a kick that leaves the cost equal is kept
MAX_MOVES_PER_NODE = 100
GLOBAL_KICKS = 0.6               # the share of kicks with cuts anywhere in the path


@dataclass(frozen=True)
class EdgeCosts:
    """Symmetric leg costs over nodes 0..n and each node's nearest neighbours by them."""
    n_nodes: int
    cost: Callable[[int, int], float]
    neighbours: list[list[int]]

    @classmethod
    def of_matrix(cls, c: np.ndarray, k: int = NEIGHBOURS) -> "EdgeCosts":
        """From a cost matrix, symmetric but for node 0's column (never entered: its row is used)."""
        c = np.array(c, float)
        c[:, 0] = c[0, :]
        m = c.shape[0]
        k = min(k, m - 1)
        w = c + np.diag(np.full(m, np.inf))
        near = np.argpartition(w, k - 1, axis=1)[:, :k] if k > 0 else np.zeros((m, 0), int)
        order = np.take_along_axis(w, near, 1).argsort(1)
        rows = c.tolist() if m <= 2000 else None
        cost = (lambda a, b: rows[a][b]) if rows is not None else (lambda a, b: float(c[a, b]))
        return cls(m, cost, np.take_along_axis(near, order, 1).tolist())

    @classmethod
    def of_poses(cls, pts: np.ndarray, k: int = NEIGHBOURS) -> "EdgeCosts":
        """``pts`` (n+1, k, 2): each node's UAV positions; a leg costs its longest UAV leg."""
        m = pts.shape[0]
        flat = pts.reshape(m, -1)
        k = min(k, m - 1)
        _, near = cKDTree(flat).query(flat, k + 1)
        xy = np.asarray(pts, float).tolist()                     # [node][view][north, east]

        def cost(a: int, b: int) -> float:
            return max(map(math.dist, xy[a], xy[b]))
        near = np.atleast_2d(near)
        return cls(m, cost, [[int(j) for j in row if j != i][:k] for i, row in enumerate(near.tolist())])


class OpenPath:
    """The path as an array of nodes and each node's position in it."""

    def __init__(self, order: np.ndarray, costs: EdgeCosts) -> None:
        self.path = np.concatenate([[0], np.asarray(order, int) + 1])
        self.pos = np.empty(len(self.path), int)
        self.pos[self.path] = np.arange(len(self.path))
        self.c = costs
        self.cost = self.total()

    def edge(self, i: int) -> float:
        """The cost of the leg into position i (0 for i outside the path)."""
        return self.c.cost(int(self.path[i - 1]), int(self.path[i])) if 0 < i < len(self.path) else 0.0

    def total(self) -> float:
        return sum(self.edge(i) for i in range(1, len(self.path)))

    def reverse(self, i: int, j: int) -> None:
        seg = self.path[i:j + 1][::-1].copy()
        self.path[i:j + 1] = seg
        self.pos[seg] = np.arange(i, j + 1)

    def move(self, i: int, run: int, after: int, flip: bool) -> None:
        """Take positions i..i+run-1 out and put them after position ``after`` (a position
        of the path before the move, outside the run)."""
        seg = self.path[i:i + run].copy()
        rest = np.concatenate([self.path[:i], self.path[i + run:]])
        at = after if after < i else after - run
        seg = seg[::-1] if flip else seg
        self.path = np.concatenate([rest[:at + 1], seg, rest[at + 1:]])
        lo, hi = min(i, at + 1), max(i + run, at + 1 + run)
        self.pos[self.path[lo:hi]] = np.arange(lo, hi)


def _two_opt(p: OpenPath, a: int) -> list[int] | None:
    """The best-first improving reversal that gives ``a`` a leg to one of its neighbours."""
    cost, n = p.c.cost, len(p.path)
    i = int(p.pos[a])
    for b in p.c.neighbours[a]:
        if b == 0:
            continue
        j = int(p.pos[b])
        ab = cost(a, b)
        # a's next leg and b's next leg out; (a, b) and (next a, next b) in
        lo, hi = (i, j) if i < j else (j, i)
        if hi - lo > 1 or hi == n - 1:
            delta = ab - p.edge(lo + 1) - p.edge(hi + 1)
            if hi + 1 < n:
                delta += cost(int(p.path[lo + 1]), int(p.path[hi + 1]))
            if delta < -1e-9:
                touched = [int(p.path[lo]), int(p.path[lo + 1]), int(p.path[hi])]
                touched += [int(p.path[hi + 1])] if hi + 1 < n else []
                p.reverse(lo + 1, hi)
                p.cost += delta
                return touched
        # a's previous leg and b's previous leg out; (a, b) and (previous a, previous b) in
        if lo >= 1 and hi - lo > 1:
            delta = ab + cost(int(p.path[lo - 1]), int(p.path[hi - 1])) - p.edge(lo) - p.edge(hi)
            if delta < -1e-9:
                touched = [int(p.path[lo - 1]), int(p.path[lo]), int(p.path[hi - 1]), int(p.path[hi])]
                p.reverse(lo, hi - 1)
                p.cost += delta
                return touched
    return None


def _or_opt(p: OpenPath, a: int) -> list[int] | None:
    """An improving move of a run that starts or ends at ``a`` to beside one of a's
    nearest neighbours, ``a`` the run's end next to it."""
    cost, path, n = p.c.cost, p.path, len(p.path)
    i = int(p.pos[a])
    for run in OR_RUNS:
        for first in ((i,) if run == 1 else (i, i - run + 1)):     # the run begins or ends at a
            last = first + run - 1
            if first < 1 or last >= n:
                continue
            s, e = int(path[first]), int(path[last])
            other = e if a == s else s
            before = int(path[first - 1])
            after = int(path[last + 1]) if last + 1 < n else -1
            gain = cost(before, s) + (cost(e, after) - cost(before, after) if after >= 0 else 0.0)
            ends = [s, e, before] + ([after] if after >= 0 else [])
            for b in p.c.neighbours[a][:OR_NEIGHBOURS]:
                j = int(p.pos[b])
                if first <= j <= last:
                    continue
                ab = cost(a, b)
                if j != first - 1:                       # b, then the run from a, then b's next
                    v = int(path[j + 1]) if j + 1 < n else -1
                    delta = ab - gain + (cost(other, v) - cost(b, v) if v >= 0 else 0.0)
                    if delta < -1e-9:
                        p.move(first, run, j, flip=(a == e))
                        p.cost += delta
                        return ends + [b] + ([v] if v >= 0 else [])
                if j != last + 1 and j >= 1:             # b's previous, then the run to a, then b
                    u = int(path[j - 1])
                    delta = ab - gain + cost(u, other) - cost(u, b)
                    if delta < -1e-9:
                        p.move(first, run, j - 1, flip=(a == s))
                        p.cost += delta
                        return ends + [u, b]
    return None


def improve(p: OpenPath, queue: deque[int], deadline: float = math.inf) -> None:
    """Moves until no node in the queue has one (or the deadline passes)."""
    queued = set(queue)
    moves_left = MAX_MOVES_PER_NODE * len(p.path) + 1000      # a bound, should costs not be symmetric
    while queue and time.perf_counter() < deadline and moves_left > 0:
        a = queue.popleft()
        queued.discard(a)
        if a == 0:
            continue
        touched = _two_opt(p, a) or _or_opt(p, a)
        if touched:
            moves_left -= 1
            for t in touched + [a]:
                if t not in queued:
                    queue.append(t)
                    queued.add(t)


def nearest_neighbour(costs: EdgeCosts, pts: np.ndarray | None = None) -> np.ndarray:
    """A first path: always on to the nearest node not yet visited (by the neighbour
    lists, else by a k-d tree over the poses, else by a scan)."""
    m = costs.n_nodes
    left = np.ones(m, bool)
    left[0] = False
    tree = cKDTree(pts.reshape(m, -1)) if pts is not None else None
    here, order = 0, []
    for _ in range(m - 1):
        nxt = next((b for b in costs.neighbours[here] if left[b]), None)
        k = 4 * NEIGHBOURS
        while nxt is None and tree is not None and k < 4 * m:
            _, near = tree.query(pts[here].ravel(), min(k, m))
            nxt = next((int(b) for b in np.atleast_1d(near) if left[b]), None)
            k *= 4
        if nxt is None:
            cand = np.flatnonzero(left)
            nxt = int(cand[np.argmin([costs.cost(here, int(b)) for b in cand])])
        left[nxt] = False
        order.append(nxt - 1)
        here = nxt
    return np.array(order, int)


def search(costs: EdgeCosts, first: np.ndarray, time_budget_s: float, seed: int = 0,
           kicks: int | None = None) -> tuple[np.ndarray, float]:
    """Local search from ``first``, then kicks while the time budget lasts (and at most
    ``kicks`` of them: the same result on any machine, within the budget)."""
    rng = np.random.default_rng(seed)
    t_end = time.perf_counter() + time_budget_s
    p = OpenPath(first, costs)
    improve(p, deque(range(1, len(p.path))))
    n = len(p.path)
    kicked = 0
    while n > 8 and time.perf_counter() < t_end and (kicks is None or kicked < kicks):
        kicked += 1
        saved, saved_pos, saved_cost = p.path.copy(), p.pos.copy(), p.cost
        touched = _double_bridge(p, rng)
        improve(p, deque(touched), t_end)
        if p.cost > saved_cost + SIDEWAYS:
            p.path, p.pos, p.cost = saved, saved_pos, saved_cost
    return p.path[1:] - 1, p.total()


def _double_bridge(p: OpenPath, rng: np.random.Generator) -> list[int]:
    """A B C D -> A C B D; the cuts anywhere (GLOBAL_KICKS of the time) or within KICK_WINDOW positions."""
    n = len(p.path)
    if rng.random() < GLOBAL_KICKS:
        a, b, c = sorted(rng.choice(np.arange(1, n), 3, replace=False))
    else:
        w = min(KICK_WINDOW, n - 2)
        start = int(rng.integers(1, n - w)) if n - w > 1 else 1
        a, b, c = sorted(rng.choice(np.arange(start, start + w), 3, replace=False))
    mid = a + c - b                                           # c < n: every cut has a leg into it
    old = p.edge(a) + p.edge(b) + p.edge(c)                   # only the legs at the cuts change
    p.path = np.concatenate([p.path[:a], p.path[b:c], p.path[a:b], p.path[c:]])
    p.cost += p.edge(a) + p.edge(mid) + p.edge(c) - old
    p.pos[p.path[a:c]] = np.arange(a, c)
    ends = {a - 1, a, mid - 1, mid, c - 1, c}
    return [int(p.path[i]) for i in sorted(ends) if i >= 1]
