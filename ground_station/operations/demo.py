"""``mc-demo``: fly one whole mission locally and leave its run folder.

Starts mc-router, mc-sim and one mc-agent per UAV of the scene (a team of k per k
views, as many teams as the starts make), plans the scene and uploads the plan through
the ground station's own code, starts the mission, records it, stops every process,
judges the run from the simulator's ground truth and draws the paper's figures.
"""
from __future__ import annotations

import argparse
import json
import logging
import shutil
import signal
import sys
import threading
import time
from pathlib import Path

import yaml

from protocol.bus import Bus, ZenohOptions, zenoh_config
from protocol.config import load_settings
from protocol.errors import ConfigError, LinkError, MulticoverError
from protocol.plan import load_plan
from protocol.keys import Keys
from protocol.mavlink_signing import write_signing_key
from protocol.messages import EventKind, MissionEvent
from protocol.shell import rt_priority

from .battery_crew import BatteryCrew
from .cli import add_capture_option, add_depth_model_option, scene_of
from ..reports.figures import plot_plan, plot_run
from .launcher import Stack
from .commands import GroundStation, new_mission_id, plan_agents
from ..planning.planner import make_plan
from .record import MissionRecord
from ..reports.run_report import MIN_BUILDING_DISTANCE_M, summarize

log = logging.getLogger("mc-demo")
DEFAULT_SCENE = Path(__file__).resolve().parents[2] / "scenes" / "paper.yaml"


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mc-demo", description=__doc__.splitlines()[0])
    p.add_argument("--scene", default=str(DEFAULT_SCENE), help="scene YAML (default: the paper-like scene)")
    p.add_argument("--plan", metavar="PLAN.json", help="fly this plan of the scene (mc-gs plan, perhaps edited) "
                                                       "instead of planning it")
    p.add_argument("--out", default="runs/demo", help="run folder (default runs/demo)")
    t = p.add_mutually_exclusive_group()
    t.add_argument("--speed", type=float, help="run the simulator X times faster than real time")
    t.add_argument("--lockstep", action="store_true", help="lockstep simulation: reproducible, as fast as it goes")
    p.add_argument("--transitions", choices=("smooth", "paper"), default="smooth",
                   help="smooth (default): each leg one planned motion of the formation; paper: the paper's "
                        "straight lines and formation jumps, the baseline")
    add_depth_model_option(p)
    add_capture_option(p)
    p.add_argument("--gnss-error", choices=("on", "off", "rtk"), default="on",
                   help="simulate GNSS noise and a drifting bias of about 1 m per UAV (default on), none (off), "
                        "or a survey receiver with RTK corrections: about 2 cm horizontal, 3 cm vertical (rtk)")
    p.add_argument("--relloc", choices=("on", "off"), default="on",
                   help="the follower's relative localization: downward cameras + UWB (default on; off: the "
                        "follower flies on its own GNSS and the formation is off by the bias difference)")
    p.add_argument("--cpu-latency-us", type=int, metavar="US",
                   help="the agents keep the CPUs' wake-up latency under US microseconds while they run "
                        "(mc-agent --cpu-latency-us)")
    p.add_argument("--rt-priority", type=rt_priority, metavar="P",
                   help="the agents' control loops in Linux's real-time class at priority P, 0: the ordinary class "
                        "(mc-agent --rt-priority; default: 20 at real time, the ordinary class in lockstep)")
    p.add_argument("--capture-images", choices=("on", "off"), default="on",
                   help="render the capture camera's images and assess them (mc-gs assess; default on)")
    p.add_argument("--timeout", type=float, default=600.0, metavar="S", help="give up after S seconds of wall time")
    p.add_argument("--boot-stagger", type=float, metavar="S",
                   help="the simulated vehicles boot S apart (mc-sim --boot-stagger; default 3 s)")
    p.add_argument("--pad-heights", metavar="M,M,...",
                   help="each vehicle's take-off pad above the ground (mc-sim --pad-heights)")
    p.add_argument("--config", metavar="FILE", help="a settings file for every process (docs/configuration.md); "
                   "the run adds its own MAVLink signing key")
    p.add_argument("--ui", action="store_true", help="serve the live view beside the mission (mc-gs serve) and "
                                                     "print its address")
    p.add_argument("--http", default="127.0.0.1:8470", metavar="HOST:PORT", help="the live view's address (--ui)")
    p.add_argument("--fleet", default="demo")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--log-level", default="WARNING")
    return p


