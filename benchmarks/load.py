"""Load: several pairs (default 4, so 8 vehicles), each its own fleet and mission, in
one simulator and one router, missions flown back to back for a stretch of simulated
time (default 600 s). Prints the missions completed, every capture judged from the
simulator's truth (each once, formation within 0.2 m), the agents' control step
(median, p99) and every process's memory over the run, beside one pair measured the
same way in the same run.

The simulator runs at real time (as the vehicles would fly; ``--lockstep``: as fast as
the two cores allow, which saturates them by design).

Run: .venv/bin/python benchmarks/load.py [--pairs 4] [--sim-seconds 600] [--relloc on] [--vision process]
     [--lockstep] [--streams phased|aligned|both] [--cpu-latency-us US] [--rt-priority P]
"""
from __future__ import annotations

import argparse
import csv
import queue
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ground_station.operations.demo import signed_settings  # noqa: E402
from ground_station.operations.launcher import Stack  # noqa: E402
from ground_station.operations.commands import GroundStation, new_mission_id  # noqa: E402
from ground_station.planning.planner import make_plan  # noqa: E402
from ground_station.reports.run_report import agent_timing  # noqa: E402
from protocol.plan import Plan  # noqa: E402
from protocol.scene import load_scene  # noqa: E402
from protocol.bus import Bus, ZenohOptions, zenoh_config  # noqa: E402
from protocol.errors import LinkError  # noqa: E402
from protocol.keys import Keys  # noqa: E402
from protocol.messages import AgentStatus, MissionEvent  # noqa: E402

SPACING_M = 400.0          # each pair's copy of the scene this far east of the last
FORMATION_TOL_M = 0.2


@dataclass
class Fleet:
    name: str
    leader: int
    plan: Plan
    gs: GroundStation | None = None
    mission_id: str | None = None
    pending: str | None = None          # a mission uploaded but not yet started
    completed: list[str] = field(default_factory=list)
    capture_events: Counter = field(default_factory=Counter)

    @property
    def follower(self) -> int:
        return self.leader + 1


def shifted_scene(src: Path, east_m: float, out: Path) -> Path:
    doc = yaml.safe_load(src.read_text())
    doc["start"] = [[n, e + east_m] for n, e in doc["start"]]
    for c in doc["cuboids"]:
        c["center"] = [c["center"][0], c["center"][1] + east_m]
    out.write_text(yaml.safe_dump(doc))
    return out


def rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


