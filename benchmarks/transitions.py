"""The paper's transitions (straight line, formation jumps) against smooth planned
transitions, side by side on three scenes: mission time, formation error in transit,
minimum downward-camera overlap, time with overlap under 50 %, captures.

Run: .venv/bin/python benchmarks/transitions.py [--scenes paper city_block long_legs]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from demo_runs import run_demo  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", nargs="+", default=["paper", "city_block", "long_legs"])
    args = p.parse_args()
    print(f"{'scene':12s} {'mode':7s} {'mission s':>9s} {'transit rms m':>13s} {'transit max m':>13s} "
          f"{'overlap min':>11s} {'<50 % s':>8s} {'captures ok':>11s}")
    for scene in args.scenes:
        res = {mode: run_demo(scene, "--transitions", mode, tag=f"tr{mode}") for mode in ("paper", "smooth")}
        for mode, s in res.items():
            ft = s["formation_error_transit_m"]
            print(f"{scene:12s} {mode:7s} {s['mission_time_s']:9.1f} {ft['rms']:13.3f} {ft['max']:13.3f} "
                  f"{s['downward_overlap_min']:11.3f} {s['downward_overlap_below_50pct_s']:8.2f} "
                  f"{s['captures_within_tolerance']:>5d}/{s['constellations']:<5d}")
        ratio = res["smooth"]["mission_time_s"] / res["paper"]["mission_time_s"]
        print(f"{scene:12s} smooth/paper mission time {ratio:.2f}; figures: {res['smooth']['run_dir']}")
    print("targets (smooth): overlap >= 50 % at every instant, transit max <= 0.5 m, mission time <= paper's")


if __name__ == "__main__":
    main()
