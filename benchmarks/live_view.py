"""The live view's three figures:

1. push rate: frames a page receives per second;
2. latency from a state on the bus to the page (p50, p95), against the bus alone
   (the same states to a plain subscriber in this process): a stand-in fleet publishes
   UavState with the wall clock as its time, the page notes when each arrives;
3. the agents' control step during a real-time mission (mc-demo --ui, one building),
   with no page and with five pages open in headless Chromium (niced: an operator's
   browser does not run on the vehicles' CPUs).

Needs Debian's chromium (apt-get install chromium).
Run: .venv/bin/python benchmarks/live_view.py [--seconds 20] [--pages 5] [--skip-mission]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from ground_station.operations.launcher import free_tcp_port  # noqa: E402
from protocol.bus import Bus, ZenohOptions, zenoh_config  # noqa: E402
from protocol.keys import Keys  # noqa: E402
from protocol.messages import Localization, Phase, UavState  # noqa: E402

BIN = Path(sys.executable).parent
PROBE = "window.mcLatencies = []; window.mcFrames = 0;"
SCENE = ROOT / "tests" / "data" / "one_building.yaml"


def _state(uav: int, k: int) -> UavState:
    return UavState(uav_id=uav, t_s=time.time(), north_m=0.1 * k, east_m=5.0 * uav, down_m=-20.0, vn_m_s=2.0,
                    ve_m_s=0.0, vd_m_s=0.0, yaw_deg=0.0, step=0, phase=Phase.TRANSIT, pose_error_m=0.1,
                    localization=Localization.GNSS, battery_pct=90.0)


def _fleet(bus: Bus, keys: Keys, stop: threading.Event, rate_hz: float = 20.0) -> None:
    pubs = {u: bus.publisher(keys.state(u), UavState) for u in (1, 2)}
    k = 0
    while not stop.wait(1.0 / rate_hz):
        k += 1
        for u, pub in pubs.items():
            pub.put(_state(u, k))


def _browser(pages: int):
    from browser import FLAGS, need_chromium
    from playwright.sync_api import sync_playwright
    pw = sync_playwright().start()
    profile = tempfile.mkdtemp(prefix="mc-bench-")
    ctx = pw.chromium.launch_persistent_context(profile, executable_path=need_chromium(), headless=True, args=FLAGS)
    ctx.add_init_script(PROBE)
    return pw, ctx, [ctx.new_page() for _ in range(pages)]


def _open(page, url: str, tries: int) -> None:
    """Open the page once its server answers (it starts with the processes)."""
    for _ in range(tries):
        try:
            page.goto(url, timeout=3000)
            return
        except Exception:
            time.sleep(0.5)
    raise RuntimeError(f"{url}: no answer after {tries} tries")


def latency(seconds: float) -> dict:
    port, http = free_tcp_port(), free_tcp_port()
    fleet = f"bench{os.getpid()}"
    endpoint = f"tcp/127.0.0.1:{port}"
    procs = [subprocess.Popen([str(BIN / "mc-router"), "--listen", endpoint], stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, start_new_session=True)]
    data = tempfile.mkdtemp(prefix="mc-bench-gs-")
    procs.append(subprocess.Popen([str(BIN / "mc-gs"), "serve", "--data", data, "--http", f"127.0.0.1:{http}",
                                   "--connect", endpoint, "--fleet", fleet], stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL, start_new_session=True))
    bus = Bus(zenoh_config(ZenohOptions(connect=(endpoint,))))
    keys = Keys(fleet)
    direct: list[float] = []
    bus.subscribe(keys.state("*"), UavState, lambda s: direct.append(time.time() - s.t_s))
    stop = threading.Event()
    threading.Thread(target=_fleet, args=(bus, keys, stop), daemon=True).start()
    pw, ctx, (page,) = _browser(1)
    try:
        _open(page, f"http://127.0.0.1:{http}/", 60)
        page.wait_for_selector('[data-link="ok"]', timeout=20_000)
        page.evaluate("() => { window.mcLatencies = []; window.mcFrames = 0; }")
        direct.clear()
        time.sleep(seconds)
        page_lat = np.array(page.evaluate("() => window.mcLatencies"))
        frames = page.evaluate("() => window.mcFrames")
    finally:
        stop.set()
        ctx.close()
        pw.stop()
        bus.close()
        for p in procs:
            p.terminate()
            p.wait(10)
    bus_lat = np.array(direct)
    return {"frames_per_s": frames / seconds, "page_p50_ms": 1e3 * np.percentile(page_lat, 50),
            "page_p95_ms": 1e3 * np.percentile(page_lat, 95), "bus_p50_ms": 1e3 * np.percentile(bus_lat, 50),
            "bus_p95_ms": 1e3 * np.percentile(bus_lat, 95), "samples": len(page_lat)}


def mission(pages: int) -> dict:
    """One real-time mission with the live view and ``pages`` pages open; its control step."""
    out = Path(tempfile.mkdtemp(prefix="mc-bench-run-"))
    http = free_tcp_port()
    demo = subprocess.Popen([str(BIN / "mc-demo"), "--scene", str(SCENE), "--out", str(out), "--speed", "1",
                             "--capture-images", "off", "--gnss-error", "off", "--ui", "--http", f"127.0.0.1:{http}",
                             "--fleet", f"bench{os.getpid()}p{pages}"], stdout=subprocess.PIPE, text=True,
                            start_new_session=True)
    pw = ctx = None
    try:
        if pages:
            pw, ctx, opened = _browser(pages)
            subprocess.run(["renice", "-n", "19", "-p", str(_chromium_pids())], capture_output=True)
            for page in opened:
                _open(page, f"http://127.0.0.1:{http}/", 120)
        demo.wait(600)
    finally:
        if ctx is not None:
            ctx.close()
            pw.stop()
        if demo.poll() is None:
            demo.kill()
    summary = json.loads((out / "summary.json").read_text())
    steps = summary["control_step_ms"]
    return {"median_ms": max(s["median"] for s in steps.values()), "p99_ms": max(s["p99"] for s in steps.values()),
            "mission_s": summary["mission_time_s"]}


def _chromium_pids() -> str:
    r = subprocess.run(["pgrep", "-d", " ", "-f", "chromium"], capture_output=True, text=True)
    return r.stdout.strip() or "0"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--pages", type=int, default=5)
    ap.add_argument("--skip-mission", action="store_true")
    args = ap.parse_args()
    r = latency(args.seconds)
    print(f"push: {r['frames_per_s']:.1f} frames/s to the page (target >= 5)")
    print(f"bus -> page: p50 {r['page_p50_ms']:.0f} ms, p95 {r['page_p95_ms']:.0f} ms over {r['samples']} states "
          f"(target p95 <= 250 ms); bus alone p50 {r['bus_p50_ms']:.1f} ms, p95 {r['bus_p95_ms']:.1f} ms; "
          f"ratio p95 {r['page_p95_ms'] / max(r['bus_p95_ms'], 1e-3):.0f}x")
    if args.skip_mission:
        return 0
    none = mission(0)
    some = mission(args.pages)
    print(f"control step, no page: median {none['median_ms']:.2f} ms, p99 {none['p99_ms']:.2f} ms "
          f"({none['mission_s']:.0f} s mission)")
    print(f"control step, {args.pages} pages: median {some['median_ms']:.2f} ms, p99 {some['p99_ms']:.2f} ms; "
          f"ratio median {some['median_ms'] / none['median_ms']:.2f}, p99 {some['p99_ms'] / none['p99_ms']:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
