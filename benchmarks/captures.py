"""3D captures: the depth error of rendered pairs, measured against the planner's
prediction, and what each error source costs.

1. Sweep: one wall (12 m long, 10 m high), a level pair at its middle height, baselines
   2, 4 and 8 m at distances 15, 22 and 30 m, rendered from the true poses and
   triangulated (mc-gs assess's dense stereo): measured median and p95 |error| along the
   wall's normal against the prediction (J_depth: the mean of E_max, Eqs. 3-4).
2. Error sources, on the paper scene's planned constellations (rendered, not flown),
   each against the baseline measured in the same run (pixel quantisation alone: the
   true poses believed): + the attitude at the capture (the autopilots' estimates, as the
   simulator's navigation noise: 0.1 deg roll and pitch, 0.5 deg heading white, plus
   biases), + the relative localization's error (the follower's believed position off
   by what the demo measured while holding: 4.5 cm rms horizontal, 0.25 m in height),
   and a follower on GNSS only (1 m bias per horizontal axis, 0.5 m vertical, each UAV
   its own). Each as believed and refined on the images (mc-gs assess's default).
3. ``--missions``: the default demo in lockstep with and without the images rendered
   (the rendering's cost to a mission).
4. ``--planners SCENE ...``: each scene flown twice in lockstep, planned with the
   paper's J_depth (``--depth-model paper``, the baseline) and with the whole error
   budget (the default): the walls' median depth error, the predictions' calibration
   and the scene model's F1, side by side in one run.

Run: .venv/bin/python benchmarks/captures.py [--missions] [--planners scenes/paper.yaml ...]
"""
from __future__ import annotations

import argparse
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ground_station.assessment.assess import WallRow, pair_points  # noqa: E402
from ground_station.planning.planner import make_plan  # noqa: E402
from ground_station.planning.wall_rows import depth_cost  # noqa: E402
from ground_station.assessment.capture_poses import CameraPose, CaptureImage  # noqa: E402
from protocol.plan import Segment  # noqa: E402
from protocol.scene import load_scene, parse_scene  # noqa: E402
from simulator.capture_camera import K, SceneRenderer, camera_attitudes  # noqa: E402

PAPER = ROOT / "scenes" / "paper.yaml"


def _shot(renderer, pos, true_euler, est_euler, pitch_deg, believed_pos) -> tuple[np.ndarray, CaptureImage]:
    r_true, r_believed = camera_attitudes(true_euler, est_euler, pitch_deg)
    image = renderer.render(pos, r_true)
    cap = CaptureImage(Path("-"), 0, 0, 0.0, CameraPose(pos, r_true), CameraPose(believed_pos, r_believed))
    return image, cap


def _errors(pts) -> tuple[float, float, int]:
    e = np.abs(pts.error_m) if pts is not None else np.zeros(0)
    return (float(np.median(e)), float(np.percentile(e, 95)), len(e)) if len(e) else (math.nan, math.nan, 0)


def sweep() -> None:
    scene = parse_scene({"name": "wall", "flight_altitude_m": 50, "min_resolution_px_per_m": 25,
                         "camera": {"focal_length_mm": 4.7, "aperture_deg": 60, "resolution_px": 1024},
                         "start": [[-60, 0], [-60, 10]],
                         "cuboids": [{"center": [0.0, 6.0], "size": [12.0, 12.0], "height_m": 10.0}]})
    renderer = SceneRenderer(scene)
    seg = Segment(0, (-6.0, 0.0), (6.0, 0.0), 0, 0, 0.0, 10.0)         # the west wall, facing west
    wall = WallRow(np.asarray(seg.start), seg.direction, seg.normal, seg.length_m, 0.0, 10.0)
    cam = K(scene.camera)
    yaw = math.atan2(-seg.normal[1], -seg.normal[0])
    print("sweep: level pair at 5 m, wall 12 m x 10 m, true poses")
    print(f"  {'baseline':>8} {'distance':>8} {'predicted':>10} {'median':>8} {'p95':>8} {'median/pred':>11} points")
    for b in (2.0, 4.0, 8.0):
        for y in (15.0, 22.0, 30.0):
            mid = np.asarray(seg.start) + seg.direction * seg.length_m / 2 + seg.normal * y
            shots = []
            for side in (-0.5, 0.5):
                ne = mid + seg.direction * side * b
                pos = np.array([ne[0], ne[1], -5.0])
                euler = np.array([0.0, 0.0, yaw])
                shots.append(_shot(renderer, pos, euler, euler, 0.0, pos))
            pts = pair_points(shots[0], shots[1], cam, wall)
            xs = np.array([[seg.length_m / 2 - b / 2, seg.length_m / 2 + b / 2]])
            pred = float(depth_cost(scene, xs, seg.length_m, np.array([y]), np.array([5.0]), np.array([0.0]),
                                    0.0, 10.0)[0])
            med, p95, n = _errors(pts)
            print(f"  {b:8.1f} {y:8.1f} {pred:10.3f} {med:8.3f} {p95:8.3f} {med / pred:11.3f} {n}")


SOURCES = ("quantisation alone (true poses)", "+ attitude at the capture", "+ relative localization",
           "follower on GNSS only")


