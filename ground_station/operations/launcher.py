"""Start and stop the local stack (mc-router, mc-sim, mc-agent) as separate
processes, each in its own process group, on free ports."""
from __future__ import annotations

import logging
import os
import random
import shutil
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from protocol import px4

log = logging.getLogger(__name__)


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _udp_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind(("127.0.0.1", port))
            return True
        except OSError:
            return False


def free_port_offset(vehicles: int, tries: int = 200) -> int:
    """An offset for the PX4 SITL port set (14540+i, 14580+i, 18570+i, 14550) whose
    ports are all free now."""
    rng = random.Random()
    for _ in range(tries):
        off = rng.randrange(1000, 40000, 100)
        ports = [px4.gcs_port(off)] + [f(i, off) for i in range(vehicles)
                                       for f in (px4.offboard_port, px4.autopilot_port, px4.autopilot_gcs_port)]
        if all(_udp_free(p) for p in ports):
            return off
    raise RuntimeError("no free UDP port range for the simulated autopilots")


def _command(name: str) -> list[str]:
    exe = Path(sys.executable).with_name(name)
    if exe.exists():
        return [str(exe)]
    found = shutil.which(name)
    return [found] if found else [sys.executable, "-m", {
        "mc-router": "protocol.router", "mc-sim": "simulator.cli", "mc-agent": "uav_agent.cli"}[name]]


@dataclass
class Stack:
    """The processes of one local mission; ``stop`` ends every one of them."""
    out_dir: Path
    fleet: str = "default"
    router_port: int = field(default_factory=free_tcp_port)
    port_offset: int | None = None
    vehicles: int = 2
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    log_level: str = "INFO"
    config_file: str | None = None            # one settings file for every process
    router_host: str = "127.0.0.1"
    router_netns: str | None = None           # run the router in this network namespace (tests)
    lockstep: bool = False                    # the simulator runs in lockstep (the agents are told)

    def __post_init__(self) -> None:
        self.out_dir = Path(self.out_dir)
        (self.out_dir / "logs").mkdir(parents=True, exist_ok=True)
        if self.port_offset is None:
            self.port_offset = free_port_offset(self.vehicles)

    @property
    def endpoint(self) -> str:
        return f"tcp/{self.router_host}:{self.router_port}"

    def _options(self, fleet: str | None = None) -> list[str]:
        config = ["--config", self.config_file] if self.config_file else []
        preset = [] if self.router_host.startswith("127.") else ["--preset", "multi-host"]
        return ["--fleet", fleet or self.fleet, "--log-level", self.log_level, *preset, *config]

    def common(self, fleet: str | None = None) -> list[str]:
        return ["--connect", self.endpoint, *self._options(fleet)]

    def start(self, name: str, program: str, args: list[str], prefix: list[str] = ()) -> subprocess.Popen:
        restart = name in self.procs                   # a restarted process's log goes on after the old one's
        logfile = open(self.out_dir / "logs" / f"{name}.log", "a" if restart else "w")
        proc = subprocess.Popen([*prefix, *_command(program), *args], stdout=logfile, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, start_new_session=True)
        logfile.close()
        self.procs[name] = proc
        log.debug("started %s (pid %d): %s", name, proc.pid, " ".join(args))
        return proc

    def start_router(self) -> None:
        prefix = ["ip", "netns", "exec", self.router_netns] if self.router_netns else []
        self.start("router", "mc-router", ["--listen", self.endpoint, *self._options()], prefix)

    def start_sim(self, scene: str, extra: list[str]) -> None:
        self.lockstep = "--lockstep" in extra
        self.start("sim", "mc-sim", ["--scene", scene, "--vehicles", str(self.vehicles), "--out", str(self.out_dir),
                                     "--port-offset", str(self.port_offset), "--no-gcs-link", *extra,
                                     *self.common()])

    def start_agent(self, uav: int, role: str, extra: list[str] = (), fleet: str | None = None,
                    out_dir: Path | None = None) -> None:
        again = ["--append-logs"] if f"agent{uav}" in self.procs else []       # a restart: its rows go on
        self.start(f"agent{uav}", "mc-agent", ["--id", str(uav), "--role", role, "--port-offset",
                                               str(self.port_offset), "--out", str(out_dir or self.out_dir),
                                               *extra, *again, *(["--lockstep"] if self.lockstep else []),
                                               *self.common(fleet)])

    def start_agents(self, plan, extra: list[str] = (), fleet: str | None = None) -> None:
        """One agent per UAV of ``plan``: each team's leader with its followers, each
        follower with its leader."""
        per_uav = ["--per-uav-files"] if len(plan.uavs) > 2 else []
        for team in plan.teams:
            lead, followers = team.uavs[0], team.uavs[1:]
            self.start_agent(lead, "leader", ["--peer", ",".join(map(str, followers)), *per_uav, *extra], fleet)
            for f in followers:
                self.start_agent(f, "follower", ["--peer", str(lead), *per_uav, *extra], fleet)

    def failed(self) -> list[str]:
        """Names of processes that have exited."""
        return [n for n, p in self.procs.items() if p.poll() is not None]

    def stop(self, name: str | None = None, timeout_s: float = 5.0) -> dict[str, int]:
        """SIGTERM the process group(s), SIGKILL what is left after ``timeout_s``."""
        names = [name] if name else list(self.procs)[::-1]
        for n in names:
            p = self.procs[n]
            if p.poll() is None:
                try:
                    os.killpg(p.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        codes = {}
        deadline = time.monotonic() + timeout_s
        for n in names:
            p = self.procs[n]
            try:
                codes[n] = p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("%s did not stop within %.0f s: killing it", n, timeout_s)
                os.killpg(p.pid, signal.SIGKILL)
                codes[n] = p.wait()
        return codes

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        os.killpg(self.procs[name].pid, sig)
