"""Planning at city scale: time and peak memory of `make_plan` on generated districts of
about 1,000, 5,000 and 20,000 constellations (a square grid of blocks 70 m apart, each
a building of random size, heading and height, like scenes/large_city.yaml), each in
its own process. The ratio is each size's time per constellation against the 1,000's,
measured in the same run (1.0: linear).

Run: .venv/bin/python benchmarks/scale.py [--sizes 1000,5000,20000]
"""
from __future__ import annotations

import argparse
import json
import math
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

CONSTELLATIONS_PER_BUILDING = 8.5      # measured on such districts


def district(buildings: int, seed: int = 7) -> dict:
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(buildings))
    cuboids = []
    for i in range(buildings):
        bi, bj = divmod(i, side)
        cuboids.append({"center": [60.0 + bi * 70.0 + float(rng.uniform(-8, 8)),
                                   60.0 + bj * 70.0 + float(rng.uniform(-8, 8))],
                        "size": [float(rng.uniform(18, 36)), float(rng.uniform(18, 36))],
                        "yaw_deg": float(rng.uniform(-30, 30)), "height_m": float(rng.uniform(10, 45))})
    return {"name": f"district-{buildings}", "flight_altitude_m": 60,
            "camera": {"focal_length_mm": 4.7, "aperture_deg": 60, "resolution_px": 1024},
            "min_resolution_px_per_m": 25, "weights": {"depth": 1.0, "match": 1.0},
            "start": [[0.0, 0.0], [0.0, 10.0]], "cuboids": cuboids}


def plan_one(buildings: int) -> dict:
    """In this process: plan the district, report its figures."""
    from ground_station.planning.planner import make_plan
    from protocol.scene import parse_scene
    scene = parse_scene(district(buildings))
    t0 = time.perf_counter()
    plan = make_plan(scene)
    elapsed = time.perf_counter() - t0
    return {"buildings": buildings, "constellations": len(plan.constellations), "time_s": elapsed,
            "tour_gap": (plan.planner.objective_value / plan.planner.lower_bound - 1) if plan.planner.lower_bound
            else None, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
            "worker_peak_rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="1000,5000,20000")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one:
        print(json.dumps(plan_one(args.one)))
        return
    print("planning generated districts (one process each): time, peak memory; ratio = time per constellation"
          " / the smallest's")
    base = None
    for n in (int(x) for x in args.sizes.split(",")):
        buildings = max(1, round(n / CONSTELLATIONS_PER_BUILDING))
        out = subprocess.run([sys.executable, __file__, "--one", str(buildings)], capture_output=True, text=True,
                             timeout=1800)
        if out.returncode != 0:
            print(f"  {n}: failed\n{out.stderr[-2000:]}")
            continue
        r = json.loads(out.stdout.strip().splitlines()[-1])
        per = r["time_s"] / r["constellations"]
        base = base or per
        print(f"  ~{n}: {r['buildings']} buildings, {r['constellations']} constellations in {r['time_s']:.1f} s, "
              f"peak {r['peak_rss_mb']:.0f} MB (each worker at most {r['worker_peak_rss_mb']:.0f} MB), "
              f"tour {r['tour_gap'] * 100:.0f} % over its spanning-tree bound; "
              f"ratio {per / base:.2f}")
    print("  targets: 20,000 constellations in <= 2 min and <= 2 GB")


if __name__ == "__main__":
    main()
