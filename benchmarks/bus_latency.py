"""Round trip of a 50x6 predicted trajectory between two processes: through the
project's bus layer (encode, zenoh, decode, handler thread) against raw zenoh with
the same bytes, peer-to-peer and through mc-router.

Run: .venv/bin/python benchmarks/bus_latency.py [--n 3000]
"""
from __future__ import annotations

import argparse
import multiprocessing as mp
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ground_station.operations.launcher import free_tcp_port  # noqa: E402
from protocol import codec  # noqa: E402
from protocol.bus import Bus, ZenohOptions, zenoh_config  # noqa: E402
from protocol.messages import PredictedTrajectory  # noqa: E402


def opts(role: str, topology: str, port: int) -> ZenohOptions:
    ep = f"tcp/127.0.0.1:{port}"
    if topology == "router":
        return ZenohOptions(connect=(ep,))
    return ZenohOptions(mode="peer", listen=(ep,)) if role == "echo" else ZenohOptions(mode="peer", connect=(ep,))


def echo(layer: str, topology: str, port: int, ready) -> None:
    bus = Bus(zenoh_config(opts("echo", topology, port)))
    if layer != "raw":
        pub = bus.publisher("bench/pong", PredictedTrajectory)
        bus.subscribe("bench/ping", PredictedTrajectory, pub.put, inline=layer == "inline")
    else:
        raw_pub = bus.session.declare_publisher("bench/pong")
        bus.session.declare_subscriber("bench/ping", lambda s: raw_pub.put(s.payload.to_bytes()))
    ready.set()
    time.sleep(3600)


def measure(layer: str, topology: str, n: int) -> np.ndarray:
    port = free_tcp_port()
    router = None
    if topology == "router":
        router = subprocess.Popen([str(Path(sys.executable).with_name("mc-router")), "--listen",
                                   f"tcp/127.0.0.1:{port}"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ctx = mp.get_context("spawn")
    ready = ctx.Event()
    proc = ctx.Process(target=echo, args=(layer, topology, port, ready), daemon=True)
    proc.start()
    ready.wait(20)
    bus = Bus(zenoh_config(opts("ping", topology, port)))
    got = threading.Event()
    msg = PredictedTrajectory(uav_id=1, t0_s=0.0, dt_s=0.05, step=0, down_m=-50.0, yaw_deg=0.0,
                              states=np.random.default_rng(0).standard_normal((50, 6)), formation=np.zeros((50, 3)))
    if layer != "raw":
        pub = bus.publisher("bench/ping", PredictedTrajectory)
        bus.subscribe("bench/pong", PredictedTrajectory, lambda m: got.set(), inline=layer == "inline")
        send = lambda: pub.put(msg)
    else:
        raw = codec.encode(msg)
        raw_pub = bus.session.declare_publisher("bench/ping")
        bus.session.declare_subscriber("bench/pong", lambda s: (s.payload.to_bytes(), got.set()))
        send = lambda: raw_pub.put(raw)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline:                 # until the route is up
        got.clear()
        send()
        if got.wait(0.2):
            break
    rtts = []
    for _ in range(n + 100):
        got.clear()
        t0 = time.perf_counter()
        send()
        if not got.wait(1.0):
            continue
        rtts.append(time.perf_counter() - t0)
    bus.close()
    proc.kill()
    if router:
        router.terminate()
        router.wait(5)
    return np.array(rtts[100:]) * 1e6


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=3000)
    args = p.parse_args()
    print(f"round trips of a 50x6 prediction ({len(codec.encode(PredictedTrajectory(uav_id=1, t0_s=0.0, dt_s=0.05, step=0, down_m=0.0, yaw_deg=0.0, states=np.zeros((50, 6)), formation=np.zeros((50, 3)))))} bytes), n = {args.n}")
    print("layers: raw = zenoh bytes; inline = typed decode in zenoh's callback; "
          "project = typed, handler on the bus thread")
    print(f"{'topology':10s} {'layer':8s} {'median us':>10s} {'p99 us':>10s}")
    for topology in ("peer", "router"):
        res = {layer: measure(layer, topology, args.n) for layer in ("raw", "inline", "project")}
        for layer, r in res.items():
            print(f"{topology:10s} {layer:8s} {np.median(r):10.1f} {np.percentile(r, 99):10.1f}")
        for layer in ("inline", "project"):
            added = np.median(res[layer]) - np.median(res["raw"])
            print(f"{topology:10s} {layer} layer adds {added:.1f} us to the median round trip "
                  f"(ratio {np.median(res[layer]) / np.median(res['raw']):.2f}; target <= 50 us)")


if __name__ == "__main__":
    main()