def signed_settings(out: Path, base: str | None = None) -> Path:
    """A settings file for every process of the run: ``base``'s (checked first), with
    MAVLink 2 signing by a fresh key between each agent and its autopilot."""
    data = {}
    if base:
        load_settings(base)
        data = yaml.safe_load(Path(base).read_text()) or {}
    key = out / "mavlink.key"
    write_signing_key(key)
    data.setdefault("mavlink", {})["signing_key_file"] = str(key.resolve())
    config = out / "settings.yaml"
    config.write_text(yaml.safe_dump(data))
    return config


def run_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for pattern in ("truth.csv", "captures.csv", "relloc*.csv", "localization*.csv", "formation*.csv",
                    "navigation*.csv", "summary.json", "camera.csv", "team_distance.png", "timing_uav*.json",
                    "battery.*", "quality.*", "captures", "colmap"):
        for stale in out.glob(pattern):
            shutil.rmtree(stale) if stale.is_dir() else stale.unlink()
    settings = load_settings(args.config)
    where = None
    if args.ui:
        from .live_view import listening
        where = listening(args.http, settings)
    scene = scene_of(args)
    plan = load_plan(args.plan) if args.plan else make_plan(scene, transitions=args.transitions)
    if len(plan.uavs) != len(scene.start):
        raise ConfigError(f"--plan {args.plan}: {len(plan.uavs)} UAVs for the scene's {len(scene.start)} starts")
    (out / "plan.json").write_text(plan.to_json())
    plot_plan(plan, out / "plan.png")
    print(f"planned {len(plan.constellations)} constellations of {plan.views} views of '{scene.name}', "
          + (f"leader path {plan.leader_path_m:.0f} m" if len(plan.teams) == 1 else
             f"{len(plan.teams)} teams, makespan {plan.makespan_s:.0f} s") + f" ({plan.planner.tour})", flush=True)

    stack = Stack(out, fleet=args.fleet, vehicles=len(plan.uavs), config_file=str(signed_settings(out, args.config)))
    sim_args = ["--lockstep"] if args.lockstep or args.speed is None else ["--speed", str(args.speed)]
    sim_args += ["--seed", str(args.seed)] + ["--gnss-error", args.gnss_error]
    sim_args += [] if args.capture_images == "on" else ["--no-capture-images"]
    sim_args += (["--boot-stagger", str(args.boot_stagger)] if args.boot_stagger is not None else []) + (
        ["--pad-heights", args.pad_heights] if args.pad_heights else [])
    done = threading.Event()
    record = MissionRecord(out / "record.sqlite")
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    bus = live = None
    wall0 = time.monotonic()
    try:
        stack.start_router()
        stack.start_sim(str(args.scene), sim_args)
        stack.start_agents(plan, ["--relloc", args.relloc, *_real_time_options(args)])
        bus = Bus(zenoh_config(ZenohOptions(connect=(stack.endpoint,))))
        gs = GroundStation(bus, Keys(args.fleet))
        mission_id = new_mission_id(plan)
        captured: list[MissionEvent] = []
        leaders, complete, home, aborted = {t.uavs[0] for t in plan.teams}, {}, {}, set()
        crew = BatteryCrew(gs, plan, mission_id) if plan.battery is not None else None

        def on_event(e: MissionEvent) -> None:
            if e.mission_id not in (mission_id, ""):
                return
            record.add_event(e)
            if crew is not None:
                crew.on_event(e)
            if e.kind in ("sortie_complete", "battery_low") and e.uav_id in leaders:
                print(f"  t={e.t_s:7.2f} s  UAV {e.uav_id}: {e.detail}", flush=True)
            if e.kind == "capture" and e.uav_id in leaders:
                captured.append(e)
                team = f"team {plan.teams[plan.team_index_of(e.constellation)].id}  " if len(plan.teams) > 1 else ""
                print(f"  t={e.t_s:7.2f} s  {team}captured constellation {e.constellation:3d}  "
                      f"({len(captured)}/{len(plan.constellations)})", flush=True)
            if e.kind == "mission_complete":
                complete[e.uav_id] = e.t_s
            if e.kind == "aborted" and e.uav_id in leaders:
                aborted.add(e.uav_id)
                if aborted == leaders:
                    print(f"  t={e.t_s:7.2f} s  mission aborted: the UAVs land", flush=True)
                    done.set()
            if e.kind == "sortie_complete":
                home[e.uav_id] = e.t_s
            if _finished(plan, complete, home):
                done.set()

        def on_status(s) -> None:
            record.add_status(s)
            if crew is not None:
                crew.on_status(s)
        gs.follow(on_event, on_status)
        record.new_mission(mission_id, plan.scene, len(plan.constellations), plan.to_json())
        if where is not None:
            live = _live_view(gs, record, where, settings)
        _upload(gs, plan, mission_id, stack, stop)
        gs.command("start", mission_id, plan_agents(plan))
        print(f"mission {mission_id} started", flush=True)
        while not done.is_set() and not stop.is_set():
            if stack.failed():
                raise LinkError(f"process(es) ended early: {', '.join(stack.failed())} "
                                f"(see {out / 'logs'})")
            if time.monotonic() - wall0 > args.timeout:
                raise LinkError(f"mission not complete after {args.timeout:.0f} s")
            if crew is not None:
                crew.work()
                if crew.given_up and crew.done():
                    _record_given_up(record, plan, mission_id, crew)
                    break
            done.wait(0.2)
        if stop.is_set():
            print("interrupted: stopping every process", file=sys.stderr)
            return 130
        time.sleep(0.5)
    except MulticoverError as exc:
        print(f"mc-demo: {exc}", file=sys.stderr)
        return 1
    finally:
        if live is not None:
            live.stop()
        if bus is not None:
            bus.close()
        codes = stack.stop()
        record.close()
        bad = {n: c for n, c in codes.items() if c not in (0, -15)}
        if bad:
            print(f"processes that did not stop cleanly: {bad}", file=sys.stderr)
    wall = time.monotonic() - wall0
    return report(out, plan, wall, args)


