"""The vision process beside an agent, and the agent's handle on it.

``mc-agent`` starts it (``python -m uav_agent.vision_process``) with its own UAV id,
role, leader and common options. It has a zenoh session of its own and runs at a lower
priority: the camera frames go from the simulator straight to it, never into the
agent, and its image work never holds the agent's GIL or its core before the control
loop. It ends with its agent: on SIGTERM, or within ``PARENT_POLL_S`` of the agent's
exit however the agent ended (SIGKILL included).
"""
from __future__ import annotations

import argparse
import logging
import os
import subprocess
import sys
import threading

from protocol.messages import Role
from protocol.shell import ProcessContext, add_common_options, helper_options, run_below_others, run_process

from .vision import VISION_NICE, start_vision

log = logging.getLogger(__name__)
PARENT_POLL_S = 0.2
RESTARTS = 5                   # an agent restarts a vision process that died this many times at most


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m uav_agent.vision_process", description=__doc__.splitlines()[0])
    p.add_argument("--id", type=int, required=True, help="the agent's UAV id")
    p.add_argument("--role", choices=("leader", "follower"), required=True)
    p.add_argument("--peer", type=int, help="a follower's leader")
    p.add_argument("--parent", type=int, required=True, help="the agent's process id: ends when it has gone")
    p.add_argument("--lockstep", action="store_true",
                   help="a lockstep simulator waits for this work: it runs at the control loop's priority")
    add_common_options(p)
    return p


def _watch_parent(ctx: ProcessContext, parent: int) -> None:
    while not ctx.stop.wait(PARENT_POLL_S):
        if os.getppid() != parent:
            log.warning("agent %d has gone: ending", parent)
            ctx.stop.set()


def serve(ctx: ProcessContext) -> int:
    a = ctx.args
    if a.role == "follower" and a.peer is None:
        log.error("--peer: a follower's vision needs its leader")
        return 2
    nice = 0 if a.lockstep else VISION_NICE
    run_below_others(nice, own_session=True)                # before the bus: its threads too
    threading.Thread(target=_watch_parent, args=(ctx, a.parent), name="parent", daemon=True).start()
    bus = ctx.open_bus(announce=False)
    if bus is None:
        return 0
    part = start_vision(bus, ctx.keys, a.id, Role(a.role), a.peer, nice)
    ctx.announce(bus)                                       # its agent waits for this
    log.info("vision of UAV %d (%s) running", a.id, a.role)
    try:
        ctx.stop.wait()
        return 0
    finally:
        part.close()
        for sub in bus.subscriptions:
            log.info("%s: %d messages, %d of them through zenoh's shared memory", sub.key, sub.received, sub.shared)
        bus.close()


class VisionProcess:
    """The agent's vision process: started at once, restarted (at most ``RESTARTS``
    times) when ``check`` finds it ended, stopped by ``close``."""

    def __init__(self, cmd: list[str]) -> None:
        self.cmd = cmd
        self.restarts, self.given_up = 0, False
        self.proc = self._spawn()

    @classmethod
    def of(cls, agent_args: argparse.Namespace, uav_id: int, role: Role, leader_id: int | None) -> VisionProcess:
        """The vision process of this agent (``agent_args``: its command line)."""
        peer = ["--peer", str(leader_id)] if role == Role.FOLLOWER else []
        peer += ["--lockstep"] if getattr(agent_args, "lockstep", False) else []
        return cls([sys.executable, "-m", __name__, "--id", str(uav_id), "--role", str(role), *peer,
                    "--parent", str(os.getpid()), *helper_options(agent_args)])

    def _spawn(self) -> subprocess.Popen:
        return subprocess.Popen(self.cmd, stdin=subprocess.DEVNULL)

    def check(self) -> str | None:
        """None while it runs; else what happened to it (and it is started again if it may be)."""
        code = self.proc.poll()
        if code is None or self.given_up:
            return None
        if self.restarts >= RESTARTS:
            self.given_up = True
            return f"vision process ended (exit code {code}) after {RESTARTS} restarts: not restarted"
        self.restarts += 1
        self.proc = self._spawn()
        return f"vision process ended (exit code {code}): restarted"

    def close(self, timeout_s: float = 2.0) -> None:
        self.given_up = True
        if self.proc.poll() is None:
            self.proc.terminate()
        try:
            self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return run_process("vision", str(args.id), args, serve)


if __name__ == "__main__":
    raise SystemExit(main())
