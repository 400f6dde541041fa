"""The process shell every executable runs in.

It parses the common options, loads the one configuration, sets up logging, turns
SIGINT and SIGTERM into a stop event, ends a bounded run after ``--duration`` seconds,
opens the zenoh bus with the process's liveliness token and closes it on the way out.
"""
from __future__ import annotations

import argparse
import logging
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO, Callable

from .bus import DEFAULT_ROUTER, Bus, ZenohOptions, zenoh_config
from .config import Settings, load_settings
from .errors import LinkError, MulticoverError
from .keys import Keys
from .zenoh_security import read_password

VERSION = "0.1.0"
log = logging.getLogger("multicover")


def add_common_options(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("common options")
    g.add_argument("--fleet", help="fleet name: the zenoh key space mc/<fleet>/ (default: default)")
    g.add_argument("--config", help="YAML settings file (see docs/configuration.md)")
    g.add_argument("--zenoh-config", help="zenoh JSON5 configuration file")
    g.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to connect to (repeatable), e.g. tcp/127.0.0.1:7447")
    g.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="zenoh endpoint to listen on (repeatable)")
    g.add_argument("--mode", choices=("peer", "client", "router"), help="zenoh session mode")
    g.add_argument("--preset", choices=("local", "multi-host"), default="local",
                   help="zenoh preset: local (127.0.0.1 only, no scouting) or multi-host")
    g.add_argument("--duration", type=float, metavar="S",
                   help="stop by itself after S seconds of wall time")
    g.add_argument("--log-level", default="INFO", choices=("DEBUG", "INFO", "WARNING", "ERROR"))


def run_below_others(nice: int, own_session: bool = False) -> None:
    """This process below the others for the kernel's scheduler, called before it starts
    threads (they inherit it): the calling thread at niceness ``nice``, and the scheduler
    group of its session (Linux's autogroup) too if it leads that session
    (``own_session``: it makes one first). Linux weighs the processes of different
    sessions by their groups, so a niceness alone does not put one below another
    session's. Never raises a priority; where there are no autogroups, the niceness
    alone orders the threads."""
    if own_session:
        try:
            os.setsid()
        except OSError:                          # already a process group leader
            pass
    group = Path("/proc/self/autogroup")
    if os.getsid(0) == os.getpid() and group.exists():
        try:
            now = int(group.read_text().split()[-1])
            group.write_text(f"{max(now, nice)}\n")
        except (OSError, ValueError):
            pass
    try:
        os.setpriority(os.PRIO_PROCESS, 0, max(os.getpriority(os.PRIO_PROCESS, 0), nice))
    except OSError:
        pass


CPU_LATENCY_FILE = Path("/dev/cpu_dma_latency")


def hold_cpu_latency(latency_us: int, path: Path = CPU_LATENCY_FILE) -> BinaryIO | None:
    """Ask Linux to keep every CPU's wake-up latency under ``latency_us`` (its PM QoS
    request: no idle state deeper than that) for as long as the returned file stays
    open, None where that cannot be done (said in the log). An idle CPU then wakes
    at once for a control step, at the cost of the power its deeper idle states
    would have saved."""
    held = None
    try:
        held = open(path, "wb", buffering=0)
        held.write(int(latency_us).to_bytes(4, sys.byteorder, signed=True))
    except OSError as exc:
        if held is not None:
            held.close()
        log.warning("CPU wake-up latency not held: %s: %s (the CPUs keep their idle states)", path,
                    exc.strerror or exc)
        return None
    log.info("CPU wake-up latency held at %d us (%s)", latency_us, path)
    return held


RT_PRIORITIES = range(1, 100)                   # Linux's SCHED_FIFO priorities


