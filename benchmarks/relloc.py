"""Relative localization per fix on rendered frame pairs with known truth: the time
of feature extraction, matching and pose (median, p99, one core), and the error of
each pose variant: the default (5-point RANSAC inliers, translation direction with
the attitude-given rotation, UWB scale) against plain 5-point (cv2.recoverPose, its
own rotation, UWB scale).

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
    p.add_argument("--attitude-noise-deg", type=float, default=0.1)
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


def per_fix(args) -> None:
    cv2.setNumThreads(1)
    cam = DownwardCamera()
    r = GroundRenderer(cam)
    rng = np.random.default_rng(11)
    t_ex, t_match, t_pose, err_default, err_plain, invalid = [], [], [], [], [], 0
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
        noisy = lambda e: e + np.radians([args.attitude_noise_deg] * 2 + [0.5]) * rng.standard_normal(3)
        rng_m = float(np.linalg.norm(off) + 0.05 * rng.standard_normal())
        nl, nf = noisy(el), noisy(ef)
        t0 = time.perf_counter()
        fix = relative_position(cam, a, c, nl, nf, rng_m)
        t_pose.append(time.perf_counter() - t0)
        if fix.valid:
            err_default.append(np.linalg.norm(fix.rel_ned_m[:2] - off[:2]))
        else:
            invalid += 1
        plain = plain_five_point(cam, a, c, nl, rng_m)
        if plain is not None:
            err_plain.append(np.linalg.norm(plain[:2] - off[:2]))
    ms = lambda x: f"median {np.median(x) * 1e3:.1f} ms, p99 {np.percentile(x, 99) * 1e3:.1f} ms"
    total = np.array(t_ex) + np.array(t_match) + np.array(t_pose)
    print(f"{args.pairs} rendered pairs, baselines 2.5-20 m at 50 m, attitudes within 4 deg, attitude noise "
          f"{args.attitude_noise_deg} deg roll/pitch and 0.5 deg yaw, UWB 0.05 m")
    print(f"  extraction (one frame) {ms(t_ex)}; matching {ms(t_match)}; pose {ms(t_pose)}; "
          f"one fix (extract + match + pose) {ms(total)} (target <= 30 ms median)")
    ed, ep = np.array(err_default), np.array(err_plain)
    print(f"  attitude-given direction (default): rms {np.sqrt(np.mean(ed ** 2)):.3f} m, p95 "
          f"{np.percentile(ed, 95):.3f} m, max {ed.max():.3f} m, {invalid} rejected (target <= 0.15 m rms)")
    print(f"  plain 5-point (recoverPose):        rms {np.sqrt(np.mean(ep ** 2)):.3f} m, p95 "
          f"{np.percentile(ep, 95):.3f} m, max {ep.max():.3f} m; ratio plain/default "
          f"{np.sqrt(np.mean(ep ** 2)) / np.sqrt(np.mean(ed ** 2)):.1f}")


if __name__ == "__main__":
    main()
