"""A day of faults: two teams fly the generated city (scenes/large_city.yaml, or its
first --buildings buildings) on 10-minute batteries in 6 m/s of wind with gusts,
lockstep, while every --every seconds of simulated time one fault, drawn with the seed,
strikes: an agent or its vision process SIGKILLed (the agent restarted), an agent
frozen for 4 s, the router killed and restarted, a 10 s link cut (the router stopped),
the ground station restarted (its bus and record closed and opened again).

Judged from the simulator's truth and the record: every constellation captured exactly
once by each UAV of its team and within tolerance, no pack below the reserve, the
record's integrity check, no process left running. Prints the faults injected and
survived and the wall time. A failure replays with the same --seed.

Run: .venv/bin/python benchmarks/soak.py [--buildings N] [--seed S] [--every S] [--out DIR]
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import sys
import time
from collections import Counter
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ground_station.operations.battery_crew import BatteryCrew  # noqa: E402
from ground_station.operations.commands import GroundStation, new_mission_id, plan_agents  # noqa: E402
from ground_station.operations.demo import signed_settings  # noqa: E402
from ground_station.operations.launcher import Stack  # noqa: E402
from ground_station.operations.record import MissionRecord  # noqa: E402
from ground_station.planning.planner import make_plan  # noqa: E402
from ground_station.reports.run_report import summarize  # noqa: E402
from protocol.bus import Bus, ZenohOptions, zenoh_config  # noqa: E402
from protocol.errors import LinkError  # noqa: E402
from protocol.keys import Keys  # noqa: E402
from protocol.scene import load_scene  # noqa: E402

FAULTS = ("agent_kill", "vision_kill", "agent_freeze", "router_restart", "link_cut", "ground_station_restart")
STARTS = [[0.0, -20.0], [0.0, -10.0], [0.0, 30.0], [0.0, 40.0]]     # two teams of two, 50 m apart


def soak_scene(buildings: int, out: Path) -> Path:
    doc = yaml.safe_load((ROOT / "scenes" / "large_city.yaml").read_text())
    doc["cuboids"] = doc["cuboids"][:buildings]
    doc["name"] = f"soak-{buildings}"
    doc["start"] = STARTS
    doc["battery"] = {"endurance_s": 600, "reserve": 0.2, "swap_s": 30}
    doc["wind"] = {"speed_m_s": 6.0, "from_deg": 250.0, "gust_m_s": 1.5}
    path = out / "soak_scene.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


class Station:
    """The ground station: its bus, the record, the battery crew; closed and opened
    again by the ground-station fault."""

    def __init__(self, endpoint: str, fleet: str, plan, mission: str, record_path: Path) -> None:
        self.endpoint, self.fleet, self.plan, self.mission, self.record_path = endpoint, fleet, plan, mission, \
            record_path
        self.complete, self.home, self.now_s = {}, {}, 0.0
        self.idle: set[int] = set()          # agents of the plan without it (restarted on the ground)
        self.had_plan: set[int] = set()      # agents heard with the plan: idle again means restarted
        self.open()

    def open(self) -> None:
        self.bus = Bus(zenoh_config(ZenohOptions(connect=(self.endpoint,))))
        self.gs = GroundStation(self.bus, Keys(self.fleet))
        self.record = MissionRecord(self.record_path)
        self.crew = BatteryCrew(self.gs, self.plan, self.mission, say=lambda *a, **k: None)
        if self.record.mission(self.mission) is None:
            self.record.new_mission(self.mission, self.plan.scene, len(self.plan.constellations), self.plan.to_json())
        self.crew.restore(self.record.held(self.mission))
        self.gs.follow(self._event, self._status)
        self.gs.catch_up(self._event)

    def close(self) -> None:
        self.bus.close()
        self.record.close()

    def _event(self, e) -> None:
        if e.mission_id != self.mission:
            return
        self.record.add_event(e)
        self.crew.on_event(e)
        if e.kind == "mission_complete":
            self.complete[e.uav_id] = e.t_s
        if e.kind == "sortie_complete":
            self.home[e.uav_id] = e.t_s

    def _status(self, s) -> None:
        self.now_s = max(self.now_s, s.t_s)
        if s.phase == "idle" and s.uav_id in self.had_plan:
            self.idle.add(s.uav_id)
        elif s.phase != "idle" and s.uav_id in self.plan.uavs:
            self.had_plan.add(s.uav_id)
        self.record.add_status(s)
        self.crew.on_status(s)

    def finished(self) -> bool:
        leads = [t.uavs[0] for t in self.plan.teams]
        return all(u in self.complete for u in leads) and all(
            self.home.get(u, -1.0) >= self.complete[t.uavs[0]] for t in self.plan.teams for u in t.uavs)


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    found.append(int(entry.name))
            except (OSError, IndexError, ValueError):
                pass
    return found


def _in_group(pgid: int) -> list[int]:
    alive = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
                if int(fields[2]) == pgid and fields[0] != "Z":
                    alive.append(int(entry.name))
            except (OSError, IndexError, ValueError):
                pass
    return alive


class Injector:
    def __init__(self, stack: Stack, station: Station, plan, rng: random.Random) -> None:
        self.stack, self.station, self.plan, self.rng = stack, station, plan, rng
        self.done: list[tuple[float, str, str]] = []

    def strike(self) -> None:
        fault = self.rng.choice(FAULTS)
        uav = self.rng.choice(self.plan.uavs)
        what = getattr(self, "_" + fault)(uav)
        self.done.append((self.station.now_s, fault, what))
        print(f"  t={self.station.now_s:7.1f} s  {fault}: {what}", flush=True)

    def _agent_kill(self, uav: int) -> str:
        self.stack.kill(f"agent{uav}")
        self.stack.procs[f"agent{uav}"].wait(5)
        time.sleep(3.0)
        team, member = self.plan.team_of(uav)
        peers = team.uavs[1:] if member == 0 else (team.uavs[0],)
        self.stack.start_agent(uav, "leader" if member == 0 else "follower",
                               ["--peer", ",".join(map(str, peers)), "--per-uav-files"])
        return f"agent {uav} SIGKILLed and restarted 3 s later"

    def _vision_kill(self, uav: int) -> str:
        vision = _children(self.stack.procs[f"agent{uav}"].pid)
        for pid in vision:
            os.kill(pid, signal.SIGKILL)
        return f"agent {uav}'s vision process {vision} SIGKILLed (its agent starts it again)"

    def _agent_freeze(self, uav: int) -> str:
        self.stack.kill(f"agent{uav}", signal.SIGSTOP)
        time.sleep(4.0)
        self.stack.kill(f"agent{uav}", signal.SIGCONT)
        return f"agent {uav} frozen 4 s"

    def _router_restart(self, _uav: int) -> str:
        self.stack.kill("router")
        self.stack.procs["router"].wait(5)
        time.sleep(2.0)
        self.stack.start_router()
        return "router SIGKILLed and restarted 2 s later"

    def _link_cut(self, _uav: int) -> str:
        self.stack.kill("router", signal.SIGSTOP)
        time.sleep(10.0)
        self.stack.kill("router", signal.SIGCONT)
        return "every zenoh link cut for 10 s (the router stopped)"

    def _ground_station_restart(self, _uav: int) -> str:
        self.station.close()
        time.sleep(3.0)
        self.station.open()
        return "ground station closed and opened again 3 s later (record, bus, crew)"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--buildings", type=int, default=64, help="the first N buildings of large_city (default all)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--every", type=float, default=120.0, metavar="S", help="a fault every S simulated seconds")
    ap.add_argument("--out", default="runs/soak")
    ap.add_argument("--timeout", type=float, default=6 * 3600.0, metavar="S", help="wall-time limit")
    args = ap.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))         # the stack is stopped on the way out
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("truth.csv", "captures.csv", "battery.csv", "record.sqlite", "summary.json"):
        (out / stale).unlink(missing_ok=True)
    scene_path = soak_scene(args.buildings, out)
    plan = make_plan(load_scene(scene_path))
    (out / "plan.json").write_text(plan.to_json())
    sorties = sum(len(t.sorties) for t in plan.teams)
    print(f"soak: {len(plan.constellations)} constellations, {len(plan.teams)} teams, {sorties} sorties planned, "
          f"makespan {plan.makespan_s / 60:.0f} min; a fault every {args.every:.0f} s (seed {args.seed})", flush=True)
    rng = random.Random(args.seed)
    fleet = f"soak{os.getpid()}"
    stack = Stack(out, fleet=fleet, vehicles=len(plan.uavs), config_file=str(signed_settings(out)))
    wall0 = time.monotonic()
    station, injector, integrity = None, None, "not opened"
    try:
        stack.start_router()
        stack.start_sim(str(scene_path), ["--lockstep", "--seed", str(args.seed), "--no-capture-images"])
        stack.start_agents(plan)
        mission = new_mission_id(plan)
        station = Station(stack.endpoint, fleet, plan, mission, out / "record.sqlite")
        _upload(station, plan, mission)
        station.gs.command("start", mission, plan_agents(plan))
        injector = Injector(stack, station, plan, rng)
        next_fault = args.every
        while not station.finished():
            if time.monotonic() - wall0 > args.timeout:
                raise LinkError(f"the soak did not finish within {args.timeout:.0f} s of wall time")
            if station.now_s >= next_fault:
                injector.strike()
                next_fault += args.every
            _keep_up(stack, station)
            time.sleep(0.2)
        time.sleep(1.0)
    finally:
        codes = stack.stop()
        if station is not None:
            integrity = station.record.integrity()
            station.close()
    wall = time.monotonic() - wall0
    return _judge(out, plan, injector.done if injector else [], integrity, stack, codes, wall)


def _upload(station: Station, plan, mission: str) -> None:
    deadline = time.monotonic() + 120.0
    while True:
        try:
            station.gs.upload(plan, mission, timeout_s=30.0)
            return
        except LinkError:
            if time.monotonic() > deadline:
                raise
            time.sleep(1.0)


def _keep_up(stack: Stack, station: Station) -> None:
    """As an operator would: the plan uploaded again (with what the record holds) to an
    agent that restarted without it; the crew's swaps and starts. Each may meet a
    fault: tried again next time."""
    try:
        if station.idle and not station.finished():
            station.idle.clear()
            station.gs.upload(station.plan, station.mission, timeout_s=10.0,
                              captured=station.record.held(station.mission))
            print(f"  t={station.now_s:7.1f} s  the plan uploaded again to a restarted agent", flush=True)
        station.crew.work()
    except LinkError as exc:
        print(f"  crew: {exc} (tried again)", flush=True)
    gone = [n for n in stack.failed() if n != "router"]
    if gone:
        raise LinkError(f"process(es) ended: {', '.join(gone)}")


def _judge(out: Path, plan, faults, integrity: str, stack: Stack, codes: dict, wall_s: float) -> int:
    summary, verdicts = summarize(out, gnss_error=True)
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    import csv
    with open(out / "captures.csv") as f:
        caps = list(csv.DictReader(f))
    counts = Counter((int(c["uav"]), int(c["constellation"])) for c in caps)
    twice = sorted(k for k, n in counts.items() if n > 1)
    missing = [(u, c) for t in plan.teams for u in t.uavs for c in t.order if counts[(u, c)] == 0]
    left = {n: _in_group(p.pid) for n, p in stack.procs.items() if _in_group(p.pid)}
    lowest = min(v for v in summary["battery_min_pct"].values() if v is not None)
    ok = (not twice and not missing and summary["captures_within_tolerance"] == summary["constellations"]
          and summary["battery_above_reserve"] and summary.get("mates_apart", True) and integrity == "ok" and not left)
    kinds = Counter(f for _, f, _ in faults)
    print(f"\nsoak {'PASSED' if ok else 'FAILED'}: {len(faults)} faults injected and survived "
          f"({', '.join(f'{k} {n}' for k, n in sorted(kinds.items()))})")
    print(f"  captures within tolerance {summary['captures_within_tolerance']}/{summary['constellations']}; "
          f"captured twice {twice or 'none'}; missing {missing[:6] or 'none'}")
    print(f"  lowest pack {lowest:.1f} % (reserve {summary['battery_reserve_pct']:.0f} %); "
          f"{len(summary['flights'])} flights; record integrity {integrity}; processes left {left or 'none'}")
    print(f"  closest two UAVs of a team {summary.get('min_mate_distance_m', math.nan):.2f} m, of two teams "
          f"{summary.get('min_team_distance_m', math.nan):.2f} m (by truth)")
    print(f"  mission time {summary['mission_time_s'] / 60:.1f} min simulated, wall {wall_s / 60:.1f} min, "
          f"exit codes {codes}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