def rt_priority(text: str) -> int:
    """An argparse type: a SCHED_FIFO priority (1-99), or 0 for the ordinary class."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: a real-time priority is a whole number 1..99 "
                                         "(0: the ordinary class)") from None
    if value != 0 and value not in RT_PRIORITIES:
        raise argparse.ArgumentTypeError(f"{value}: a real-time priority is 1..99 (0: the ordinary class)")
    return value


def run_thread_real_time(priority: int) -> bool:
    """The calling thread in Linux's real-time class (SCHED_FIFO at ``priority``, 1-99):
    from then on it runs the moment it wakes, ahead of every thread of the ordinary
    class, until it sleeps again. Threads and processes it starts later begin in the
    ordinary class (SCHED_RESET_ON_FORK). It needs root, CAP_SYS_NICE or an
    RLIMIT_RTPRIO of at least ``priority`` (limits.conf's ``rtprio``); without it the
    thread stays as it was, the log says so, and the answer is False. The kernel's
    real-time throttling (sched_rt_runtime_us, 95 % of each second by default) keeps a
    thread that never sleeps from taking a CPU whole."""
    if priority not in RT_PRIORITIES:
        raise ValueError(f"real-time priority {priority}: must be 1..99")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK, os.sched_param(priority))
    except OSError as exc:
        log.warning("real-time priority %d not granted: %s (root, CAP_SYS_NICE or an rtprio limit needed; "
                    "the thread stays in the ordinary class)", priority, exc.strerror or exc)
        return False
    return True


def helper_options(args: argparse.Namespace) -> list[str]:
    """The common options of a helper process started by this one: the same fleet,
    settings, zenoh configuration and log level, connected where this process connects
    (or, with no --connect, to where it listens: it cannot listen there too)."""
    out = []
    for flag, value in (("--fleet", args.fleet), ("--config", args.config), ("--zenoh-config", args.zenoh_config),
                        ("--preset", args.preset), ("--log-level", args.log_level)):
        if value:
            out += [flag, value]
    for endpoint in args.connect or args.listen:
        out += ["--connect", endpoint]
    if args.mode in ("peer", "client"):
        out += ["--mode", args.mode]
    return out


@dataclass
class ProcessContext:
    kind: str
    ident: str
    args: argparse.Namespace
    settings: Settings
    stop: threading.Event = field(default_factory=threading.Event)

    @property
    def keys(self) -> Keys:
        return Keys(self.settings.fleet)

    def zenoh_options(self) -> ZenohOptions:
        a = self.args
        b = self.settings.bus
        return ZenohOptions(preset=a.preset, mode=a.mode, connect=tuple(a.connect),
                            listen=tuple(a.listen), config_file=a.zenoh_config, lease_ms=b.lease_ms,
                            user=b.user, password=read_password(b.password_file) if b.password_file else "",
                            tls_ca_file=b.tls_ca_file, tls_cert_file=b.tls_cert_file, tls_key_file=b.tls_key_file)

    def open_bus(self, wait_s: float | None = None, announce: bool = True) -> Bus | None:
        """Open the bus, waiting for the router (at most ``wait_s``, then LinkError);
        None if asked to stop meanwhile. ``announce``: declare the process's liveliness
        token at once (else the process calls ``announce`` when it is ready)."""
        conf = zenoh_config(self.zenoh_options())
        result: list = []
        opener = threading.Thread(target=lambda: result.append(_open(conf, self.settings.bus.queue_size)),
                                  name="zenoh-open", daemon=True)
        opener.start()
        waited = 0.0
        while opener.is_alive():
            if self.stop.wait(0.1):
                return None
            waited += 0.1
            if wait_s is not None and waited >= wait_s:
                raise LinkError(f"no zenoh router answered at {', '.join(self.args.connect) or DEFAULT_ROUTER} "
                                f"within {wait_s:g} s (is mc-router running?)")
            if abs(waited - 3.0) < 0.05:
                log.info("waiting for the zenoh router (%s)", ", ".join(self.args.connect) or "default")
        if isinstance(result[0], Exception):
            raise result[0]
        bus = result[0]
        if announce:
            self.announce(bus)
        return bus

    def announce(self, bus: Bus) -> None:
        """Declare this process's liveliness token, ``mc/<fleet>/alive/<kind>/<id>``."""
        bus.declare_token(self.keys.alive(self.kind, self.ident))

    def wait(self, seconds: float) -> bool:
        """Sleep up to ``seconds``; True when the process is asked to stop."""
        return self.stop.wait(seconds)


def _open(conf, queue_size: int):
    try:
        return Bus(conf, queue_size)
    except Exception as exc:       # zenoh raises its own ZError
        return LinkError(f"zenoh: {exc}")


def run_process(kind: str, ident: str, args: argparse.Namespace,
                body: Callable[[ProcessContext], int]) -> int:
    """Run ``body`` inside the shell and return the process's exit code."""
    logging.basicConfig(level=getattr(logging, args.log_level, logging.INFO),
                        format=f"%(asctime)s {kind}[{ident}] %(levelname)s %(name)s: %(message)s",
                        stream=sys.stderr)
    try:
        settings = load_settings(args.config, fleet=args.fleet)
        Keys(settings.fleet)
    except MulticoverError as exc:
        log.error("%s", exc)
        return 2
    ctx = ProcessContext(kind, ident, args, settings)
    _install_signals(ctx.stop)
    if args.duration is not None:
        timer = threading.Timer(args.duration, ctx.stop.set)
        timer.daemon = True
        timer.start()
    started = time.monotonic()
    try:
        return body(ctx)
    except MulticoverError as exc:
        log.error("%s", exc)
        return 2
    finally:
        log.debug("ran %.1f s", time.monotonic() - started)


def _install_signals(stop: threading.Event) -> None:
    def handler(signum, _frame):
        stop.set()
    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
