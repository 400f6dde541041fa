"""Simulator speed: the real-time factor of free-running physics (500 Hz, 2 and 8
vehicles; the compiled kernel alone and the whole world tick with autopilots and
telemetry), the downward-camera render time, and the MAVLink round trip
telemetry -> setpoint -> next telemetry over UDP against a raw UDP ping-pong.

Run: .venv/bin/python benchmarks/simulator.py
"""
from __future__ import annotations

import socket
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from ground_station.operations.launcher import free_port_offset  # noqa: E402
from protocol import px4  # noqa: E402
from protocol.downward_camera import DownwardCamera  # noqa: E402
from simulator.camera import GroundRenderer  # noqa: E402
from simulator.quadrotor import QuadParams, QuadState, Quadrotors  # noqa: E402
from simulator.sensors import NoiseSettings  # noqa: E402
from simulator.world import SimConfig, World  # noqa: E402


def physics_rtf(n: int, seconds: float = 60.0) -> float:
    q = Quadrotors(QuadParams(), QuadState.at_rest(np.zeros((n, 2))))
    q.step(0.002, np.zeros((n, 3)), np.zeros(n), np.ones(n, bool), 1)
    vel = np.tile([2.0, 1.0, -1.0], (n, 1))
    t0 = time.perf_counter()
    for _ in range(int(seconds / 0.05)):
        q.step(0.002, vel, np.zeros(n), np.ones(n, bool), 25)
    return seconds / (time.perf_counter() - t0)


def world_rtf(n: int, seconds: float = 30.0) -> float:
    cfg = SimConfig(start_ne=tuple((0.0, 10.0 * i) for i in range(n)), port_offset=free_port_offset(n),
                    gcs_link=False, noise=NoiseSettings())
    w = World(cfg)
    t0 = time.perf_counter()
    for _ in range(int(seconds / cfg.tick_s)):
        w.step(cfg.tick_s / 5, 5)
    rtf = seconds / (time.perf_counter() - t0)
    w.close()
    return rtf


def render_ms(frames: int = 200) -> tuple[float, float]:
    r = GroundRenderer(DownwardCamera())
    rng = np.random.default_rng(0)
    ts = []
    for _ in range(frames):
        pos = np.array([*rng.uniform(-500, 500, 2), -50.0])
        t0 = time.perf_counter()
        r.render(pos, np.radians(rng.uniform(-5, 5, 3)))
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts) * 1e3), float(np.percentile(ts, 99) * 1e3)


def mavlink_round_trip(samples: int = 2000) -> np.ndarray:
    from uav_agent.autopilot_client import AutopilotClient
    off = free_port_offset(1)
    cfg = SimConfig(start_ne=((0.0, 0.0),), port_offset=off, gcs_link=False, lockstep=True)
    world = World(cfg)
    stop = threading.Event()
    th = threading.Thread(target=world.run, args=(stop,), daemon=True)
    th.start()
    c = AutopilotClient(f"udpin:127.0.0.1:{px4.offboard_port(0, off)}", 1)
    c.wait_heartbeat(10)
    times, last = [], None
    while len(times) < samples + 50:
        msg = c.poll(1.0)
        if msg is None or msg.get_type() != "LOCAL_POSITION_NED":
            continue
        now = time.perf_counter()
        if last is not None:
            times.append(now - last)
        c.send_velocity(c.position.t_s, 0, 0, 0, 0)
        last = time.perf_counter()
    stop.set()
    th.join(2)
    world.close()
    return np.array(times[50:]) * 1e6


def udp_ping_pong(samples: int = 2000) -> np.ndarray:
    a, b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM), socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    a.bind(("127.0.0.1", 0))
    b.bind(("127.0.0.1", 0))
    def echo():
        for _ in range(samples):
            data, addr = b.recvfrom(2048)
            b.sendto(data, addr)
    threading.Thread(target=echo, daemon=True).start()
    out = []
    for _ in range(samples):
        t0 = time.perf_counter()
        a.sendto(b"x" * 60, b.getsockname())
        a.recvfrom(2048)
        out.append(time.perf_counter() - t0)
    return np.array(out) * 1e6


def main() -> None:
    for n in (2, 8):
        print(f"physics kernel, {n} vehicles at 500 Hz: {physics_rtf(n):8.0f}x real time")
        print(f"whole world tick (autopilots, sensors, telemetry), {n} vehicles: {world_rtf(n):6.0f}x real time "
              f"(target >= 50x for 2)")
    med, p99 = render_ms()
    print(f"downward camera 640x480 render: median {med:.2f} ms, p99 {p99:.2f} ms (target <= 5 ms)")
    rt, udp = mavlink_round_trip(), udp_ping_pong()
    print(f"MAVLink telemetry -> setpoint -> next telemetry (lockstep, one period): median {np.median(rt):.0f} us, "
          f"p99 {np.percentile(rt, 99):.0f} us; raw UDP ping-pong baseline median {np.median(udp):.0f} us "
          f"(ratio {np.median(rt) / np.median(udp):.1f})")


if __name__ == "__main__":
    main()