def _record_given_up(record: MissionRecord, plan, mission_id: str, crew: BatteryCrew) -> None:
    """The teams the crew gave up, as warnings in the mission's record."""
    for tid, why in crew.given_up.items():
        record.add_event(MissionEvent(mission_id=mission_id, kind=EventKind.WARNING, t_s=crew.now_s,
                                      uav_id=plan.teams[tid].uavs[0], step=-1, constellation=-1, detail=why))


def _live_view(gs: GroundStation, record: MissionRecord, where, settings):
    from .fleet_view import FleetView
    from .live_view import start_live_view
    server = start_live_view(gs, FleetView(record, records=False), where, settings.live_view.push_hz)
    print(f"live view: {server.url} (it closes with the demo)", flush=True)
    return server


def _real_time_options(args: argparse.Namespace) -> list[str]:
    """The agents' options for the CPUs' wake-up latency and the control loop's class."""
    out = [] if args.cpu_latency_us is None else ["--cpu-latency-us", str(args.cpu_latency_us)]
    return out + ([] if args.rt_priority is None else ["--rt-priority", str(args.rt_priority)])


def _finished(plan, complete: dict[int, float], home: dict[int, float]) -> bool:
    """Every team's leader has completed its part; with sorties, every UAV is home after it."""
    if not all(t.uavs[0] in complete for t in plan.teams):
        return False
    return plan.battery is None or all(home.get(u, -1.0) >= complete[t.uavs[0]] for t in plan.teams for u in t.uavs)


def _upload(gs: GroundStation, plan, mission_id: str, stack: Stack, stop: threading.Event) -> None:
    deadline = time.monotonic() + 60.0
    while True:
        try:
            gs.upload(plan, mission_id, timeout_s=2.0)
            return
        except LinkError:
            if time.monotonic() > deadline or stop.is_set() or stack.failed():
                raise
            time.sleep(0.5)


