"""The operator's commands of ``mc-gs``: upload, start, pause, resume, abort, status."""
from __future__ import annotations

import sys
import threading
import time

from rich.console import Console
from rich.live import Live
from rich.progress import BarColumn, Progress, TextColumn
from rich.table import Table

from protocol.errors import LinkError, MulticoverError
from protocol.messages import AgentStatus, MissionEvent
from protocol.plan import load_plan, parse_plan_text
from protocol.shell import ProcessContext, add_common_options, run_process

from .commands import GroundStation, new_mission_id, plan_agents
from .record import MissionRecord, default_data_dir, record_in

console = Console(stderr=False)


def _record(args) -> MissionRecord:
    return MissionRecord(record_in(args.data or default_data_dir()))


def _with_bus(args, body, wait_for_router: bool = False) -> int:
    """Run ``body(ctx, gs)`` on the bus; the router waited for ``--timeout`` (or for as
    long as it takes: a live view started before the fleet)."""
    def serve(ctx: ProcessContext) -> int:
        bus = ctx.open_bus(wait_s=None if wait_for_router else args.timeout)
        if bus is None:
            return 130
        try:
            return body(ctx, GroundStation(bus, ctx.keys))
        finally:
            bus.close()
    return run_process("gs", "0", args, serve)


def cmd_upload(args) -> int:
    try:
        plan = load_plan(args.plan)
    except MulticoverError as exc:
        print(f"mc-gs upload: {exc}", file=sys.stderr)
        return 2
    mission_id = args.mission_id or new_mission_id(plan)

    def body(ctx, gs: GroundStation) -> int:
        rec = _record(args)
        held = rec.held(mission_id)
        try:
            acks = gs.upload(plan, mission_id, timeout_s=args.timeout, captured=held)
        except LinkError as exc:
            print(f"mc-gs upload: {exc}", file=sys.stderr)
            return 1
        rec.new_mission(mission_id, plan.scene, len(plan.constellations), plan.to_json())
        rec.close()
        for uav, ack in sorted(acks.items()):
            print(f"agent {uav}: accepted as {ack.role} (multicover {ack.software_version})")
        print(f"mission {mission_id}: {len(plan.constellations)} constellations uploaded"
              + (f"; the record holds {len(held)} of them captured: the mission goes on after them" if held else ""))
        return 0
    return _with_bus(args, body)


def cmd_mission_command(args) -> int:
    rec = _record(args)
    mission = rec.mission(args.mission) if args.mission else rec.latest_mission()
    if mission is None:
        print(f"mc-gs {args.command}: no mission in the record {rec.path} (upload one first)", file=sys.stderr)
        return 2
    plan = parse_plan_text(rec.plan_json(mission.id))
    rec.close()

    def body(ctx, gs: GroundStation) -> int:
        try:
            gs.command(args.command, mission.id, plan_agents(plan), timeout_s=args.timeout)
        except LinkError as exc:
            print(f"mc-gs {args.command}: {exc}", file=sys.stderr)
            return 1
        if args.command == "abort":
            r = _record(args)
            r.set_state(mission.id, "aborted")
            r.close()
        print(f"mission {mission.id}: {args.command} accepted by agents {', '.join(map(str, plan_agents(plan)))}")
        return 0
    return _with_bus(args, body)


def cmd_swap(args) -> int:
    """The operator's battery swap on the simulated vehicles (on the ground, disarmed)."""
    rec = _record(args)
    mission = rec.latest_mission()
    uavs = args.uavs or (list(rec.plan(mission.id).uavs) if mission and rec.plan(mission.id) else [1, 2])
    rec.close()

    def body(ctx, gs: GroundStation) -> int:
        try:
            gs.swap_batteries(uavs, timeout_s=args.timeout)
        except LinkError as exc:
            print(f"mc-gs swap: {exc}", file=sys.stderr)
            return 1
        print(f"batteries swapped on {', '.join(map(str, uavs))}: `mc-gs start` begins the next sortie")
        return 0
    return _with_bus(args, body)


