"""A lossy, slow point-to-point IP link between this network namespace and another,
emulated in user space (for kernels without tc netem): two TUN devices, one moved
into the other namespace, every IP packet between them delayed and dropped at random.

    python tests/link_emulator.py NAMESPACE SUBNET_PREFIX --delay-ms 100 --loss 0.05

Prints ``ready HERE_IP THERE_IP`` once the link is up; runs until SIGTERM; SIGUSR1
cuts the link (every packet dropped), SIGUSR2 restores it. Needs root.
"""
from __future__ import annotations

import argparse
import fcntl
import heapq
import os
import random
import select
import signal
import struct
import subprocess
import sys
import time

TUNSETIFF, IFF_TUN, IFF_NO_PI = 0x400454CA, 0x0001, 0x1000


def open_tun(name: str) -> int:
    fd = os.open("/dev/net/tun", os.O_RDWR | os.O_NONBLOCK)
    fcntl.ioctl(fd, TUNSETIFF, struct.pack("16sH", name.encode(), IFF_TUN | IFF_NO_PI))
    return fd


def ip(*args: str, netns: str | None = None) -> None:
    cmd = ["ip", *(["netns", "exec", netns, "ip"] if netns else []), *args]
    subprocess.run(cmd, check=True, capture_output=True, timeout=10)


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("netns")
    p.add_argument("prefix", help="the first three octets of the link's addresses, e.g. 10.78.3")
    p.add_argument("--delay-ms", type=float, default=100.0, help="one way")
    p.add_argument("--loss", type=float, default=0.05, help="probability of dropping each packet, each way")
    p.add_argument("--seed", type=int, default=1)
    a = p.parse_args()
    here, there = f"mcla{os.getpid()}"[:15], f"mclb{os.getpid()}"[:15]
    fa, fb = open_tun(here), open_tun(there)
    peer = {fa: fb, fb: fa}
    ip("link", "set", there, "netns", a.netns)
    ip("addr", "add", f"{a.prefix}.1", "peer", f"{a.prefix}.2", "dev", here)
    ip("link", "set", here, "up")
    ip("addr", "add", f"{a.prefix}.2", "peer", f"{a.prefix}.1", "dev", there, netns=a.netns)
    ip("link", "set", there, "up", netns=a.netns)
    state = {"cut": False, "stop": False}
    signal.signal(signal.SIGUSR1, lambda *_: state.update(cut=True))
    signal.signal(signal.SIGUSR2, lambda *_: state.update(cut=False))
    signal.signal(signal.SIGTERM, lambda *_: state.update(stop=True))
    print(f"ready {a.prefix}.1 {a.prefix}.2", flush=True)
    rng, delay = random.Random(a.seed), a.delay_ms / 1000.0
    queue: list[tuple[float, int, int, bytes]] = []
    counter = 0
    while not state["stop"]:
        timeout = max(0.0, queue[0][0] - time.monotonic()) if queue else 0.2
        try:
            ready, _, _ = select.select(list(peer), [], [], timeout)
        except InterruptedError:
            continue
        now = time.monotonic()
        for fd in ready:
            while True:
                try:
                    packet = os.read(fd, 65535)
                except (BlockingIOError, InterruptedError):
                    break
                if not state["cut"] and rng.random() >= a.loss:
                    counter += 1
                    heapq.heappush(queue, (now + delay, counter, peer[fd], packet))
        while queue and queue[0][0] <= time.monotonic():
            _, _, fd, packet = heapq.heappop(queue)
            try:
                os.write(fd, packet)
            except OSError:
                pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
