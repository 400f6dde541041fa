"""Vision beside control in one agent process: how much of the GIL the relative
localization's thread holds, and what it does to a control loop's steps.

A vision thread as the follower's (background priority, OpenCV without its own pool,
the agent's 1 ms GIL switch interval)
makes fixes from rendered frame pairs without pause: feature extraction, matching,
5-point pose. Meanwhile the main thread (a) counts in pure Python for a while, the
count against the same without the vision thread giving the share of the time the
vision thread held the GIL; (b) runs the MPC every 50 ms (h = 40, the agents'), its
step time and its lateness against the same loop alone, in the same run.

Run: .venv/bin/python benchmarks/vision_gil.py [--seconds 8]
"""
from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from protocol.downward_camera import DownwardCamera  # noqa: E402
from protocol.model import load_model  # noqa: E402
from simulator.camera import GroundRenderer  # noqa: E402
from uav_agent import trajectory  # noqa: E402
from uav_agent.cli import GIL_SWITCH_S  # noqa: E402
from uav_agent.formation_mpc import FormationMpc, MpcSettings  # noqa: E402
from uav_agent.vision import background_priority  # noqa: E402
from uav_agent.relative_pose import extract, match, relative_position  # noqa: E402


def frames() -> tuple[DownwardCamera, np.ndarray, np.ndarray, np.ndarray]:
    cam = DownwardCamera()
    r = GroundRenderer(cam)
    att = np.radians([1.0, -0.5, 90.0])
    return cam, att, r.render(np.array([0.0, 0.0, -30.0]), att), r.render(np.array([0.5, 2.0, -30.0]), att)


def vision(stop: threading.Event, done: list[int], pair) -> None:
    background_priority()
    cam, att, lead, fol = pair
    while not stop.is_set():
        a, b = match(extract(lead), extract(fol))
        relative_position(cam, a, b, att, att, float(np.hypot(0.5, 2.0)))
        done[0] += 1


def count(seconds: float) -> int:
    n, end = 0, time.perf_counter() + seconds
    while time.perf_counter() < end:
        for _ in range(1000):
            n += 1
    return n


def control(seconds: float) -> tuple[np.ndarray, np.ndarray]:
    mpc = FormationMpc(load_model(), MpcSettings(horizon=40))
    x, steps, late = np.zeros(6), [], []
    t_next = time.perf_counter()
    end = t_next + seconds
    while t_next < end:
        t_next += 0.05
        time.sleep(max(0.0, t_next - time.perf_counter()))
        t0 = time.perf_counter()
        late.append(t0 - t_next)
        rp, rv = trajectory.straight_line(x[[0, 3]], np.array([40.0, 30.0]), 4.5, 0.05, 40)
        x = mpc.Ad @ x + mpc.Bd @ mpc.solve(x, rp, rv).input_m_s
        steps.append(time.perf_counter() - t0)
    return np.array(steps) * 1e3, np.array(late) * 1e3


def with_vision(pair, fn, *args):
    stop, done = threading.Event(), [0]
    t = threading.Thread(target=vision, args=(stop, done, pair), daemon=True)
    t.start()
    while done[0] < 2:
        time.sleep(0.05)
    try:
        before = done[0]
        t0 = time.perf_counter()
        result = fn(*args)
        return result, (done[0] - before) / (time.perf_counter() - t0)
    finally:
        stop.set()
        t.join()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=8.0)
    s = ap.parse_args().seconds
    sys.setswitchinterval(GIL_SWITCH_S)                     # as in the agent
    pair = frames()
    alone = count(s / 2)
    beside, fixes = with_vision(pair, count, s / 2)
    print(f"pure-Python count beside the vision thread: {beside / alone:.3f} of alone ({fixes:.1f} fixes/s)"
          f": the vision thread held the GIL about {max(0.0, 1 - beside / alone) * 100:.0f} % of the time")
    (steps0, late0), (steps1, late1) = control(s), with_vision(pair, control, s)[0]
    for name, st, la in (("alone", steps0, late0), ("beside vision", steps1, late1)):
        print(f"  control loop {name}: step median {np.median(st):.2f} ms, p99 {np.percentile(st, 99):.2f} ms, "
              f"max {st.max():.2f} ms; wake-up late p99 {np.percentile(la, 99):.2f} ms")
    print(f"  ratio beside / alone: step p99 {np.percentile(steps1, 99) / np.percentile(steps0, 99):.2f}")


if __name__ == "__main__":
    main()
