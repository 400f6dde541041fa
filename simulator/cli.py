"""``mc-sim``: the world of the paper's simulation study, one PX4-like MAVLink
autopilot per UAV. ``mc-sim identify`` fits the linear model of Eq. 9."""
from __future__ import annotations

import argparse
import json
import logging
import threading
import time
from dataclasses import replace

from protocol.errors import ConfigError
from protocol.geodesy import PX4_SITL_HOME
from protocol.keys import Keys
from protocol.mavlink_signing import load_signing_key
from protocol.shell import ProcessContext, add_common_options, run_below_others, run_process

from .battery import BatterySpec
from .parameters import ParamError, Parameters, parse_assignments
from .sensors import NoiseSettings
from .world import SimConfig, World

log = logging.getLogger(__name__)
REAL_TIME_NICE = 5       # at real time the simulator runs below the agents (their computers are not the world's)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mc-sim", description=__doc__.splitlines()[0])
    p.add_argument("--scene", action="append", default=[],
                   help="scene YAML: start positions (leader first) and cameras; repeat it to put several "
                        "scenes' vehicles in one world (their starts in order, the first scene's camera)")
    p.add_argument("--vehicles", type=int, help="number of vehicles (default: one per scene start, or 2)")
    p.add_argument("--fleets", metavar="NAME,NAME...",
                   help="several fleets in one world: the vehicles split into as many equal consecutive "
                        "groups, each publishing under its fleet's keys (default: all in --fleet)")
    t = p.add_mutually_exclusive_group()
    t.add_argument("--speed", type=float, default=1.0, help="sim seconds per wall second (default 1)")
    t.add_argument("--lockstep", action="store_true",
                   help="advance each control period only when every vehicle streaming setpoints has answered")
    p.add_argument("--out", help="run folder for truth.csv, captures.csv, camera.csv, sim.json")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--port-offset", type=int, default=0, help="shift every PX4 SITL port by this much")
    p.add_argument("--no-gcs-link", action="store_true", help="no ground-station link to UDP 14550")
    p.add_argument("--noise", choices=("default", "off"), default="default",
                   help="sensor noise and wind: the documented defaults, or none at all")
    p.add_argument("--no-gnss-error", action="store_true", help="no GNSS noise or bias (other noise stays)")
    p.add_argument("--gnss-error", choices=("on", "off", "rtk"), default="on",
                   help="GNSS error: on (about 1 m, the default), off (as --no-gnss-error), rtk (a survey "
                        "receiver with RTK corrections: about 2 cm horizontal, 3 cm vertical)")
    p.add_argument("--wind", type=float, metavar="M_S",
                   help="mean wind speed (default: the scene's wind, or none)")
    p.add_argument("--wind-from", type=float, metavar="DEG",
                   help="where the wind blows from, clockwise from north (default: the scene's, or north)")
    p.add_argument("--gusts", type=float, metavar="M_S",
                   help="the gusts' standard deviation, horizontal (Dryden turbulence; default: the scene's)")
    p.add_argument("--offboard-loss-timeout", type=float, metavar="S",
                   help="offboard-loss failsafe after this long without setpoints: the default of COM_OF_LOSS_T "
                        "(1 s)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="a PX4 parameter's value at boot, on every vehicle (repeatable; docs/mavlink.md lists them)")
    p.add_argument("--camera-rate", type=float, default=5.0, metavar="HZ", help="downward-camera frame rate")
    p.add_argument("--aligned-streams", action="store_true",
                   help="every team's telemetry and frames on the same instants (default: each team on a phase "
                        "of its own, spread over the period)")
    p.add_argument("--boot-stagger", type=float, default=3.0, metavar="S",
                   help="vehicle N booted (N - 1) x S before the simulation started: each has its own time_boot_ms "
                        "(default 3 s; 0: all at once)")
    p.add_argument("--pad-heights", metavar="M,M,...",
                   help="each vehicle's take-off pad above the ground (metres, in vehicle order; default 0): "
                        "homes at different elevations")
    p.add_argument("--battery-charge", type=float, default=1.0, metavar="FRACTION",
                   help="every pack's charge at the start (default 1: full)")
    p.add_argument("--battery-endurance", type=float, metavar="S",
                   help="hover time on a full pack (default: the scene's battery.endurance_s, or 1200 s)")
    p.add_argument("--sim-duration", type=float, metavar="S", help="stop after S simulated seconds")
    add_common_options(p)
    p.add_argument("--no-capture-images", action="store_true",
                   help="do not render the capture camera's images (captures/ in the run folder)")
    return p


def sim_config(args: argparse.Namespace, signing_key_file: str = "") -> SimConfig:
    start = [(0.0, 0.0), (0.0, 10.0)]
    cam, origin, views, battery, scene, wind = None, PX4_SITL_HOME, 2, BatterySpec(), None, None
    if args.scene:
        from protocol.scene import load_scene
        scenes = [load_scene(path) for path in args.scene]
        start = [tuple(s) for scene in scenes for s in scene.start]
        cam, origin, views = scenes[0].downward_camera, scenes[0].origin or PX4_SITL_HOME, scenes[0].views
        scene = None if args.no_capture_images else scenes[0]
        if scenes[0].battery is not None:
            battery = replace(battery, endurance_s=scenes[0].battery.endurance_s)
        wind = scenes[0].wind
    if args.battery_endurance is not None:
        if args.battery_endurance <= 0:
            raise ConfigError(f"--battery-endurance {args.battery_endurance:g}: must be positive")
        battery = replace(battery, endurance_s=args.battery_endurance)
    if not 0.0 <= args.battery_charge <= 1.0:
        raise ConfigError(f"--battery-charge {args.battery_charge:g}: a fraction within 0-1")
    n = args.vehicles or len(start)
    while len(start) < n:
        start.append((start[-1][0], start[-1][1] + 10.0))
    noise = NoiseSettings() if args.noise == "default" else NoiseSettings.off()
    if args.no_gnss_error or args.gnss_error == "off":
        noise = replace(noise, gnss_white_m=0.0, gnss_bias_m=0.0)
    elif args.gnss_error == "rtk":
        rtk = NoiseSettings.rtk()
        noise = replace(noise, **{k: getattr(rtk, k) for k in ("gnss_white_m", "gnss_bias_m", "gnss_bias_time_s",
                                                               "gnss_vertical_factor")})
    if wind is not None and args.noise == "default":
        noise = replace(noise, wind_mean_m_s=wind.speed_m_s, wind_direction_deg=wind.from_deg,
                        wind_gust_m_s=wind.gust_m_s)
    for value, name in ((args.wind, "wind_mean_m_s"), (args.wind_from, "wind_direction_deg"),
                        (args.gusts, "wind_gust_m_s")):
        if value is not None:
            noise = replace(noise, **{name: value})
    cfg = SimConfig(start_ne=tuple(start[:n]), speed=args.speed, lockstep=args.lockstep,
                    port_offset=args.port_offset, gcs_link=not args.no_gcs_link, seed=args.seed, noise=noise,
                    camera_rate_hz=args.camera_rate, out_dir=args.out, origin=origin,
                    boot_stagger_s=args.boot_stagger, team_phases=not args.aligned_streams,
                    pad_heights_m=_pad_heights(args.pad_heights), team_size=views,
                    battery=battery, battery_charge=args.battery_charge, scene=scene)
    try:
        params = parse_assignments(args.param)
        if args.offboard_loss_timeout is not None:
            params.setdefault("COM_OF_LOSS_T", args.offboard_loss_timeout)
        Parameters(params)                            # every value checked before any vehicle boots
    except ParamError as exc:
        raise ConfigError(str(exc)) from None
    cfg = replace(cfg, autopilot=replace(cfg.autopilot, params=tuple(params.items())))
    if signing_key_file:
        cfg = replace(cfg, signing_key=load_signing_key(signing_key_file))
    return replace(cfg, camera=cam) if cam else cfg


def _pad_heights(text: str | None) -> tuple[float, ...]:
    if not text:
        return ()
    try:
        heights = tuple(float(v) for v in text.split(","))
    except ValueError:
        raise ConfigError(f"--pad-heights {text!r}: expected metres separated by commas") from None
    if not all(0.0 <= h <= 200.0 for h in heights):
        raise ConfigError(f"--pad-heights {text!r}: each within 0-200 m")
    return heights


def fleet_keys(ctx: ProcessContext, vehicles: int) -> list[Keys]:
    """The keys each vehicle publishes under: ``--fleets`` split evenly, or ``--fleet``."""
    if not ctx.args.fleets:
        return [ctx.keys] * vehicles
    names = [n.strip() for n in ctx.args.fleets.split(",") if n.strip()]
    if not names or vehicles % len(names):
        raise ConfigError(f"--fleets: {vehicles} vehicles do not split evenly into {len(names)} fleets")
    per = vehicles // len(names)
    return [Keys(names[i // per]) for i in range(vehicles)]


def _swap(world: World, i: int) -> bytes:
    """The operator's battery swap on vehicle ``i`` (done at the world's next tick)."""
    from protocol import codec
    from protocol.messages import BatterySwapAck
    refusal = world.swap_refusal(i)
    if not refusal:
        world.swaps.append(i)
    return codec.encode(BatterySwapAck(uav_id=i + 1, accepted=not refusal, reason=refusal))


def serve(ctx: ProcessContext) -> int:
    cfg = sim_config(ctx.args, ctx.settings.mavlink.signing_key_file)
    if not cfg.lockstep:         # the world yields to the vehicles' computers (in lockstep it waits for them)
        run_below_others(REAL_TIME_NICE)
    keys = fleet_keys(ctx, len(cfg.start_ne))
    world = World(cfg)
    bus_holder: list = []

    def connect() -> None:
        bus = ctx.open_bus()
        if bus is not None:
            bus_holder.append(bus)
            world.attach_bus(bus, keys)
            for i, k in enumerate(keys):
                bus.queryable(k.battery_swap(i + 1), lambda payload, i=i: _swap(world, i))
            log.info("zenoh bus up: publishing UWB ranges and camera frames, swapping batteries on request")
    threading.Thread(target=connect, name="bus-connect", daemon=True).start()
    mode = "lockstep" if cfg.lockstep else f"{cfg.speed:g}x real time"
    print(f"mc-sim: {len(cfg.start_ne)} vehicles, {mode}, MAVLink offboard links on UDP "
          f"{', '.join(str(14540 + i + cfg.port_offset) for i in range(len(cfg.start_ne)))}", flush=True)
    wall0 = time.monotonic()
    try:
        world.run(ctx.stop, ctx.args.sim_duration)
    finally:
        stats = world.stats()
        stats["wall_s"] = time.monotonic() - wall0
        world.close()
        if cfg.out_dir:
            from pathlib import Path
            (Path(cfg.out_dir) / "sim.json").write_text(json.dumps(stats, indent=1))
        for bus in bus_holder:
            bus.close()
        time.sleep(0.2)   # zenoh drops the queryables' Python callbacks on its own threads: not while Python exits
        log.info("stopped at t=%.1f s (%s)", stats["t_s"], json.dumps(stats))
    return 0


def main(argv: list[str] | None = None) -> int:
    import sys
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["identify"]:
        from .identify import main as identify_main
        return identify_main(argv[1:])
    args = build_parser().parse_args(argv)
    return run_process("sim", "0", args, serve)


if __name__ == "__main__":
    raise SystemExit(main())
