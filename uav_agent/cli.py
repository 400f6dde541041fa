"""``mc-agent``: one UAV's agent (MPC, relative localization, mission executor)."""
from __future__ import annotations

import argparse
import logging
import sys

from protocol import px4
from protocol.shell import (ProcessContext, add_common_options, hold_cpu_latency, rt_priority, run_process,
                            run_thread_real_time)

log = logging.getLogger(__name__)


def _ids(text: str) -> tuple[int, ...]:
    try:
        ids = tuple(int(x) for x in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: expected UAV ids separated by commas, e.g. 2,3") from None
    if not all(1 <= i <= 255 for i in ids) or len(set(ids)) != len(ids):
        raise argparse.ArgumentTypeError(f"{text!r}: expected different UAV ids 1..255")
    return ids


CONTROL_RT_PRIORITY = 20     # the control loop's, at real time: below the kernel's threaded interrupt handlers (50)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mc-agent", description=__doc__.splitlines()[0])
    p.add_argument("--id", type=int, required=True, help="this UAV's MAVLink system id (1 = leader)")
    p.add_argument("--role", choices=("leader", "follower"), required=True)
    p.add_argument("--peer", type=_ids, help="a leader's followers (comma-separated, in the team's order) or a "
                                            "follower's leader (default: 2 for the leader, 1 for a follower)")
    p.add_argument("--mavlink", help="MAVLink URL (default udpin:127.0.0.1:(14540 + id - 1))")
    p.add_argument("--port-offset", type=int, default=0, help="shift the default MAVLink port by this much")
    p.add_argument("--relloc", choices=("on", "off"), default="on",
                   help="relative localization from the downward cameras and UWB (default on; off: the follower "
                        "flies on its own GNSS, and the formation is off by the two GNSS errors' difference)")
    p.add_argument("--vision", choices=("process", "thread"), default="process",
                   help="relative localization's image work in a process of its own beside the agent, at a lower "
                        "priority (default), or on threads of the agent's process")
    p.add_argument("--out", help="run folder: the follower writes relloc.csv there")
    p.add_argument("--per-uav-files", action="store_true",
                   help="name run files per UAV (relloc_uav<N>.csv, localization_uav<N>.csv, formation_uav<N>.csv), "
                        "for teams other than one pair")
    p.add_argument("--append-logs", action="store_true",
                   help="a restart: the run files go on after the earlier agent's rows (default: started afresh)")
    p.add_argument("--lockstep", action="store_true",
                   help="the simulator runs in lockstep: a follower waits (a bounded wall time) for the leader's "
                        "prediction of the same instant before it commands")
    p.add_argument("--cpu-latency-us", type=int, metavar="US",
                   help="while it runs, keep the CPUs' wake-up latency under US microseconds (/dev/cpu_dma_latency, "
                        "root or a udev rule; 0: no idle states): steady control steps for power")
    p.add_argument("--rt-priority", type=rt_priority, metavar="P",
                   help="run the control loop in Linux's real-time class (SCHED_FIFO at priority P, 1-99; root, "
                        "CAP_SYS_NICE or an rtprio limit): it steps the moment telemetry comes in, ahead of "
                        "every ordinary process (default: %d at real time, the ordinary class in lockstep; "
                        "0: the ordinary class)" % CONTROL_RT_PRIORITY)
    add_common_options(p)
    return p


def control_priority(a: argparse.Namespace) -> int:
    """The control loop's real-time priority, 0 for the ordinary class: ``--rt-priority``,
    else CONTROL_RT_PRIORITY at real time and the ordinary class in lockstep."""
    if a.rt_priority is not None:
        return a.rt_priority
    return 0 if a.lockstep else CONTROL_RT_PRIORITY


GIL_SWITCH_S = 0.001     # a thread holding the GIL hands it to the control loop within this


def serve(ctx: ProcessContext) -> int:
    from .agent import Agent
    sys.setswitchinterval(GIL_SWITCH_S)
    a = ctx.args
    if not 1 <= a.id <= 255:
        log.error("--id must be 1..255")
        return 2
    peers = a.peer or ((2,) if a.role == "leader" else (1,))
    if a.role == "follower" and len(peers) != 1 or a.id in peers:
        log.error("--peer: a follower has one leader, and no agent is its own peer (got %s)", list(peers))
        return 2
    url = a.mavlink or f"udpin:127.0.0.1:{px4.offboard_port(a.id - 1, a.port_offset)}"
    agent = Agent(ctx, a.id, a.role, peers, url, relloc=a.relloc == "on", out_dir=a.out,
                  lockstep=a.lockstep, per_uav_files=a.per_uav_files, vision=a.vision,
                  append_logs=a.append_logs)
    bus = ctx.open_bus(announce=False)          # the agent announces itself when ready (Agent.attach)
    if bus is None:
        return 0
    latency = hold_cpu_latency(a.cpu_latency_us) if a.cpu_latency_us is not None else None
    try:
        agent.attach(bus)
        priority = control_priority(a)
        if priority and run_thread_real_time(priority):       # this thread runs the loop
            log.info("control loop in the real-time class (SCHED_FIFO, priority %d)", priority)
        return agent.run()
    finally:
        for what, times in (("control steps", agent.step_times), ("of which MPC solves", agent.solve_times)):
            if times.count:
                log.info("%s: %d, median %.2f ms, p99 %.2f ms", what, times.count, *times.summary_ms())
        agent.write_timing()
        if agent.executor is not None and sum(agent.executor.prediction_steps):
            fresh, stale = agent.executor.prediction_steps
            log.info("followed the leader's prediction %d steps, %d of them on a stale one", fresh + stale, stale)
        if agent.lockstep is not None and agent.lockstep.waited:
            log.info("lockstep: waited for the leader's prediction %d steps, missed it %d", agent.lockstep.waited,
                     agent.lockstep.missed)
        agent.client.close()
        for part in (agent.vision, agent.localizer):
            if part is not None:
                part.close()
        for run_log in (agent.formation_log, agent.navigation_log):
            if run_log is not None:
                run_log.close()
        if latency is not None:
            latency.close()
        bus.close()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_process("agent", str(args.id), args, serve)


if __name__ == "__main__":
    raise SystemExit(main())
