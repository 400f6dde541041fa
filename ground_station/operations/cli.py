"""``mc-gs``: the ground station (plan, upload, start, pause, resume, abort, status)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from protocol.errors import MulticoverError
from protocol.scene import CAPTURE_MODES, DEPTH_MODELS, Scene, load_scene


class PlanProgress:
    """A bar per planning step on the terminal (none when stderr is not one)."""

    def __init__(self) -> None:
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
        self.bars = Progress(TextColumn("{task.description:>15}"), BarColumn(), MofNCompleteColumn(),
                             TimeElapsedColumn(), console=Console(stderr=True), transient=True,
                             disable=not sys.stderr.isatty())
        self.tasks: dict[str, int] = {}

    def __call__(self, step: str, done: int, total: int) -> None:
        if step not in self.tasks:
            self.tasks[step] = self.bars.add_task(step, total=total)
        self.bars.update(self.tasks[step], completed=done, total=total)

    def __enter__(self) -> "PlanProgress":
        self.bars.start()
        return self

    def __exit__(self, *exc) -> None:
        self.bars.stop()


def add_depth_model_option(p: argparse.ArgumentParser) -> None:
    """``--depth-model``: the planner's J_depth (mc-gs plan and mc-demo)."""
    p.add_argument("--depth-model", choices=DEPTH_MODELS, default=None,
                   help="the planner's J_depth: the whole error budget (the scene's default, docs/captures.md) or the "
                        "paper's quantisation bound alone (the baseline)")


def add_capture_option(p: argparse.ArgumentParser) -> None:
    """``--capture``: hold (stop and capture) or fly_through (mc-gs plan and mc-demo)."""
    p.add_argument("--capture", choices=CAPTURE_MODES, default=None,
                   help="hold: the team stops at each constellation and captures after 2 s (the paper's); "
                        "fly_through: it captures as it passes, every camera at one agreed instant "
                        "(default: the scene's capture.mode, else hold)")


def scene_of(args: argparse.Namespace) -> Scene:
    """The scene file with the command line's planner options."""
    return load_scene(args.scene).with_depth_model(args.depth_model).with_capture_mode(args.capture)


def cmd_plan(args: argparse.Namespace) -> int:
    from ..planning.planner import make_plan
    from ..reports.figures import plot_plan
    scene = scene_of(args)
    with PlanProgress() as progress:
        plan = make_plan(scene, args.tour, args.time_budget, args.transitions,
                         tuple(args.uavs) if args.uavs else None, max_extent_m=args.max_extent,
                         min_team_separation_m=args.min_team_separation, max_segments=args.max_segments,
                         progress=progress)
    Path(args.out).write_text(plan.to_json())
    if args.plot:
        plot_plan(plan, args.plot)
    p = plan.planner
    walls = len({(s.start, s.end) for s in plan.segments})
    segs = f"{walls} segments" + (f" in {len(plan.segments)} rows" if walls != len(plan.segments) else "")
    if len(plan.teams) == 1:
        print(f"{scene.name}: {segs}, {len(plan.constellations)} constellations of "
              f"{plan.views} views, leader path {plan.leader_path_m:.1f} m, tour cost {plan.cost_m:.1f} m "
              f"({p.tour}{', optimal' if p.optimal else ''}, {p.time_s:.2f} s) -> {args.out}")
    else:
        print(f"{scene.name}: {segs}, {len(plan.constellations)} constellations of "
              f"{plan.views} views, {len(plan.teams)} teams, makespan {plan.makespan_s:.1f} s ({p.tour}, "
              f"{p.time_s:.2f} s) -> {args.out}")
        for t in plan.teams:
            waits = sum(leg.wait_s for leg in plan.legs if leg.to in t.order)
            print(f"  team {t.id} (UAVs {', '.join(map(str, t.uavs))}): {len(t.order)} constellations, "
                  f"{t.cost_s:.1f} s" + (f", {waits:.0f} s of waits to keep {plan.min_team_separation_m:g} m "
                                        "from the other teams" if waits else ""))
    if plan.battery is not None:
        _print_sorties(plan)
    alts = [plan.altitude_m(c.poses[0]) for c in plan.constellations]
    pitches = [c.poses[0].gimbal_pitch_deg for c in plan.constellations]
    print(f"  captures at {min(alts):.1f}-{max(alts):.1f} m, camera pitch {min(pitches):.1f} to {max(pitches):.1f} deg; "
          f"legs at up to {max((leg.cruise_altitude_m or 0.0 for leg in plan.legs), default=plan.flight_altitude_m):.1f} m")
    if plan.legs:
        worst = min(plan.legs, key=lambda leg: leg.min_overlap)
        print(f"  smooth legs: downward-camera overlap >= {worst.min_overlap:.0%} (worst on the leg to "
              f"constellation {worst.to}), UAVs >= {plan.min_leg_separation_m:.1f} m apart")
        if worst.min_overlap < MIN_LEG_OVERLAP:
            print(f"  warning: under {MIN_LEG_OVERLAP:.0%} overlap, relative localization will lose the leader "
                  "on that leg", file=sys.stderr)
    return 0


