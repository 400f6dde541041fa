"""Shared fixtures: processes on free ports in their own process groups, always
cleaned up."""
from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
import weakref
from pathlib import Path

import pytest

from ground_station.operations.launcher import Stack, free_tcp_port
from protocol.bus import Bus, ZenohOptions, zenoh_config

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"
BIN = Path(sys.executable).parent


TIERS = ("unit", "process", "mission", "network")


def pytest_collection_modifyitems(config, items):
    """Every test belongs to exactly one tier (pyproject.toml: markers). Under
    ``pytest -n 2 --dist loadgroup`` (make test) the mission tier is one group and the
    network tier another, so each worker starts with one and runs it in order, and both
    take the rest one test at a time. At most one lockstep mission flies at a time: two
    side by side starve each other's vision and control on two cores (a fly-through's
    team 0.10 m/s apart at a pass, its bound 0.1), and two beside the network tier's
    real-time missions starve theirs (the lossy link's relative error went from
    0.07-0.09 m rms alone to 0.15 m); one does not."""
    for item in items:
        tiers = [t for t in TIERS if item.get_closest_marker(t)]
        if len(tiers) != 1:
            raise pytest.UsageError(f"{item.nodeid}: needs exactly one tier marker of {', '.join(TIERS)}, "
                                    f"has {tiers or 'none'}")
        if tiers[0] in ("network", "mission"):
            item.add_marker(pytest.mark.xdist_group(tiers[0]))


@pytest.fixture(autouse=True)
def _buses_closed(monkeypatch):
    """Every zenoh session a test opens in this process is closed after it, passed or
    failed: one left open keeps the test process from exiting (zenoh's threads)."""
    opened: weakref.WeakSet = weakref.WeakSet()
    original = Bus.__init__

    def tracked(self, *args, **kwargs):
        original(self, *args, **kwargs)
        opened.add(self)
    monkeypatch.setattr(Bus, "__init__", tracked)
    yield
    for bus in list(opened):
        with contextlib.suppress(Exception):
            bus.close()


def exe(name: str) -> str:
    return str(BIN / name)


@pytest.fixture
def stack(tmp_path):
    s = Stack(tmp_path / "run", fleet=f"t{os.getpid()}x{free_tcp_port()}", log_level="INFO")
    yield s
    s.stop(timeout_s=3.0)


@pytest.fixture
def router(stack):
    stack.start_router()
    yield stack


@pytest.fixture
def bus(router):
    b = Bus(zenoh_config(ZenohOptions(connect=(router.endpoint,))))
    yield b
    b.close()


def succeeds(fn) -> bool:
    """Whether ``fn()`` returns without raising (for wait_for on an action that may fail at first)."""
    try:
        fn()
        return True
    except Exception:
        return False


def wait_for(predicate, timeout_s: float, step_s: float = 0.05) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step_s)
    return predicate()


def read_until(proc: subprocess.Popen, text: str, timeout_s: float) -> str:
    """What ``proc`` wrote to its stdout until a line holding ``text`` (or the timeout,
    or its end)."""
    import select
    out, t_end = b"", time.monotonic() + timeout_s
    while text.encode() not in out and time.monotonic() < t_end:
        ready, _, _ = select.select([proc.stdout], [], [], max(0.0, t_end - time.monotonic()))
        chunk = os.read(proc.stdout.fileno(), 4096) if ready else b""
        if ready and not chunk:
            break
        out += chunk
    return out.decode(errors="replace")


@pytest.fixture
def popen():
    """Start a process in its own group; every one is killed at teardown."""
    procs: list[subprocess.Popen] = []

    def start(args, **kw):
        p = subprocess.Popen(args, start_new_session=True, stdout=kw.pop("stdout", subprocess.PIPE),
                             stderr=subprocess.STDOUT, stdin=kw.pop("stdin", subprocess.DEVNULL), **kw)
        procs.append(p)
        return p
    yield start
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        p.wait(5)


@contextlib.contextmanager
def agent_side_mavlink():
    """An agent's AutopilotClient on a free port and a MAVLink sender posing as its
    autopilot (system 1); both closed afterwards."""
    import socket

    from pymavlink.dialects.v20 import common as mavlink2

    from uav_agent.autopilot_client import AutopilotClient
    port = free_tcp_port()
    client = AutopilotClient(f"udpin:127.0.0.1:{port}", 1)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    class Out:
        def write(self, buf):
            sock.sendto(buf, ("127.0.0.1", port))
    try:
        yield client, mavlink2.MAVLink(Out(), srcSystem=1, srcComponent=1), lambda raw: sock.sendto(
            raw, ("127.0.0.1", port))
    finally:
        sock.close()
        client.close()
