"""``mc-gs``: the ground station (plan, upload, start, pause, resume, abort, status)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from protocol.errors import MulticoverError

from .figures import plot_plan, cuboids_of
from .plan import make_plan
from .scene import load_scene


def cmd_plan(args: argparse.Namespace) -> int:
    try:
        scene = load_scene(args.scene)
        plan = make_plan(scene, args.tour, args.time_budget, args.transitions)
    except MulticoverError as exc:
        print(f"mc-gs plan: {exc}", file=sys.stderr)
        return 2
    Path(args.out).write_text(plan.to_json())
    if args.plot:
        plot_plan(plan, cuboids_of(plan), args.plot)
    p = plan.raw["planner"]
    print(f"{scene.name}: {len(plan.segments)} segments, {len(plan.constellations)} constellations, "
          f"leader path {plan.raw['leader_path_m']:.1f} m, tour cost {plan.raw['cost_m']:.1f} m "
          f"({p['tour']}{', optimal' if p['optimal'] else ''}, {p['time_s']:.2f} s) -> {args.out}")
    legs = plan.raw.get("legs", [])
    if legs:
        worst = min(legs, key=lambda leg: leg["min_overlap"])
        print(f"  smooth legs: downward-camera overlap >= {worst['min_overlap']:.0%} (worst on the leg to "
              f"constellation {worst['to']}), UAVs >= {min(leg['min_separation_m'] for leg in legs):.1f} m apart")
        if worst["min_overlap"] < MIN_LEG_OVERLAP:
            print(f"  warning: under {MIN_LEG_OVERLAP:.0%} overlap, relative localization will lose the leader "
                  "on that leg", file=sys.stderr)
    return 0


MIN_LEG_OVERLAP = 0.5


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
    p.add_argument("--time-budget", type=float, default=1.0, metavar="S",
                   help="time for the heuristic tour search (default 1 s)")
    p.set_defaults(func=cmd_plan)
    add_operation_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    raise SystemExit(main())
