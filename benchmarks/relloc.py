"""Relative localization per fix on rendered frame pairs with known truth: the time
of feature extraction, matching and pose (median, p99, one core), and the error of
each pose variant: the default (5-point RANSAC inliers, translation direction with
roll and pitch from the attitudes and the relative heading refined from the images,
UWB scale), the same with the whole rotation from the attitudes, and plain 5-point
(cv2.recoverPose, its own rotation, UWB scale). Attitude errors as the simulator's:
white noise plus a bias per vehicle.

Then over whole missions with the simulator's default noise (GNSS bias about 1 m
per UAV): the error of the fused relative position the follower flew on (holding,
transit) and the formation error at capture, on relative localization beside the
same mission on GNSS only.

Run: .venv/bin/python benchmarks/relloc.py [--pairs 60] [--scene paper] [--seeds 1 2 3]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from protocol.downward_camera import DownwardCamera, world_from_camera  # noqa: E402
from simulator.camera import GroundRenderer  # noqa: E402
from simulator.sensors import NoiseSettings  # noqa: E402
from uav_agent.relative_pose import extract, match, relative_position  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from demo_runs import run_demo  # noqa: E402


def plain_five_point(cam, a, b, el, range_m):
    E, mask = cv2.findEssentialMat(a, b, cam.K, method=cv2.RANSAC, prob=0.999, threshold=1.0)
    if E is None or E.shape != (3, 3):
        return None
    _, R, t, _ = cv2.recoverPose(E, a, b, cam.K, mask=mask)
    # t: leader-camera position in the follower camera frame; the follower's centre in
    # the leader camera frame is -R^T t
    c_f_in_l = (-R.T @ t).ravel()
    return range_m * (world_from_camera(el) @ c_f_in_l)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pairs", type=int, default=60)
    p.add_argument("--attitude-noise-deg", type=float, default=0.1, help="roll and pitch white noise")
    p.add_argument("--scene", default="paper")
    p.add_argument("--seeds", nargs="*", type=int, default=[1, 2, 3])
    args = p.parse_args()
    per_fix(args)
    if args.seeds:
        missions(args.scene, args.seeds)


def missions(scene: str, seeds: list[int]) -> None:
    print(f"missions on '{scene}', GNSS error on, seeds {seeds}:")
    print(f"{'seed':>4s} {'mode':8s} {'fused hold rms/p95 m':>21s} {'fused transit rms/p95 m':>24s} "
          f"{'capture err mean/max m':>23s} {'ok':>5s} {'mission s':>9s}")
    means = {"relative": [], "gnss": []}
    for seed in seeds:
        for mode, relloc in (("relative", "on"), ("gnss", "off")):
            s = run_demo(scene, "--gnss-error", "on", "--relloc", relloc, "--seed", str(seed), tag=f"rl{relloc}")
            fe = np.array([v["formation_error_m"] for v in s["capture_verdicts"]], float)
            means[mode].append(np.nanmean(fe))
            f = s["relloc_fused_error_m"]
            cell = lambda d: f"{d['rms']:.3f}/{d['p95']:.3f}" if d["rms"] is not None else "-"
            print(f"{seed:4d} {mode:8s} {cell(f['holding']):>21s} {cell(f['transit']):>24s} "
                  f"{np.nanmean(fe):11.3f}/{np.nanmax(fe):.3f} {s['captures_within_tolerance']:>2d}/"
                  f"{s['constellations']:<2d} {s['mission_time_s']:9.1f}")
    ratio = np.mean(means["gnss"]) / np.mean(means["relative"])
    print(f"  formation error at capture, GNSS only / relative: {ratio:.1f}x (target >= 5x); "
          f"fused error while holding: target <= 0.10 m rms")


VARIANTS = (("default", "heading from the images (default)"), ("attitude", "rotation from attitudes"),
            ("plain", "plain 5-point (recoverPose)"))


def per_fix(args) -> None:
    cv2.setNumThreads(1)
    cam = DownwardCamera()
    r = GroundRenderer(cam)
    rng = np.random.default_rng(11)
    noise = NoiseSettings()
    white = np.radians([args.attitude_noise_deg] * 2 + [noise.yaw_white_deg])
    bias = np.radians([noise.attitude_bias_deg] * 2 + [noise.yaw_bias_deg])
    conditions = {"white noise": white, "white noise + biases": np.hypot(white, bias)}
    t_ex, t_match, t_pose = [], [], []
    errors = {(c, v): [] for c in conditions for v, _ in VARIANTS}
    for _ in range(args.pairs):
        pl = np.array([*rng.uniform(-300, 300, 2), -50.0])
        b, ang = rng.uniform(2.5, 20.0), rng.uniform(0, 2 * np.pi)
        off = np.array([b * np.cos(ang), b * np.sin(ang), rng.uniform(-0.3, 0.3)])
        el = np.radians([*rng.uniform(-4, 4, 2), rng.uniform(0, 360)])
        ef = el + np.radians([*rng.uniform(-3, 3, 2), rng.uniform(-3, 3)])
        il, iff = r.render(pl, el), r.render(pl + off, ef)
        t0 = time.perf_counter()
        fl = extract(il)
        t_ex.append(time.perf_counter() - t0)
        ff = extract(iff)
        t0 = time.perf_counter()
        a, c = match(fl, ff)
        t_match.append(time.perf_counter() - t0)
        rng_m = float(np.linalg.norm(off) + 0.05 * rng.standard_normal())
        for condition, sigma in conditions.items():
            nl, nf = (e + sigma * rng.standard_normal(3) for e in (el, ef))
            t0 = time.perf_counter()
            fix = relative_position(cam, a, c, nl, nf, rng_m)
            t_pose.append(time.perf_counter() - t0)
            given = relative_position(cam, a, c, nl, nf, rng_m, refine_yaw=False)
            for name, rel in (("default", fix.rel_ned_m if fix.valid else None),
                              ("attitude", given.rel_ned_m if given.valid else None),
                              ("plain", plain_five_point(cam, a, c, nl, rng_m))):
                if rel is not None:
                    errors[condition, name].append(np.linalg.norm(rel[:2] - off[:2]))
    ms = lambda x: f"median {np.median(x) * 1e3:.1f} ms, p99 {np.percentile(x, 99) * 1e3:.1f} ms"
    total = np.array(t_ex) + np.array(t_match) + np.array(t_pose[::len(conditions)])
    print(f"{args.pairs} rendered pairs, baselines 2.5-20 m at 50 m, attitudes within 4 deg, UWB 0.05 m; attitude "
          f"white noise {args.attitude_noise_deg} deg roll/pitch and {noise.yaw_white_deg} deg yaw, biases (the "
          f"simulator's) {noise.attitude_bias_deg} / {noise.yaw_bias_deg} deg")
    print(f"  extraction (one frame) {ms(t_ex)}; matching {ms(t_match)}; pose {ms(t_pose)}; "
          f"one fix (extract + match + pose) {ms(total)} (target <= 30 ms median)")
    for condition in conditions:
        print(f"  {condition}:")
        rms = {v: float(np.sqrt(np.mean(np.square(errors[condition, v])))) for v, _ in VARIANTS}
        for name, label in VARIANTS:
            e = np.array(errors[condition, name])
            print(f"    {label:34s} rms {rms[name]:.3f} m, p95 {np.percentile(e, 95):.3f} m, max {e.max():.3f} m, "
                  f"{args.pairs - len(e)} rejected; {rms[name] / rms['default']:.2f}x the default")
    print("  target: default <= 0.15 m rms")


if __name__ == "__main__":
    main()
