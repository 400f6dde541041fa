"""The assessment at scale: a run folder of N constellations (the large city's first N,
rendered at their planned poses, a follower's believed position 2 cm off along the
baseline), assessed in this process, and on a local Dask cluster of 1 and of 2 workers:
seconds per constellation and the ratio against the in-process run measured here.

Run: .venv/bin/python benchmarks/assessment.py [--constellations 100]
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ground_station.assessment.assess import assess_run  # noqa: E402
from ground_station.assessment.distributed_assessment import DaskCluster, InProcess  # noqa: E402
from ground_station.planning.planner import make_plan  # noqa: E402
from protocol.scene import load_scene  # noqa: E402
from simulator.capture_camera import CaptureWriter  # noqa: E402


def render_run(out: Path, n: int) -> int:
    scene = load_scene(ROOT / "scenes" / "large_city.yaml")
    plan = make_plan(scene)
    (out / "plan.json").write_text(plan.to_json())
    writer = CaptureWriter(out, scene)
    team = plan.teams[0]
    for cid in team.order[:n]:
        c = plan.constellation(cid)
        lead = np.array([c.poses[0].north_m, c.poses[0].east_m])
        for j, (uav, pose) in enumerate(zip(team.uavs, c.poses)):
            pos = np.array([pose.north_m, pose.east_m, -plan.altitude_m(pose)])
            along = np.array([pose.north_m, pose.east_m]) - lead
            off = np.zeros(3) if j == 0 else np.array([*(0.02 * along / max(np.linalg.norm(along), 1e-9)), 0.0])
            euler = np.array([0.0, 0.0, math.radians(pose.yaw_deg)])
            writer.add(cid, uav, 10.0 * cid, pos, euler, pos + off, euler, pose.gimbal_pitch_deg)
    writer.close()
    return min(n, len(team.order))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--constellations", type=int, default=100)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(tmp)
        t0 = time.perf_counter()
        n = render_run(run, args.constellations)
        print(f"{n} constellations rendered in {time.perf_counter() - t0:.0f} s")
        times = {}
        for name, make in (("in process", InProcess), ("1 worker", lambda: DaskCluster(workers=1)),
                           ("2 workers", lambda: DaskCluster(workers=2))):
            t0 = time.perf_counter()
            with make() as engine:
                result = assess_run(run, engine=engine)
            times[name] = time.perf_counter() - t0
            m = result.model
            print(f"  {name:10}: {times[name]:7.1f} s, {times[name] / n:.2f} s per constellation "
                  f"(x{times[name] / times['in process']:.2f} of in process); {result.model_points} model points, "
                  f"aligned F1 at 10 cm {m.aligned.f1[0.1]:.2f}")


if __name__ == "__main__":
    main()
