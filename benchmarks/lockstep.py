"""Lockstep speed: where each simulated second's CPU goes, per process.

Flies the default demo (paper-like scene) in lockstep twice in one run: bare (no
relative localization, no capture images, no GNSS error: the simulator, the agents and
the bus) as the baseline, and with everything on (the vision at the camera's rate, the capture
images rendered and assessed). The process tree's CPU is sampled every 0.2 s
(psutil); each process's CPU seconds per simulated second, the demo's real-time
factor (simulated seconds over the flight's wall time) and the whole run's wall time.

Run: .venv/bin/python benchmarks/lockstep.py [--scene paper] [--runs 1]
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import psutil

ROOT = Path(__file__).resolve().parent.parent
CASES = (("bare", ["--relloc", "off", "--capture-images", "off", "--gnss-error", "off"]),   # GNSS-only with
         ("everything on", []))                                  # its error, a pair is metres off: judged failed


def role(p: psutil.Process) -> str:
    """A process's name in the table: what it runs, and for whom."""
    cmd = p.cmdline()
    joined = " ".join(cmd)
    who = cmd[cmd.index("--id") + 1] if "--id" in cmd else ""
    for key, name in (("vision_process", f"vision {who}"), ("mc-agent", f"agent {who}"), ("mc-sim", "simulator"),
                      ("mc-router", "router"), ("mc-demo", "ground station (mc-demo)")):
        if key in joined:
            return name
    return Path(cmd[0]).name if cmd else "?"


def fly(scene: Path, args: list[str]) -> dict:
    out = Path(tempfile.mkdtemp(prefix="mc-lockstep-")) / "run"
    cmd = [str(Path(sys.executable).with_name("mc-demo")), "--scene", str(scene), "--lockstep", "--out", str(out),
           "--fleet", f"ls{time.monotonic_ns() % 100000}", *args]
    t0 = time.perf_counter()
    demo = psutil.Popen(cmd, stdout=open(out.parent / "demo.log", "w"), stderr=open(out.parent / "demo.err", "w"),
                        start_new_session=True)
    cpu: dict[int, tuple[str, float]] = {}
    while demo.poll() is None:
        for p in [demo, *demo.children(recursive=True)]:
            try:
                with p.oneshot():
                    t = p.cpu_times()
                    cpu[p.pid] = (cpu[p.pid][0] if p.pid in cpu else role(p), t.user + t.system)
            except psutil.Error:
                continue
        time.sleep(0.2)
    wall = time.perf_counter() - t0
    summary = json.loads((out / "summary.json").read_text()) if (out / "summary.json").exists() else {}
    per_role: dict[str, float] = defaultdict(float)
    for name, seconds in cpu.values():
        per_role[name] += seconds
    return {"exit": demo.returncode, "wall_s": wall, "sim_s": summary.get("flight_time_s"),
            "rtf": summary.get("real_time_factor"), "cpu_s": dict(per_role), "out": str(out)}


def report(name: str, r: dict) -> None:
    sim = r["sim_s"] or float("nan")
    total = sum(r["cpu_s"].values())
    print(f"{name}: exit {r['exit']}, {sim:.1f} s simulated, {r['rtf']}x real time in flight, whole run "
          f"{r['wall_s']:.1f} s wall, {total:.1f} CPU s ({total / sim:.3f} CPU s per simulated s)")
    for role_name, seconds in sorted(r["cpu_s"].items(), key=lambda kv: -kv[1]):
        print(f"    {role_name:28s} {seconds:7.1f} CPU s  {seconds / sim:.3f} per simulated s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="paper")
    ap.add_argument("--runs", type=int, default=1)
    args = ap.parse_args()
    scene = Path(args.scene) if args.scene.endswith(".yaml") else ROOT / "scenes" / f"{args.scene}.yaml"
    results = defaultdict(list)
    for _ in range(args.runs):
        for name, extra in CASES:
            r = fly(scene, extra)
            report(name, r)
            results[name].append(r)
    rtf = {name: sum(r["rtf"] or 0.0 for r in rs) / len(rs) for name, rs in results.items()}
    print(f"real-time factor, everything on / bare: {rtf['everything on'] / rtf['bare']:.2f} "
          f"({rtf['everything on']:.2f}x against {rtf['bare']:.2f}x; target with everything on: the default "
          f"demo >= 5x, two teams >= 3x)")


if __name__ == "__main__":
    main()