def report(out: Path, plan, wall_s: float, args) -> int:
    summary, verdicts = summarize(out, gnss_error=args.gnss_error != "off")
    summary["wall_time_s"] = round(wall_s, 2)
    summary["real_time_factor"] = round(summary["flight_time_s"] / wall_s, 2) if wall_s > 0 else None
    summary["transitions"] = args.transitions
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    plot_run(out, plan, verdicts)
    fe, ft = summary["formation_error_m"], summary["formation_error_holding_m"]
    ok = summary["captures_within_tolerance"] == summary["constellations"]
    print(f"\nmission {'COMPLETE' if ok else 'INCOMPLETE'}: {summary['captures_within_tolerance']}/"
          f"{summary['constellations']} constellations captured within tolerance (judged from ground truth)")
    print(f"  mission time {summary['mission_time_s']:.1f} s (paper: 115 s), wall {wall_s:.1f} s, "
          f"{summary['real_time_factor']}x real time")
    print(f"  formation error rms {fe['rms']} m, max {fe['max']} m; while holding rms {ft['rms']} m")
    print(f"  worst capture: formation {max(v.formation_error_m for v in verdicts):.3f} m, "
          f"sync {max(v.sync_s for v in verdicts):.2f} s")
    print(f"  downward-camera overlap min {summary['downward_overlap_min']}")
    steps = summary["control_step_ms"]
    if steps:
        worst = max(steps, key=lambda u: steps[u]["p99"])
        print(f"  control step p99 {steps[worst]['p99']:.1f} ms at worst (UAV {worst}), MPC solve p99 "
              f"{max(m['p99'] for m in summary['mpc_solve_ms'].values()):.1f} ms")
    for team, c in summary.get("captures_by_team", {}).items():
        print(f"  team {team}: {c['within_tolerance']}/{c['constellations']} within tolerance")
    for uav, fe_u in summary.get("formation_error_by_uav_m", {}).items():
        print(f"  follower {uav}: formation error rms {fe_u['rms']} m, max {fe_u['max']} m")
    if "min_mate_distance_m" in summary:
        planned = plan.min_leg_separation_m or 0.0
        print(f"  UAVs of a team never closer than {summary['min_mate_distance_m']:.1f} m (legs planned at "
              f"{planned:.1f} m and more){'' if summary['mates_apart'] else ': TOO CLOSE'}")
        ok = ok and summary["mates_apart"]
    if "min_team_distance_m" in summary:
        print(f"  teams never closer than {summary['min_team_distance_m']:.1f} m (planned separation "
              f"{plan.min_team_separation_m:g} m){'' if summary['teams_apart'] else ': TOO CLOSE'}")
        ok = ok and summary["teams_apart"]
    if plan.battery is not None:
        planned = {(t.id, i): ts for t in plan.teams for i, ts in enumerate(t.sortie_times_s)}
        energy = {(t.id, i): e for t in plan.teams for i, e in enumerate(t.sortie_energy_pct)}
        for f in summary.get("flights", []):
            key = (plan.teams[f["team"]].id, f["flight"] - 1)
            plan_s, plan_pct = planned.get(key), energy.get(key)
            print(f"  {'team %d ' % f['team'] if len(plan.teams) > 1 else ''}sortie {f['flight']}: {f['time_s']:.0f} s"
                  + (f" (planned {plan_s:.0f} s)" if plan_s else "") + f", {len(f['captures'])} captures, battery "
                  f"at landing {f['battery_at_landing_pct']} %"
                  + (f" (planned {100 - plan_pct:.0f} %)" if plan_pct is not None else ""))
        lowest = min((v for v in summary["battery_min_pct"].values() if v is not None), default=None)
        print(f"  lowest battery {lowest} % (reserve {summary['battery_reserve_pct']:g} %)"
              + ("" if summary["battery_above_reserve"] else ": BELOW THE RESERVE"))
        ok = ok and bool(summary["battery_above_reserve"])
    roof = summary["min_roof_clearance_m"]
    if roof is not None:
        print(f"  over the roofs by {roof:.1f} m at least" + ("" if roof > 0 else ": INSIDE A BUILDING"))
        ok = ok and roof > 0
    near = summary.get("min_building_distance_m")
    if near is not None:
        close = near < MIN_BUILDING_DISTANCE_M
        print(f"  never nearer a building than {near:.1f} m" + (": TOO CLOSE" if close else ""))
        ok = ok and not close
    if len(plan.teams) == 1:
        print(f"  leader path planned {summary['leader_path_m']} m, flown {summary['flown_leader_path_m']} m")
    for v in verdicts:
        if not v.ok:
            print(f"  team {v.team} step {v.step + 1} (constellation {v.constellation}): {'; '.join(v.problems)}")
    if (out / "captures" / "cameras.json").exists():
        from ..assessment.assess import assess_run, summary_line
        from ..assessment.distributed_assessment import engine_for
        with engine_for("auto", len(plan.constellations)) as engine:
            result = assess_run(out, plan, engine=engine)
        walls = result.walls
        print(f"  capture images (mc-gs assess): {summary_line(result)}")
        summary["capture_quality"] = {
            "walls": len(walls), "coverage_min": round(min((w.coverage for w in walls), default=0.0), 4),
            "within_prediction": sum(1 for w in walls if w.median_m <= w.predicted_m)}
        if result.model is not None:
            summary["capture_quality"]["scene"] = result.model.to_doc()
        (out / "summary.json").write_text(json.dumps(summary, indent=1))
    extra = (" team_distance.png" if len(plan.teams) > 1 else "") + (" battery.png" if plan.battery else "")
    extra += " quality.png model.png model/scene.ply colmap/" if (out / "quality.json").exists() else ""
    if (out / "truth.csv").exists():
        from ..reports.mission_recording import write_recording
        write_recording(out, plan)
        extra += " mission.mcap (Foxglove; mission.layout.json)"
    print(f"  run folder: {out}/ (plan.png positions.png formation_error.png xy.png{extra} summary.json)")
    return 0 if ok else 1


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=getattr(logging, args.log_level, logging.WARNING),
                        format="%(asctime)s mc-demo %(levelname)s: %(message)s")
    try:
        return run_demo(args)
    except MulticoverError as exc:
        print(f"mc-demo: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