def status_table(rec: MissionRecord, live: dict[int, AgentStatus] | None = None) -> Table:
    mission = rec.latest_mission()
    table = Table(title=f"mission {mission.id} ({mission.scene}): {mission.state}" if mission else "no mission")
    for col in ("uav", "role", "phase", "mode", "step", "north m", "east m", "alt m", "speed m/s",
                "formation err m", "link", "peer", "localization", "battery"):
        table.add_column(col)
    plan = rec.plan(mission.id) if mission else None
    uavs = plan.uavs if plan is not None else (1, 2)
    leaders = {t.uavs[0] for t in plan.teams} if plan is not None else {1}
    rows = live.values() if live else [s for u in uavs if (s := rec.last_status(u))]
    for s in rows:
        g = (lambda k: getattr(s, k)) if isinstance(s, AgentStatus) else (lambda k: s[_COL.get(k, k)])
        table.add_row(str(g("uav_id")), g("role") if isinstance(s, AgentStatus) else ("leader" if g("uav_id") in leaders
                                                                                       else "follower"),
                      g("phase"), g("autopilot_mode"), f"{g('step') + 1}/{g('steps_total')}",
                      f"{g('north_m'):.1f}", f"{g('east_m'):.1f}", f"{-g('down_m'):.1f}", f"{g('speed_m_s'):.2f}",
                      f"{g('formation_error_m'):.2f}", "ok" if g("link_ok") else "LOST",
                      "ok" if g("peer_ok") else "LOST", g("localization"), _battery_cell(g("battery_pct")))
    return table


_COL = {"uav_id": "uav", "autopilot_mode": "mode"}
SWAP_HINT = "home between two sorties: swap the batteries (mc-gs swap), then mc-gs start"


def _battery_cell(pct) -> str:
    return "" if pct is None or pct < 0 else f"{pct:.0f} %"


def _team_bars(progress: Progress, bars: dict[int, int], teams: list) -> None:
    """One progress bar per team, when the mission has several."""
    for p in teams if len(teams) > 1 else ():
        if p.team not in bars:
            bars[p.team] = progress.add_task(f"  team {p.team}", total=p.constellations)
        progress.update(bars[p.team], completed=p.captured)


def team_lines(rec: MissionRecord, mission) -> list[str]:
    """Each team's progress, when the mission has several."""
    progress = rec.team_progress(mission.id)
    if len(progress) < 2:
        return []
    return [f"team {p.team} (UAVs {', '.join(map(str, p.uavs))}): captured {p.captured} of {p.constellations}"
            for p in progress]


def cmd_status(args) -> int:
    rec = _record(args)
    if not args.follow:
        mission = rec.latest_mission()
        if mission is None:
            print(f"no mission in the record {rec.path}")
            return 0
        console.print(status_table(rec))
        console.print(f"captured {mission.captured} of {mission.steps_total} constellations")
        if mission.state == "landed":
            console.print(SWAP_HINT)
        for line in team_lines(rec, mission):
            console.print("  " + line)
        for t, uav, kind, step, const, detail in rec.events(mission.id)[-args.events:]:
            when = f"t={t:8.2f}" if t is not None else " " * 10
            who = f"uav {uav}" if uav is not None else "      "
            console.print(f"  {when}  {who}  {kind:16s} {detail}")
        return 0

    def body(ctx, gs: GroundStation) -> int:
        live: dict[int, AgentStatus] = {}
        done = threading.Event()
        progress = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"))
        mission = rec.latest_mission()
        task = progress.add_task("constellations", total=mission.steps_total if mission else 0,
                                 completed=mission.captured if mission else 0)
        teams: dict[int, int] = {}                     # team id -> its progress bar (several teams)

        def on_event(e: MissionEvent) -> None:
            rec.add_event(e)
            m = rec.mission(e.mission_id)
            if m is not None:
                progress.update(task, total=m.steps_total, completed=m.captured)
                _team_bars(progress, teams, rec.team_progress(m.id))
            if args.until_done and m is not None and m.state in ("complete", "aborted"):
                done.set()

        def on_status(s: AgentStatus) -> None:
            live[s.uav_id] = s
            rec.add_status(s)
        gs.follow(on_event, on_status)
        with Live(console=console, refresh_per_second=4) as view:
            while not ctx.stop.is_set() and not done.is_set():
                table = status_table(rec, dict(sorted(live.items())))
                grid = Table.grid()
                grid.add_row(table)
                grid.add_row(progress)
                latest = rec.latest_mission()
                if latest is not None and latest.state == "landed":
                    grid.add_row(SWAP_HINT)
                view.update(grid)
                time.sleep(0.25)
        return 0
    return _with_bus(args, body)