def sources(seed: int = 3) -> None:
    scene = load_scene(PAPER)
    plan = make_plan(scene)
    renderer = SceneRenderer(scene)
    cam = K(scene.camera)
    rng = np.random.default_rng(seed)
    rows = {s: {"believed": [], "refined": []} for s in SOURCES}
    t0 = time.perf_counter()
    for c in plan.constellations:
        seg = next(s for s in plan.segments if s.id == c.segment)
        wall = WallRow.of(seg, plan)
        att_err = [np.radians(rng.normal(0, [0.1, 0.1, 0.5]) + rng.normal(0, [0.05, 0.05, 0.3])) for _ in range(2)]
        relloc = np.array([*rng.normal(0, 0.045 / math.sqrt(2), 2), rng.normal(0, 0.25)])
        gnss = [np.array([*rng.normal(0, 1.0, 2), rng.normal(0, 0.5)]) for _ in range(2)]
        for source in SOURCES:
            shots = []
            for j, p in enumerate(c.poses):
                pos = np.array([p.north_m, p.east_m, -plan.altitude_m(p)])
                euler = np.array([0.0, 0.0, math.radians(p.yaw_deg)])
                est = euler if source == SOURCES[0] else euler - att_err[j]
                believed = pos.copy()
                if source == SOURCES[2] and j == 1:
                    believed = pos + relloc
                if source == SOURCES[3]:
                    believed = pos + gnss[j]
                shots.append(_shot(renderer, pos, euler, est, p.gimbal_pitch_deg, believed))
            rows[source]["believed"].append(_errors(pair_points(shots[0], shots[1], cam, wall))[0])
            rows[source]["refined"].append(_errors(pair_points(shots[0], shots[1], cam, wall, refine=True))[0])
    pred = np.median([c.cost_depth for c in plan.constellations])
    base = {k: np.nanmedian(rows[SOURCES[0]][k]) for k in ("believed", "refined")}
    print(f"\nerror sources: paper scene, {len(plan.constellations)} constellations rendered at their planned poses "
          f"({time.perf_counter() - t0:.0f} s); predicted (median J_depth) {pred:.3f} m")
    print(f"  {'source':34} {'as believed':>12} {'ratio':>7} {'refined':>9} {'ratio':>7} {'walls within':>12}")
    for s in SOURCES:
        b, r = np.nanmedian(rows[s]["believed"]), np.nanmedian(rows[s]["refined"])
        within = sum(1 for v, c in zip(rows[s]["refined"], plan.constellations) if v <= c.cost_depth)
        print(f"  {s:34} {b:10.3f} m {b / base['believed']:7.1f} {r:7.3f} m {r / base['refined']:7.1f} "
              f"{within:>6}/{len(plan.constellations)}")


def missions() -> None:
    import json
    print("\nthe rendering's cost to the default demo in lockstep (the mission's wall time, before assess)")
    walls = {"off": [], "on": []}
    for flag in ("off", "on", "off", "on"):
        with tempfile.TemporaryDirectory() as out:
            subprocess.run([sys.executable, "-m", "ground_station.operations.demo", "--lockstep", "--out", out,
                            "--capture-images", flag], cwd=ROOT, capture_output=True)
            s = json.loads((Path(out) / "summary.json").read_text())
            walls[flag].append(s["wall_time_s"])
            print(f"  images {flag:3}: {s['wall_time_s']:6.1f} s wall for {s['mission_time_s']:.1f} s of mission")
    print(f"  ratio on/off: {np.mean(walls['on']) / np.mean(walls['off']):.3f}")


def _flown(scene: str, model: str, out: str) -> dict:
    import json
    subprocess.run([sys.executable, "-m", "ground_station.operations.demo", "--lockstep", "--scene", scene,
                    "--out", out, "--depth-model", model], cwd=ROOT, capture_output=True)
    q = json.loads((Path(out) / "quality.json").read_text())
    med = [w["depth_error_m"]["median"] for w in q["walls"] if w["depth_error_m"]["median"] is not None]
    pred = [w["predicted_depth_error_m"] for w in q["walls"] if w["depth_error_m"]["median"] is not None]
    return {"walls": len(q["walls"]), "median": float(np.median(med)),
            "within": sum(m <= p for m, p in zip(med, pred)),
            "tight": sum(m <= p <= 2.5 * m for m, p in zip(med, pred)),
            "f1": q["scene"]["aligned"]["f1"]["0.1"], "f1_abs": q["scene"]["absolute"]["f1"]["0.1"]}


def planners(scenes: list[str]) -> None:
    print("\nplanners side by side: each scene flown (lockstep) with the paper's J_depth and with the whole budget")
    print(f"  {'scene':22} {'J_depth':7} {'walls':>5} {'median':>8} {'within':>7} {'<=2.5x':>7} {'F1@10 al.':>9} "
          f"{'abs.':>6}")
    for scene in scenes:
        got = {}
        for model in ("paper", "budget"):
            with tempfile.TemporaryDirectory() as out:
                got[model] = r = _flown(scene, model, out)
            print(f"  {Path(scene).stem:22} {model:7} {r['walls']:5d} {r['median']:8.3f} {r['within']:4d}/{r['walls']:<2d}"
                  f" {r['tight']:4d}/{r['walls']:<2d} {r['f1']:9.2f} {r['f1_abs']:6.2f}")
        print(f"  {'':22} ratio paper / budget median: {got['paper']['median'] / got['budget']['median']:.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--missions", action="store_true")
    ap.add_argument("--planners", nargs="*", metavar="SCENE", help="scenes to fly with both J_depth models")
    ap.add_argument("--skip-rendered", action="store_true", help="only the flown parts")
    args = ap.parse_args()
    if not args.skip_rendered:
        sweep()
        sources()
    if args.missions:
        missions()
    if args.planners:
        planners(args.planners)


if __name__ == "__main__":
    main()