class LoadRun:
    def __init__(self, pairs: int, sim_seconds: float, agent_options: list[str], scene: Path,
                 timing: list[str]) -> None:
        self.out = Path(tempfile.mkdtemp(prefix=f"mc-load{pairs}-"))
        self.sim_seconds, self.agent_options, self.timing = sim_seconds, agent_options, timing
        tag = time.monotonic_ns() % 100000
        self.fleets, self.scenes = [], []
        for k in range(pairs):
            path = shifted_scene(scene, k * SPACING_M, self.out / f"scene{k}.yaml")
            self.scenes.append(path)
            plan = make_plan(load_scene(path), uavs=(2 * k + 1, 2 * k + 2))
            self.fleets.append(Fleet(f"load{tag}f{k}", 2 * k + 1, plan))
        self.stack = Stack(self.out, vehicles=2 * pairs, config_file=str(signed_settings(self.out)))
        self.events: queue.Queue = queue.Queue()
        self.sim_t_s = 0.0
        self.dropped = 0
        self.memory: dict[str, list[tuple[float, float]]] = {}

    def start(self) -> None:
        s = self.stack
        s.start_router()
        scenes = [a for p in self.scenes for a in ("--scene", str(p))]
        s.start("sim", "mc-sim", [*scenes, "--vehicles", str(s.vehicles), "--fleets",
                                  ",".join(f.name for f in self.fleets), *self.timing, "--out", str(self.out),
                                  "--port-offset", str(s.port_offset), "--no-gcs-link", *s.common()])
        for f in self.fleets:
            (self.out / f.name).mkdir()
            for uav, role, peer in ((f.leader, "leader", f.follower), (f.follower, "follower", f.leader)):
                s.start_agent(uav, role, ["--peer", str(peer), *self.agent_options], fleet=f.name,
                              out_dir=self.out / f.name)
        self.bus = Bus(zenoh_config(ZenohOptions(connect=(s.endpoint,))))
        for f in self.fleets:
            f.gs = GroundStation(self.bus, Keys(f.name))
            f.gs.follow(lambda e, f=f: self.events.put((f, e)), self._on_status)

    def _on_status(self, st: AgentStatus) -> None:
        self.sim_t_s = max(self.sim_t_s, st.t_s)
        self.dropped = max(self.dropped, st.dropped_messages)

    def _handle(self, f: Fleet, e: MissionEvent) -> None:
        if e.uav_id != f.leader or e.mission_id != f.mission_id:
            return
        if e.kind == "capture":
            f.capture_events[(e.mission_id, e.constellation)] += 1
        elif e.kind == "mission_complete":
            f.completed.append(e.mission_id)
            f.mission_id = None

    def _launch(self, f: Fleet) -> None:
        mission = f.pending = f.pending or new_mission_id(f.plan)
        try:
            f.gs.upload(f.plan, mission, timeout_s=2.0)
            f.gs.command("start", mission, [f.leader, f.follower])
        except LinkError:
            return                      # the follower may still be finishing the last mission
        f.mission_id, f.pending = mission, None

    def _sample_memory(self) -> None:
        for name, proc in self.stack.procs.items():
            self.memory.setdefault(name, []).append((self.sim_t_s, rss_mb(proc.pid)))

    def fly(self, timeout_s: float) -> None:
        deadline, next_sample = time.monotonic() + timeout_s, 0.0
        while time.monotonic() < deadline:
            while not self.events.empty():
                self._handle(*self.events.get())
            for f in self.fleets:
                if f.mission_id is None and (not f.completed or self.sim_t_s < self.sim_seconds):
                    self._launch(f)
            if all(f.mission_id is None and f.completed for f in self.fleets) and self.sim_t_s >= self.sim_seconds:
                return
            if self.stack.failed():
                raise LinkError(f"ended early: {self.stack.failed()} (see {self.out / 'logs'})")
            if time.monotonic() > next_sample:
                self._sample_memory()
                next_sample = time.monotonic() + 5.0
            time.sleep(0.2)
        raise LinkError(f"not finished after {timeout_s:.0f} s of wall time")

    def stop(self) -> None:
        self.bus.close()
        self.stack.stop()

    def step_times_ms(self) -> list[tuple[float, float, float]]:
        """(median, p99, max) of every agent's control step (its timing_uav<N>.json)."""
        return [(t["median"], t["p99"], t["max"]) for f in self.fleets
                for t in agent_timing(self.out / f.name, f.plan)["control_step_ms"].values()]

    def judge_captures(self) -> tuple[int, int, int, float]:
        """(captures, within tolerance, recorded more than once, worst formation error m)
        from captures.csv: the k-th capture of each leader paired with its follower's."""
        rows = list(csv.DictReader((self.out / "captures.csv").open()))
        total = ok = 0
        worst = 0.0
        for f in self.fleets:
            lead = [r for r in rows if int(r["uav"]) == f.leader]
            fol = [r for r in rows if int(r["uav"]) == f.follower]
            for a, b in zip(lead, fol):
                cid = int(a["constellation"])
                rel = np.array([float(b["north_m"]) - float(a["north_m"]), float(b["east_m"]) - float(a["east_m"])])
                err = float(np.linalg.norm(rel - f.plan.offset(cid))) if cid == int(b["constellation"]) else np.inf
                total, ok, worst = total + 1, ok + (err <= FORMATION_TOL_M), max(worst, err)
            total += abs(len(lead) - len(fol))
        twice = sum(n > 1 for f in self.fleets for n in f.capture_events.values())
        return total, ok, twice, worst

    def memory_growth_mb(self) -> dict[str, tuple[float, float]]:
        """Per process: RSS after the first fifth of the run and at its end."""
        out = {}
        for name, samples in self.memory.items():
            vals = [m for _, m in samples if np.isfinite(m)]
            if len(vals) >= 5:
                out[name] = (vals[len(vals) // 5], vals[-1])
        return out


def measure(pairs: int, sim_seconds: float, agent_options: list[str], scene: Path, timing: list[str]) -> dict:
    run = LoadRun(pairs, sim_seconds, agent_options, scene, timing)
    wall0 = time.monotonic()
    run.start()
    try:
        run.fly(timeout_s=max(900.0, 6 * sim_seconds))
    finally:
        run.stop()
    wall = time.monotonic() - wall0
    steps = run.step_times_ms()
    total, ok, twice, worst = run.judge_captures()
    return {"pairs": pairs, "out": run.out, "sim_s": run.sim_t_s, "wall_s": wall,
            "missions": sum(len(f.completed) for f in run.fleets),
            "expected_captures": sum(len(f.completed) * len(f.plan.order) for f in run.fleets),
            "captures": total, "captures_ok": ok, "twice": twice, "worst_m": worst,
            "step_median_ms": max(s[0] for s in steps), "step_p99_ms": max(s[1] for s in steps),
            "step_max_ms": max(s[2] for s in steps),
            "agents_reporting": len(steps), "memory": run.memory_growth_mb(), "dropped": run.dropped}


def report(r: dict) -> None:
    print(f"{r['pairs']} pair(s): {r['sim_s']:.0f} s simulated in {r['wall_s']:.0f} s of wall time "
          f"({r['sim_s'] / r['wall_s']:.2f}x real time); {r['missions']} missions completed")
    print(f"  captures {r['captures']} (expected {r['expected_captures']}), {r['captures_ok']} within "
          f"{FORMATION_TOL_M} m from truth, worst {r['worst_m']:.3f} m, recorded twice {r['twice']}")
    print(f"  control step, worst agent of {r['agents_reporting']}: median {r['step_median_ms']:.2f} ms, "
          f"p99 {r['step_p99_ms']:.2f} ms, max {r['step_max_ms']:.2f} ms; messages dropped {r['dropped']}")
    for name, (early, late) in sorted(r["memory"].items()):
        print(f"  {name:8s} RSS {early:7.1f} MB after the first fifth, {late:7.1f} MB at the end "
              f"({late - early:+.1f} MB)")
    print(f"  run folder: {r['out']}")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pairs", type=int, default=4)
    p.add_argument("--sim-seconds", type=float, default=600.0)
    p.add_argument("--relloc", choices=("on", "off"), default="on")
    p.add_argument("--vision", choices=("process", "thread"), default="process",
                   help="the agents' image work in its own process (default) or on their threads")
    p.add_argument("--scene", default=str(ROOT / "scenes" / "paper.yaml"))
    p.add_argument("--lockstep", action="store_true", help="as fast as it goes instead of real time")
    p.add_argument("--cpu-latency-us", type=int, metavar="US", help="mc-agent --cpu-latency-us")
    p.add_argument("--rt-priority", type=int, metavar="P",
                   help="mc-agent --rt-priority P (default: the agents' own, 20 at real time); with P > 0 the "
                        "one pair is also measured in the ordinary class (0), first")
    p.add_argument("--streams", choices=("phased", "aligned", "both"), default="phased",
                   help="each team's telemetry on its own phase (the simulator's default), all aligned "
                        "(mc-sim --aligned-streams), or both one after the other")
    args = p.parse_args()
    timing = ["--lockstep"] if args.lockstep else ["--speed", "1"]
    agent_options = ["--relloc", args.relloc, "--vision", args.vision]
    if args.cpu_latency_us is not None:
        agent_options += ["--cpu-latency-us", str(args.cpu_latency_us)]
    if args.rt_priority:
        print("1 pair, the control loops in the ordinary class:")
        ordinary = measure(1, 0.0, agent_options + ["--rt-priority", "0"], Path(args.scene), timing)
        report(ordinary)
        print(f"1 pair, the control loops in the real-time class (priority {args.rt_priority}):")
    if args.rt_priority is not None:
        agent_options += ["--rt-priority", str(args.rt_priority)]
    base = measure(1, 0.0, agent_options, Path(args.scene), timing)
    report(base)
    if args.rt_priority:
        print(f"ratio real-time / ordinary class, 1 pair: control step p99 "
              f"{base['step_p99_ms'] / ordinary['step_p99_ms']:.2f}, "
              f"max {base['step_max_ms'] / ordinary['step_max_ms']:.2f}")
    for streams in (("phased", "aligned") if args.streams == "both" else (args.streams,)):
        how = "on its own phase" if streams == "phased" else "aligned"
        print(f"{args.pairs} pairs, each team's streams {how}:")
        sim = timing + (["--aligned-streams"] if streams == "aligned" else [])
        load = measure(args.pairs, args.sim_seconds, agent_options, Path(args.scene), sim)
        report(load)
        print(f"ratio {args.pairs} pairs / 1 pair: control step p99 {load['step_p99_ms'] / base['step_p99_ms']:.2f}, "
              f"median {load['step_median_ms'] / base['step_median_ms']:.2f}")


if __name__ == "__main__":
    main()
