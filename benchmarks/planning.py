"""Planning speed and quality: (a) constellation optimisation per segment over 1,000
random segments, against the general three-variable SLSQP; (b) the tour on 8, 12,
50, 300 and 1,000 constellations: exact, heuristic and the paper's genetic
algorithm at equal time, against the best known (the best of two 20 s heuristic
runs) and the minimum-spanning-tree lower bound.

Run: .venv/bin/python benchmarks/planning.py
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ground_station import tour  # noqa: E402
from ground_station.planning.constellation import Limits, solve_full, solve_reduced  # noqa: E402
from protocol.scene import parse_scene  # noqa: E402

SCENE = {"name": "bench", "flight_altitude_m": 50,
         "camera": {"focal_length_mm": 4.7, "aperture_deg": 60, "resolution_px": 1024},
         "min_resolution_px_per_m": 25, "start": [[0, 0], [0, 10]],
         "cuboids": [{"center": [1000, 1000], "size": [10, 10], "height_m": 10}]}


def constellations(n: int = 1000) -> None:
    rng = np.random.default_rng(0)
    scene = parse_scene(SCENE)
    lim = Limits.of(scene)
    lengths = rng.uniform(0.5, lim.l_max_m, n)
    fast, slow, gap = [], [], []
    for L in lengths:
        t0 = time.perf_counter()
        solve_reduced(scene, float(L), lim)
        fast.append(time.perf_counter() - t0)
    for L in lengths[:200]:
        t0 = time.perf_counter()
        f = solve_full(scene, float(L), lim, start=(0.0, lim.d_max_m * 0.9, float(L)))
        slow.append(time.perf_counter() - t0)
        gap.append(solve_reduced(scene, float(L), lim).total / f.total - 1)
    fast, slow = np.array(fast) * 1e3, np.array(slow) * 1e3
    print(f"(a) constellation per segment, {n} random segments")
    print(f"    reduced (1-D, default): median {np.median(fast):.3f} ms, p99 {np.percentile(fast, 99):.3f} ms "
          f"(target median <= 2 ms)")
    print(f"    full SLSQP baseline:    median {np.median(slow):.3f} ms, p99 {np.percentile(slow, 99):.3f} ms; "
          f"speed-up {np.median(slow) / np.median(fast):.1f}x; cost of reduced vs SLSQP: "
          f"max {max(gap) * 100:+.3f} %")


def instance(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    side = 40.0 * np.sqrt(n)
    lead = rng.uniform(0, side, (n, 2))
    ang = rng.uniform(0, 2 * np.pi, n)
    base = rng.uniform(2, 20, n)
    fol = lead + np.column_stack([np.cos(ang), np.sin(ang)]) * base[:, None]
    return tour.leg_costs(np.array([[0.0, 0.0], [0.0, 10.0]]), np.stack([lead, fol], 1))


def tours() -> None:
    print("(b) tour: cost (gap to best known) and time")
    print(f"    {'n':>5s} {'exact':>18s} {'heuristic':>24s} {'genetic (same time)':>26s} {'best known':>11s} "
          f"{'MST bound':>10s}")
    for n in (8, 12, 50, 300, 1000):
        c = instance(n, n)
        ex = tour.solve(c, "exact") if n <= 13 else None
        budget = {8: 0.05, 12: 0.1, 50: 0.5, 300: 1.0, 1000: 2.0}[n]
        t0 = time.perf_counter()
        he = tour.solve(c, "heuristic", time_budget_s=budget)
        he_time = time.perf_counter() - t0
        ga = tour.solve(c, "genetic", time_budget_s=he_time)
        best = ex.cost if ex else min([he.cost] + [tour.solve(c, "heuristic", time_budget_s=20.0, seed=s).cost
                                                   for s in (1, 2)])
        g = lambda r: (r.cost / best - 1) * 100
        ex_s = f"{ex.cost:8.0f} {ex.time_s:6.2f} s" if ex else f"{'-':>18s}"
        print(f"    {n:5d} {ex_s:>18s} {he.cost:9.0f} ({g(he):5.2f} %) {he_time:5.2f} s "
              f"{ga.cost:10.0f} ({g(ga):6.1f} %) {ga.time_s:5.2f} s {best:11.0f} {he.lower_bound:10.0f}")
    print("    targets: exact optimum for 12 in <= 1 s; heuristic within 1 % on 12 and of the best known on 300"
          " in <= 1 s; heuristic better than the GA at equal time")


if __name__ == "__main__":
    constellations()
    tours()