def cmd_serve(args) -> int:
    """The live view (docs/live_view.md) until stopped or ``--duration``."""
    from protocol.config import load_settings

    from .fleet_view import FleetView
    from .live_view import listening, start_live_view
    settings = load_settings(args.config, fleet=args.fleet)
    where = listening(args.http, settings, args.tokens, args.tls_cert, args.tls_key)

    def body(ctx, gs: GroundStation) -> int:
        rec = _record(args)
        server = start_live_view(gs, FleetView(rec), where, settings.live_view.push_hz, tiles=args.tiles)
        print(f"live view: {server.url} (record {rec.path})", flush=True)
        try:
            ctx.stop.wait()
        finally:
            server.stop()
            rec.close()
        return 0
    return _with_bus(args, body, wait_for_router=True)


def cmd_record(args) -> int:
    """A live mission into an MCAP file (Foxglove), until stopped, ``--duration`` or the mission's end."""
    from protocol.messages import UavState

    from .live_recording import LiveRecording

    def body(ctx, gs: GroundStation) -> int:
        rec = _record(args)
        out = LiveRecording(args.out, rec)
        done = threading.Event()

        def on_event(e: MissionEvent) -> None:
            out.on_event(e)
            rec.add_event(e)
            m = rec.mission(e.mission_id)
            if args.until_done and m is not None and m.state in ("complete", "aborted"):
                done.set()
        gs.bus.subscribe(gs.keys.state("*"), UavState, out.on_state)
        gs.follow(on_event)
        print(f"recording the fleet into {args.out} (Foxglove opens it)", flush=True)
        try:
            while not ctx.stop.is_set() and not done.is_set():
                done.wait(0.2)
        finally:
            out.close()
            rec.close()
        print(f"{out.messages} messages -> {args.out}")
        return 0
    return _with_bus(args, body)


def add_operation_commands(sub) -> None:
    def common(p):
        p.add_argument("--data", help="ground-station data folder (default $MC_DATA or ~/.local/share/multicover)")
        p.add_argument("--timeout", type=float, default=5.0, metavar="S",
                       help="wait this long for each agent (upload: for every agent to be up and answer; default 30 s)")
        add_common_options(p)
    p = sub.add_parser("upload", help="send a plan to every agent it names and wait for their acknowledgements")
    p.add_argument("plan")
    p.add_argument("--mission-id", help="mission id (default: scene name and a random suffix)")
    common(p)
    p.set_defaults(func=cmd_upload, timeout=30.0)
    for name, text in (("start", "start the uploaded mission"), ("pause", "hold both UAVs where they are"),
                       ("resume", "go on after a pause"), ("abort", "end the mission: the UAVs land")):
        p = sub.add_parser(name, help=text)
        p.add_argument("--mission", help="mission id (default: the latest in the record)")
        common(p)
        p.set_defaults(func=cmd_mission_command)
    p = sub.add_parser("swap", help="swap the batteries of the simulated vehicles (each on the ground, disarmed)")
    p.add_argument("--uavs", type=int, nargs="+", metavar="ID", help="which (default: every UAV of the latest mission)")
    common(p)
    p.set_defaults(func=cmd_swap)
    p = sub.add_parser("status", help="the mission's progress, from the record; --follow: live, recording")
    p.add_argument("--follow", action="store_true", help="follow live over zenoh and record events and status")
    p.add_argument("--until-done", action="store_true", help="with --follow: end when the mission ends")
    p.add_argument("--events", type=int, default=10, help="how many recent events to list")
    common(p)
    p.set_defaults(func=cmd_status)
    p = sub.add_parser("record", help="record the live mission into an MCAP file that Foxglove opens "
                                      "(docs/recording.md)")
    p.add_argument("--out", required=True, metavar="FILE.mcap")
    p.add_argument("--until-done", action="store_true", help="end when the mission ends")
    common(p)
    p.set_defaults(func=cmd_record)
    p = sub.add_parser("serve", help="the live view: a map of the fleet in the browser, with the operator's "
                                     "controls (docs/live_view.md)")
    p.add_argument("--http", default="127.0.0.1:8470", metavar="HOST:PORT",
                   help="where the page listens (default 127.0.0.1:8470; beyond loopback only with TLS and tokens)")
    p.add_argument("--tokens", default="", metavar="FILE",
                   help="the page's tokens (mc-gs secure-fleet writes one; default: the settings' live_view)")
    p.add_argument("--tls-cert", default="", metavar="FILE", help="HTTPS certificate (PEM)")
    p.add_argument("--tls-key", default="", metavar="FILE", help="HTTPS private key (PEM)")
    p.add_argument("--tiles", metavar="URL", help="a map tile layer, {z}/{x}/{y} in its address (needs internet "
                                                  "and a plan with an origin; default none)")
    common(p)
    p.set_defaults(func=cmd_serve)
