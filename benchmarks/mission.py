"""The paper-like scene end to end (mc-demo --lockstep): wall time, real-time
factor, mission time against the lower bound and against the paper's own run
(115 s of flight for 8 constellations), formation error, downward overlap.

Run: .venv/bin/python benchmarks/mission.py [--runs 2]
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from protocol.plan import load_plan  # noqa: E402
from ground_station.reports.run_report import mission_time_lower_bound_s  # noqa: E402

PAPER_MISSION_S = 115.0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=2)
    p.add_argument("--scene", default=str(ROOT / "scenes" / "paper.yaml"))
    args = p.parse_args()
    demo = str(Path(sys.executable).with_name("mc-demo"))
    for k in range(args.runs):
        out = Path(tempfile.mkdtemp(prefix="mc-mission-")) / "run"
        t0 = time.monotonic()
        subprocess.run([demo, "--scene", args.scene, "--lockstep", "--out", str(out), "--fleet", f"benchm{k}"],
                       capture_output=True, timeout=900)            # judged below, complete or not
        wall = time.monotonic() - t0
        s = json.loads((out / "summary.json").read_text())
        bound = mission_time_lower_bound_s(load_plan(out / "plan.json"))
        fe, ft, fh = s["formation_error_m"], s["formation_error_transit_m"], s["formation_error_holding_m"]
        print(f"run {k + 1}: wall {wall:.1f} s (whole command), flight {s['flight_time_s']:.1f} s, "
              f"real-time factor {s['flight_time_s'] / wall:.1f}x (target >= 5x)")
        print(f"  mission time {s['mission_time_s']:.1f} s; lower bound {bound:.1f} s (ratio "
              f"{s['mission_time_s'] / bound:.2f}); the paper's run {PAPER_MISSION_S:.0f} s (ratio "
              f"{s['mission_time_s'] / PAPER_MISSION_S:.2f}); leader path planned {s['leader_path_m']} m, flown "
              f"{s['flown_leader_path_m']} m")
        print(f"  formation error rms {fe['rms']} / p95 {fe['p95']} / max {fe['max']} m; in transit rms {ft['rms']} "
              f"max {ft['max']}; holding rms {fh['rms']} max {fh['max']}")
        print(f"  downward overlap min {s['downward_overlap_min']}, below 50 % for "
              f"{s['downward_overlap_below_50pct_s']} s; captures within tolerance "
              f"{s['captures_within_tolerance']}/{s['constellations']}")


if __name__ == "__main__":
    main()
