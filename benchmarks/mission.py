"""Whole missions end to end (mc-demo --lockstep), holding and flying through, side by
side in one run: wall time and real-time factor, mission time, the span from the first
capture to the last against the stop-and-go lower bound (5 m/s, 1.5 m/s^2, the 2 s
hold), the captures judged from truth (formation, images' sync, the team's velocities),
the walls' depth error; scenes too large to fly here are planned both ways.

Run: .venv/bin/python benchmarks/mission.py [--scenes paper city_block] [--plan-only large_city]
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ground_station.planning.planner import make_plan  # noqa: E402
from ground_station.reports.run_report import capture_span_lower_bound_s, summarize  # noqa: E402
from protocol.plan import load_plan  # noqa: E402
from protocol.scene import load_scene  # noqa: E402

MODES = ("hold", "fly_through")


def fly(scene: Path, mode: str, images: bool, k: int) -> dict:
    out = Path(tempfile.mkdtemp(prefix=f"mc-mission-{mode}-")) / "run"
    demo = str(Path(sys.executable).with_name("mc-demo"))
    t0 = time.monotonic()
    subprocess.run([demo, "--scene", str(scene), "--lockstep", "--out", str(out), "--fleet", f"benchm{k}",
                    "--capture", mode, "--capture-images", "on" if images else "off"],
                   capture_output=True, timeout=3600)                  # judged below, complete or not
    wall = time.monotonic() - t0
    s, verdicts = summarize(out)
    plan = load_plan(out / "plan.json")
    times = sorted(v.t_s for v in verdicts if np.isfinite(v.t_s))
    walls = json.loads((out / "quality.json").read_text())["walls"] if (out / "quality.json").exists() else []
    depth = [w["depth_error_m"]["median"] for w in walls if w["depth_error_m"]["median"] is not None]
    return {"out": out, "wall_s": wall, "flight_s": s["flight_time_s"], "mission_s": s["mission_time_s"],
            "span_s": times[-1] - times[0] if len(times) > 1 else float("nan"),
            "bound_s": capture_span_lower_bound_s(plan), "ok": s["captures_within_tolerance"],
            "n": s["constellations"], "formation_max_m": max(v.formation_error_m for v in verdicts),
            "sync_max_ms": 1000 * max(v.sync_s for v in verdicts),
            "velocity_spread_max_m_s": max(v.velocity_spread_m_s for v in verdicts),
            "pass_speed_max_m_s": max(min(v.speeds_m_s) for v in verdicts),
            "depth_median_m": float(np.median(depth)) if depth else float("nan")}


def planned(scene_path: Path) -> None:
    for mode in MODES:
        scene = load_scene(scene_path).with_capture_mode(mode)
        t0 = time.perf_counter()
        plan = make_plan(scene)
        passing = [leg.pass_speed_m_s for leg in plan.legs if leg.pass_speed_m_s > 0]
        print(f"  {scene_path.stem} {mode:11s} planned in {time.perf_counter() - t0:.1f} s: {len(plan.constellations)} "
              f"constellations, {len(passing)} passed at speed (up to {max(passing, default=0.0):.2f} m/s), "
              f"makespan / tour {plan.makespan_s or plan.teams[0].cost_s} s (legs rest to rest)")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenes", nargs="*", default=["paper", "city_block"], help="scenes/NAME.yaml flown both ways")
    p.add_argument("--plan-only", nargs="*", default=["large_city"], help="scenes/NAME.yaml planned both ways")
    p.add_argument("--no-capture-images", action="store_true", help="fly without the capture images (faster)")
    args = p.parse_args()
    k = 0
    for name in args.scenes:
        runs = {}
        for mode in MODES:
            runs[mode] = r = fly(ROOT / "scenes" / f"{name}.yaml", mode, not args.no_capture_images, k)
            k += 1
            print(f"{name} {mode:11s}: {r['ok']}/{r['n']} within tolerance; mission {r['mission_s']:.1f} s; captures "
                  f"span {r['span_s']:.1f} s = {r['span_s'] / r['bound_s']:.2f}x the stop-and-go bound "
                  f"{r['bound_s']:.1f} s; wall {r['wall_s']:.1f} s ({r['flight_s'] / r['wall_s']:.1f}x real time)")
            print(f"  at the captures: formation max {r['formation_max_m']:.3f} m, images {r['sync_max_ms']:.0f} ms "
                  f"apart at most, velocities {r['velocity_spread_max_m_s']:.3f} m/s apart at most, fastest pass "
                  f"{r['pass_speed_max_m_s']:.2f} m/s; walls' median depth error {100 * r['depth_median_m']:.1f} cm "
                  f"({r['out']})")
        h, f = runs["hold"], runs["fly_through"]
        print(f"{name}: fly-through / hold: mission {f['mission_s'] / h['mission_s']:.2f}, captures span "
              f"{f['span_s'] / h['span_s']:.2f}, depth error {f['depth_median_m'] / h['depth_median_m']:.2f}")
    for name in args.plan_only:
        planned(ROOT / "scenes" / f"{name}.yaml")


if __name__ == "__main__":
    main()