MIN_LEG_OVERLAP = 0.5


def _print_sorties(plan) -> None:
    """Each team's sorties: time, energy and margin against the battery less its reserve."""
    b = plan.battery
    wind = f", wind {plan.wind.speed_m_s:g} m/s from {plan.wind.from_deg:.0f} deg" if plan.wind else ""
    print(f"  battery: {b.endurance_s:.0f} s hover ({b.capacity_j / 3600:.0f} Wh), {b.reserve:.0%} reserve, "
          f"{b.swap_s:.0f} s a swap{wind}")
    for t in plan.teams:
        who = f"team {t.id}: " if len(plan.teams) > 1 else ""
        for i, (sortie, ts) in enumerate(zip(t.sorties, t.sortie_times_s)):
            pct = t.sortie_energy_pct[i] if i < len(t.sortie_energy_pct) else None
            energy = f", {pct:.0f} % of the pack, lands with {100 - pct:.0f} %" if pct is not None else ""
            print(f"  {who}sortie {i + 1}: {len(sortie)} constellation{'s' * (len(sortie) != 1)}, {ts:.0f} s{energy}")
        print(f"  {who}{len(t.sorties)} sorties, {(t.cost_s or 0.0) / 60:.1f} min with the swaps")


def build_parser() -> argparse.ArgumentParser:
    from .console import add_operation_commands
    parser = argparse.ArgumentParser(prog="mc-gs", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plan", help="plan constellations and their order for a scene")
    p.add_argument("scene", help="scene YAML file")
    p.add_argument("--out", required=True, help="plan JSON file to write")
    p.add_argument("--plot", help="also draw the plan (paper Fig. 8) to this PNG")
    p.add_argument("--tour", default="auto", choices=("auto", "exact", "heuristic", "genetic"))
    p.add_argument("--transitions", choices=("smooth", "paper"), default="smooth",
                   help="smooth: planned formation transitions, tour by flight time (default); paper: the "
                        "paper's straight lines and formation jumps, tour by distance")
    add_depth_model_option(p)
    add_capture_option(p)
    p.add_argument("--time-budget", type=float, default=1.0, metavar="S",
                   help="time for the heuristic tour search (default 1 s)")
    p.add_argument("--uavs", type=int, nargs="+", metavar="ID",
                   help="the MAVLink ids of the UAVs that fly it, one per scene start, leaders first in each team "
                        "(default 1 2 ... d)")
    p.add_argument("--min-team-separation", type=float, default=10.0, metavar="M",
                   help="the least distance kept between UAVs of different teams along the plan (default 10 m)")
    p.add_argument("--max-extent", type=float, default=5000.0, metavar="M",
                   help="refuse a scene wider than this, before any work (default 5000 m)")
    p.add_argument("--max-segments", type=int, default=50_000, metavar="N",
                   help="refuse a scene with more wall segments than this, before any work (default 50000)")
    p.set_defaults(func=cmd_plan)
    p = sub.add_parser("keygen", help="write a new MAVLink 2 signing key (64 hex digits, owner-only)")
    p.add_argument("file", help="key file to create; give it to the agents and autopilots as "
                                "mavlink.signing_key_file (docs/security.md)")
    p.set_defaults(func=cmd_keygen)
    p = sub.add_parser("secure-fleet", help="write zenoh passwords, the router's access control and each "
                                            "process's settings for a fleet (docs/security.md)")
    p.add_argument("--fleet", default="default")
    p.add_argument("--agents", type=int, nargs="+", default=[1, 2], metavar="ID")
    p.add_argument("--listen", default="tcp/0.0.0.0:7447",
                   help="the router's endpoint; tls/HOST:PORT for mutual TLS with the fleet's own CA")
    p.add_argument("--router-host", action="append", default=[], metavar="ADDRESS",
                   help="an address the clients reach the router at, for its TLS certificate "
                        "(default: the --listen host)")
    p.add_argument("--live-view-host", action="append", default=[], metavar="ADDRESS",
                   help="an address the operators open the live view at, for its HTTPS certificate "
                        "(default: the router's addresses, and localhost)")
    p.add_argument("--out", required=True, help="folder to write (keep it private)")
    p.set_defaults(func=cmd_secure_fleet)
    p = sub.add_parser("export", help="write a plan in another tool's format, to look at it there")
    p.add_argument("plan", help="plan JSON file (mc-gs plan)")
    p.add_argument("--qgc-plan", metavar="OUT.plan",
                   help="QGroundControl's plan file: a UAV's poses as waypoints at the flight altitude")
    p.add_argument("--geojson", metavar="OUT.geojson",
                   help="the walls, every UAV's poses and path and the fence in WGS84, for any map viewer")
    p.add_argument("--uav", default="leader", metavar="ID|leader|all",
                   help="whose mission (default: the first team's leader); all: one file per UAV, OUT_uav<N>.plan")
    p.add_argument("--origin", metavar="LAT,LON,ALT_AMSL",
                   help="the mission frame's origin, for a plan without one (default: PX4 SITL's home, as mc-sim)")
    p.set_defaults(func=cmd_export)
    p = sub.add_parser("identify", help="fit the MPC's linear model (paper Eq. 9) to a flight log "
                                        "(docs/identification.md)")
    p.add_argument("log", help="flight log CSV: t_s, u_north_m_s, u_east_m_s, north_m, east_m, vn_m_s, ve_m_s")
    p.add_argument("--out", required=True, help="model file to write (the agents' control.model_file)")
    p.add_argument("--plot", help="also draw the paper's Fig. 9 comparison to this PNG")
    p.add_argument("--per-axis", action="store_true", help="fit each axis on its own (default: one model for both)")
    p.set_defaults(func=cmd_identify)
    p = sub.add_parser("assess", help="triangulate each wall from a run's capture images, make the scene model "
                                      "and measure both against the truth (quality.json, quality.png, model/, "
                                      "model.png, colmap/)")
    p.add_argument("run", help="run folder (mc-demo --out, or mc-sim's and the agents' --out): captures/")
    p.add_argument("--plan", help="the mission's plan (default: RUN/plan.json)")
    p.add_argument("--scheduler", default="auto", metavar="auto|local|none|ADDRESS",
                   help="where the constellations are worked on, one task each: auto (a local Dask cluster from 16 "
                        "constellations on 3 cores or more, the default), local, none (in this process) or a Dask "
                        "scheduler's address (tcp://HOST:8786; `dask worker tcp://HOST:8786` on each machine)")
    p.add_argument("--workers", type=int, metavar="N", help="the local cluster's worker processes (default: cores)")
    p.add_argument("--timeout", type=float, default=10.0, metavar="S",
                   help="how long to wait for the scheduler to answer (default 10 s)")
    p.set_defaults(func=cmd_assess)
    add_operation_commands(sub)
    return parser


def cmd_assess(args: argparse.Namespace) -> int:
    from ..assessment.assess import assess_run, summary_line
    run = Path(args.run)

    def show(w) -> None:
        print(f"  c{w.constellation:<3d} coverage {100 * w.coverage:5.1f} %  depth error median "
              f"{100 * w.median_m:6.1f} cm, p95 {100 * w.p95_m:6.1f} cm  (predicted {100 * w.predicted_m:5.1f} cm)  "
              f"{w.time_s:.2f} s")
    from protocol.plan import load_plan
    from ..assessment.capture_poses import load_cameras
    from ..assessment.distributed_assessment import engine_for
    count = len({i.constellation for i in load_cameras(run).images})
    with engine_for(args.scheduler, count, args.workers, args.timeout) as engine:
        result = assess_run(run, load_plan(args.plan) if args.plan else None, progress=show, engine=engine)
    print(summary_line(result))
    print(f"  -> {run / 'quality.json'}, {run / 'quality.png'}, {run / 'model'}/scene.ply (the scene model, "
          f"{run / 'model.png'}), {run / 'colmap'}/ (COLMAP text model)")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    import json

    from protocol.errors import ConfigError
    from protocol.geodesy import PX4_SITL_HOME
    from protocol.plan import load_plan
    plan = load_plan(args.plan)
    origin = plan.origin or (_origin_option(args.origin) if args.origin else PX4_SITL_HOME)
    if not (args.qgc_plan or args.geojson):
        raise ConfigError("export: give --qgc-plan OUT.plan, --geojson OUT.geojson or both")
    if args.geojson:
        from ..reports.map_export import plan_geojson
        doc = plan_geojson(plan, origin)
        Path(args.geojson).write_text(json.dumps(doc, indent=1))
        print(f"{len(doc['features'])} features (walls, poses, paths, fence) -> {args.geojson}")
    if args.qgc_plan:
        _export_qgc(args, plan, origin)
    if plan.origin is None:
        print(f"  (the plan has no origin: positions are around {origin.lat_deg}, {origin.lon_deg}, "
              f"{origin.alt_amsl_m} m)")
    return 0


def _export_qgc(args: argparse.Namespace, plan, origin) -> None:
    import json

    from ..reports.qgc_plan import qgc_plan
    if args.uav == "all":
        out = Path(args.qgc_plan)
        targets = [(u, out.with_name(f"{out.stem}_uav{u}{out.suffix or '.plan'}")) for u in plan.uavs]
    else:
        uav = plan.teams[0].uavs[0] if args.uav == "leader" else _uav_option(args.uav, plan)
        targets = [(uav, Path(args.qgc_plan))]
    for uav, path in targets:
        doc = qgc_plan(plan, uav, origin)
        path.write_text(json.dumps(doc, indent=1))
        print(f"uav {uav}: {len(doc['mission']['items'])} mission items -> {path}")


def _origin_option(text: str):
    from protocol.errors import ConfigError
    from protocol.scene import Origin
    try:
        lat, lon, alt = (float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--origin {text!r}: expected LAT,LON,ALT_AMSL in degrees and metres") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180):
        raise ConfigError(f"--origin {text!r}: latitude or longitude out of range")
    return Origin(lat, lon, alt)


def _uav_option(text: str, plan) -> int:
    from protocol.errors import ConfigError
    if not text.isdigit() or int(text) not in plan.uavs:
        raise ConfigError(f"--uav {text!r}: the plan's UAVs are {', '.join(map(str, plan.uavs))}")
    return int(text)


def cmd_identify(args: argparse.Namespace) -> int:
    from protocol.model_fit import fit_model, plot_fit, read_flight_log
    log = read_flight_log(args.log)
    model = fit_model(log, symmetric=not args.per_axis)
    Path(args.out).write_text(model.to_json())
    if args.plot:
        plot_fit(log, model, args.plot)
    fit = model.meta["fit"]
    print(f"{len(log.u)} samples at {log.sample_s:.3f} s: north a2={model.north.a2:.3f} a3={model.north.a3:.3f}, "
          f"east a2={model.east.a2:.3f} a3={model.east.a3:.3f}; velocity NRMSE north "
          f"{fit['north']['nrmse_velocity']}, east {fit['east']['nrmse_velocity']} -> {args.out}")
    return 0


def cmd_secure_fleet(args: argparse.Namespace) -> int:
    from protocol.zenoh_security import write_fleet_security
    from .live_access import write_live_view_access
    paths = write_fleet_security(args.out, args.fleet, args.agents, args.listen, args.router_host)
    print(f"router: mc-router --preset multi-host --zenoh-config {paths['router']} --listen {args.listen}")
    for name, path in paths.items():
        if name != "router":
            print(f"{name}: --config {path}")
    hosts = args.live_view_host or [*args.router_host, "localhost"]
    live = write_live_view_access(args.out, hosts, paths["gs"])
    print(f"live view: mc-gs serve --config {paths['gs']} --http 0.0.0.0:8470, HTTPS for {', '.join(hosts)} "
          f"(its CA: {live['ca']}); the operator's and the viewer's tokens in {live['tokens']}")
    return 0


def cmd_keygen(args: argparse.Namespace) -> int:
    from protocol.mavlink_signing import write_signing_key
    if Path(args.file).exists():
        print(f"mc-gs keygen: {args.file} exists; not overwriting a key", file=sys.stderr)
        return 2
    write_signing_key(args.file)
    print(f"wrote a MAVLink signing key to {args.file}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except MulticoverError as exc:
        print(f"mc-gs {args.command}: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
