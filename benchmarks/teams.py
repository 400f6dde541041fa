"""k views and teams: (a) the k-view constellation per segment (k = 2, 3, 4) over 500
random segments; (b) the makespan of T = 1, 2 and 4 teams on the shipped city scenes
as planned (OR-Tools within the planner's budget), against one team, against the
routing solver given 30 s (the better of it from the same first split and from its own), against our own cluster-first
search alone (k-means on the constellations, then each cluster's tour by the
single-team heuristic) and against OR-Tools alone (its own first solution), each in
the planner's 1 s; (c) with --missions, a two-team lockstep mission's wall time and every agent's
control step with 4 and 6 vehicles (mc-demo runs, timings from summary.json).

Run: .venv/bin/python benchmarks/teams.py [--missions]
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
import yaml

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ground_station.planning import team_routes, team_timeline, tour  # noqa: E402
from ground_station.planning.constellation import Limits, plan_constellations, solve_views  # noqa: E402
from ground_station.planning.surfaces import partition, visible_segments  # noqa: E402
from ground_station.planning.planner import make_plan  # noqa: E402
from protocol.plan import TransitionLimits  # noqa: E402
from protocol.scene import parse_scene  # noqa: E402

SCENE = {"name": "bench", "flight_altitude_m": 50,
         "camera": {"focal_length_mm": 4.7, "aperture_deg": 60, "resolution_px": 1024},
         "min_resolution_px_per_m": 25, "start": [[0, 0], [0, 10]],
         "cuboids": [{"center": [1000, 1000], "size": [10, 10], "height_m": 10}]}


def constellations(n: int = 500) -> None:
    print(f"(a) constellation per segment, {n} random segments up to l_max")
    lengths = None
    base = None
    for k in (2, 3, 4):
        scene = parse_scene({**SCENE, "views": k, "start": [[0, 10 * i] for i in range(k)]})
        lim = Limits.of(scene)
        lengths = np.random.default_rng(0).uniform(0.5, lim.l_max_m, n) if lengths is None else lengths
        times = []
        for L in lengths:
            t0 = time.perf_counter()
            solve_views(scene, float(L), k, lim)
            times.append(time.perf_counter() - t0)
        med = float(np.median(times)) * 1e3
        base = base or med
        print(f"    k = {k}: median {med:.3f} ms, p99 {np.percentile(times, 99) * 1e3:.3f} ms "
              f"({med / base:.2f}x k = 2){'   target median <= 5 ms' if k == 3 else ''}")


def _scene_with_teams(path: str, teams: int) -> dict:
    doc = yaml.safe_load(open(ROOT / path))
    x0, y0 = doc["start"][0]
    doc["start"] = [[x0, y0 + 25.0 * t + 10.0 * j] for t in range(teams) for j in range(2)]
    return doc


def _costs(plan_scene, teams: int):
    """The planner's own leg times for each team's start, and the steps."""
    scene = parse_scene(plan_scene)
    consts = plan_constellations(scene, partition(visible_segments(scene), Limits.of(scene).l_max_m))
    poses = np.array([[p.ne for p in c.poses] for c in consts])
    yaws = np.radians([[p.yaw_deg for p in c.poses] for c in consts])
    lim = TransitionLimits()
    starts = [np.asarray(scene.start[2 * t:2 * t + 2], float) for t in range(teams)]
    return consts, starts, [tour.leg_times(s, poses, np.zeros(2), yaws, lim.speed_m_s, lim.accel_m_s2,
                                           lim.yaw_rate_rad_s) for s in starts]


def cluster_first(costs, consts, starts, budget_s: float) -> float:
    """Our own search alone (team_routes.cluster_first): the makespan with captures."""
    orders = team_routes.cluster_first(costs, np.array([c.poses[0].ne for c in consts]),
                                       np.array([s[0] for s in starts]), budget_s)
    return max(team_routes.team_cost_s(c, o, team_timeline.CAPTURE_S) for c, o in zip(costs, orders))


def or_tools_alone(costs, budget_s: float) -> float:
    """OR-Tools without our own search (its two first solutions, each half the time)."""
    return team_routes.route_teams(costs, team_timeline.CAPTURE_S, budget_s).makespan_s


def makespans() -> None:
    print("(b) makespan (legs and captures, s) planned within the budget, with the waits that keep the teams apart;")
    print("    the routing alone (no waits) against OR-Tools at 30 s and against each search alone in the same 1 s")
    print(f"    {'scene':<11s} {'teams':>5s} {'planned':>9s} {'vs 1 team':>9s} {'time s':>7s} {'routing':>8s} "
          f"{'30 s best':>10s} {'gap':>6s} {'cluster-first':>14s} {'OR-Tools alone':>16s}")
    for path in ("scenes/city_block.yaml", "scenes/large_city.yaml"):
        one = None
        for teams in (1, 2, 4):
            doc = _scene_with_teams(path, teams)
            t0 = time.perf_counter()
            plan = make_plan(parse_scene(doc), time_budget_s=1.0)
            plan_s = time.perf_counter() - t0
            span = plan.makespan_s if plan.makespan_s is not None else \
                plan.planner.objective_value + team_timeline.CAPTURE_S * len(plan.constellations)
            one = one or span
            if teams == 1:
                print(f"    {Path(path).stem:<11s} {teams:5d} {span:9.1f} {1.0:9.2f} {plan_s:7.2f}")
                continue
            consts, starts, costs = _costs(doc, teams)
            routing = max(team_routes.team_cost_s(c, t.order, team_timeline.CAPTURE_S) for c, t in zip(costs, plan.teams))
            pts, st = np.array([c.poses[0].ne for c in consts]), np.array([s[0] for s in starts])
            best = min(team_routes.route_teams(costs, team_timeline.CAPTURE_S, 30.0, pts, st).makespan_s,
                       or_tools_alone(costs, 30.0))
            own, alone = cluster_first(costs, consts, starts, 1.0), or_tools_alone(costs, 1.0)
            print(f"    {Path(path).stem:<11s} {teams:5d} {span:9.1f} {span / one:9.2f} {plan_s:7.2f} {routing:8.1f} "
                  f"{best:10.1f} {(routing / best - 1) * 100:5.1f}% {own:9.1f} ({own / routing:.2f}x) "
                  f"{alone:9.1f} ({alone / routing:.2f}x)")
    print("    targets: 2 teams on city_block <= 0.55 of one team; within 2 % of the 30 s best; planning <= 2 s")


def missions() -> None:
    print("(c) lockstep missions: wall time and every agent's control step (summary.json)")
    three = yaml.safe_load(open(ROOT / "scenes/two_teams.yaml"))
    three["name"] = "three-teams"
    three["start"] += [[0.0, 60.0], [0.0, 70.0]]
    three["cuboids"].append({"center": [95.0, 25.0], "size": [16.0, 12.0], "yaw_deg": 0.0, "height_m": 20.0})
    with tempfile.TemporaryDirectory() as tmp:
        scene3 = Path(tmp) / "three_teams.yaml"
        scene3.write_text(yaml.safe_dump(three))
        for name, scene in (("2 teams, 4 UAVs", ROOT / "scenes/two_teams.yaml"), ("3 teams, 6 UAVs", scene3)):
            out = Path(tmp) / name.split(",")[0].replace(" ", "_")
            t0 = time.monotonic()
            r = subprocess.run([str(ROOT / ".venv/bin/mc-demo"), "--scene", str(scene), "--out", str(out),
                                "--lockstep", "--fleet", f"bench{int(t0) % 10000}"], capture_output=True, text=True)
            wall = time.monotonic() - t0
            if r.returncode != 0:
                print(f"    {name}: failed\n{r.stdout[-2000:]}{r.stderr[-2000:]}")
                continue
            s = json.loads((out / "summary.json").read_text())
            print(f"    {name}: {s['captures_within_tolerance']}/{s['constellations']} within tolerance, flight "
                  f"{s['flight_time_s']:.0f} s in {wall:.0f} s of wall time ({s['real_time_factor']}x real time; "
                  "target >= 3x for two teams)")
            for uav, t in sorted(s.get("control_step_ms", {}).items(), key=lambda kv: int(kv[0])):
                m = s["mpc_solve_ms"][uav]
                print(f"      UAV {uav}: control step median {t['median']:.2f} ms, p99 {t['p99']:.2f} ms, max "
                      f"{t['max']:.1f} ms; MPC solve median {m['median']:.2f} ms, p99 {m['p99']:.2f} ms")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--missions", action="store_true", help="also fly the lockstep missions (c)")
    args = p.parse_args()
    constellations()
    makespans()
    if args.missions:
        missions()


if __name__ == "__main__":
    main()
