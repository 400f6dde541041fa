"""Sorties: the generated city (scenes/large_city.yaml) flown on batteries of 20 min
(and 10 and 15 min) with a 20 % reserve and a 60 s swap, priced by energy
(ground_station/planning/sortie_energy.py). The mission time (every
sortie, take-off to landing, and the swaps) of the planner's sorties (the better of the
tour's optimal cut and OR-Tools' routing from it, in the planner's 1 s; and the routing
given 10 s), against the baseline measured in the same run: the single tour cut
greedily where the battery runs out (fly on while the next constellation still leaves
enough to fly home and land).

Run: .venv/bin/python benchmarks/sorties.py
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from dataclasses import replace  # noqa: E402

from ground_station.planning import sorties as sp, tour  # noqa: E402
from ground_station.planning.planner import _leg_times, make_plan, sortie_costs  # noqa: E402
from protocol.plan import TransitionLimits  # noqa: E402
from protocol.scene import Battery, load_scene  # noqa: E402


def main() -> None:
    scene = load_scene(ROOT / "scenes" / "large_city.yaml")
    plan = make_plan(scene)
    poses = np.array([[q.ne for q in c.poses] for c in plan.constellations])
    yaws = np.radians([[q.yaw_deg for q in c.poses] for c in plan.constellations])
    starts = [np.asarray(scene.start[:2], float)]
    times = _leg_times(starts, poses, yaws, TransitionLimits())[0]
    t0 = time.perf_counter()
    order = tour.solve(times, "heuristic", 1.0).order
    tour_s = time.perf_counter() - t0
    print(f"{scene.name}: {len(plan.constellations)} constellations, leader path {plan.leader_path_m / 1000:.1f} km; "
          f"tour by flight time in {tour_s:.1f} s")
    for minutes in (20, 15, 10):
        battery = Battery(60.0 * minutes, 0.2, 60.0)
        (truth,), model = sortie_costs(replace(scene, battery=battery), starts, list(plan.constellations), [times], True)
        legs = truth.with_home_factor(model.home_factor)          # as the planner cuts: the agents' rule for home
        base = sp.greedy_split(order, legs, model)
        print(f"  {minutes} min battery ({100 * model.budget_j / model.pack_j:.0f} % of the pack a sortie):")
        print(f"    baseline, the tour cut greedily: {len(base.sorties)} sorties, {base.total_s / 60:.1f} min")
        rows = [("the tour's optimal cut", lambda: sp.split(order, legs, model)),
                ("planner (best of cut and routing, 1 s)", lambda: sp.plan_sorties(order, truth, model, 1.0)),
                ("routing from the cut, 10 s asked (at most 0.05 s + 10 ms a constellation)",
                 lambda: sp.plan_sorties(order, truth, model, 10.0))]
        for name, run in rows:
            t0 = time.perf_counter()
            r = run()
            el = time.perf_counter() - t0
            margin = 100 * min(r.margins_j(model)) / model.pack_j
            print(f"    {name}: {len(r.sorties)} sorties, {r.total_s / 60:.1f} min "
                  f"({r.total_s / base.total_s:.3f}x the baseline), least margin {margin:.1f} % of the pack, "
                  f"{el:.2f} s")


if __name__ == "__main__":
    main()
