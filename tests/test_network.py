"""The router on the far side of an emulated radio link: its own network namespace,
reached over a veth pair or over a link with delay and loss, as a separate host. The agents, the
simulator and the ground station reach it only across that link (MAVLink stays on
each agent's host, as it would on the vehicle). Needs root (ip netns, TUN devices);
skipped with the reason otherwise."""
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import DATA, succeeds, wait_for
from test_faults import finish_after_outage

from ground_station.operations.launcher import Stack, free_tcp_port
from ground_station.operations.commands import GroundStation, new_mission_id
from ground_station.planning.planner import make_plan
from ground_station.reports.run_report import summarize
from protocol.bus import Bus, ZenohOptions, zenoh_config
from protocol.keys import Keys
from protocol.messages import MissionEvent
from protocol.scene import load_scene

pytestmark = pytest.mark.network

SCENE = str(DATA / "one_building.yaml")


def _run(*cmd: str) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=10)


def _veth(ns: str, n: int):
    """A veth pair, 10.77.<n>.1 here and .2 in ``ns``; (router address, cut/restore, cleanup)."""
    here, there = f"mch{os.getpid()}"[:15], f"mct{os.getpid()}"[:15]
    for cmd in (["ip", "link", "add", here, "type", "veth", "peer", "name", there],
                ["ip", "link", "set", there, "netns", ns],
                ["ip", "addr", "add", f"10.77.{n}.1/30", "dev", here], ["ip", "link", "set", here, "up"],
                ["ip", "netns", "exec", ns, "ip", "addr", "add", f"10.77.{n}.2/30", "dev", there],
                ["ip", "netns", "exec", ns, "ip", "link", "set", there, "up"]):
        r = _run(*cmd)
        if r.returncode != 0:
            _run("ip", "link", "del", here)
            pytest.skip(f"{' '.join(cmd)}: {r.stderr.strip()}")
    return (f"10.77.{n}.2", lambda up: _run("ip", "link", "set", here, "up" if up else "down"),
            lambda: _run("ip", "link", "del", here))


def _emulated(ns: str, n: int):
    """tests/link_emulator.py: 100 ms delay and 5 % loss each way on every IP packet."""
    proc = subprocess.Popen([sys.executable, str(Path(__file__).with_name("link_emulator.py")), ns, f"10.78.{n}",
                             "--delay-ms", "100", "--loss", "0.05"], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    line = proc.stdout.readline().split()
    if line[:1] != ["ready"]:
        proc.kill()
        pytest.skip(f"the link emulator did not start (exit {proc.wait(5)})")

    def cleanup():
        proc.terminate()
        proc.wait(5)
    return line[2], lambda up: proc.send_signal(signal.SIGUSR2 if up else signal.SIGUSR1), cleanup


@pytest.fixture
def radio_link(request):
    """A namespace holding the router's end of the link: a plain veth pair, or (the
    parameter) a link with 100 ms delay and 5 % loss each way, emulated in user space
    on TUN devices (the kernel need not have tc netem). Yields (namespace, router
    address, a function that cuts or restores the link, whether it is the lossy one)."""
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root")
    n = os.getpid() % 250 + 1
    ns = f"mcnet{os.getpid()}"
    if _run("ip", "netns", "add", ns).returncode != 0:
        pytest.skip("cannot create a network namespace here")
    cleanup = None
    try:
        _run("ip", "netns", "exec", ns, "ip", "link", "set", "lo", "up")
        lossy = bool(getattr(request, "param", False))
        router_ip, link, cleanup = (_emulated if lossy else _veth)(ns, n)
        yield ns, router_ip, link, lossy
    finally:
        if cleanup is not None:
            cleanup()
        _run("ip", "netns", "del", ns)


@pytest.mark.timeout(600)
@pytest.mark.parametrize("radio_link", [False, True], ids=["plain-link", "delay-100ms-loss-5pct"], indirect=True)
def test_a_mission_across_the_link_completes_and_survives_a_cut(tmp_path, radio_link):
    ns, router_ip, link, lossy = radio_link
    config = tmp_path / "radio.yaml"
    config.write_text("bus:\n  lease_ms: 3000\ncontrol:\n  stale_prediction_periods: 20\n")
    stack = Stack(tmp_path / "run", fleet=f"net{os.getpid()}", config_file=str(config), router_host=router_ip,
                  router_port=free_tcp_port(), router_netns=ns, log_level="INFO")
    bus = None
    try:
        stack.start_router()
        speed = "1" if lossy else "2"                 # the emulated link's delays are wall time
        stack.start_sim(SCENE, ["--no-capture-images", "--speed", speed])
        stack.start_agent(1, "leader")
        stack.start_agent(2, "follower")
        bus = Bus(zenoh_config(ZenohOptions(preset="multi-host", connect=(stack.endpoint,))))
        plan = make_plan(load_scene(SCENE))
        (stack.out_dir / "plan.json").write_text(plan.to_json())
        gs = GroundStation(bus, Keys(stack.fleet))
        events: list[MissionEvent] = []
        done = threading.Event()
        gs.follow(lambda e: (events.append(e), e.kind == "mission_complete" and done.set()))
        mission = new_mission_id(plan)
        assert wait_for(lambda: succeeds(lambda: gs.upload(plan, mission, timeout_s=5.0)), 90.0, 1.0)
        gs.command("start", mission, [1, 2], timeout_s=5.0)
        assert wait_for(lambda: any(e.kind == "capture" and e.uav_id == 1 for e in events), 200.0, 0.5)
        time.sleep(2.0)
        link(False)                                   # the radio link is cut for 10 s (the lease is 3 s)
        time.sleep(10.0)
        link(True)
        finish_after_outage(stack, gs, plan, done, 400.0)   # slow: every lost packet stalls the stream
        summary, verdicts = summarize(stack.out_dir, gnss_error=True)
        assert summary["captures_within_tolerance"] == summary["constellations"], \
            [(v.constellation, v.problems) for v in verdicts if not v.ok]
        # relative localization on (the default): the relative position flown on while holding, by truth
        # (measured: 0.04-0.06 m rms on the plain link, 0.066-0.086 m over the lossy one alone; the
        # lossy one's real-time vision is starved by lockstep missions beside it: 0.15 m beside two)
        bound_m = 0.15 if lossy else 0.10
        assert summary["relloc_fused_error_m"]["holding"]["rms"] <= bound_m, summary["relloc_fused_error_m"]
    finally:
        if bus is not None:
            bus.close()
        stack.stop(timeout_s=3.0)
