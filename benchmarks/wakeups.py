"""Wake-ups on the same tick: what co-hosted agents cost each other by scheduling alone.

N processes (default 8, as the load benchmark's agents), each in a session of its own
(as the launcher starts them), wake on the same 50 ms tick and do a fixed amount of CPU
work (default 1.2 ms, about an agent's step); each times its work from the wake-up.
Beside it, in the same run, one such process alone, and the N processes woken in pairs
on phases spread over the tick (as the simulator streams each fleet's vehicles).
Prints the median, p99 and max of each and the ratios of the p99s.

Run: .venv/bin/python benchmarks/wakeups.py [--processes 8] [--work-ms 1.2] [--ticks 300]
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

import numpy as np

TICK_S = 0.05


def worker(start: float, ticks: int, work_s: float) -> None:
    durations = []
    for k in range(ticks):
        time.sleep(max(0.0, start + k * TICK_S - time.time()))
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < work_s:
            pass
        durations.append(time.perf_counter() - t0)
    print(json.dumps(durations))


def run(processes: int, ticks: int, work_s: float, phases: int = 1) -> np.ndarray:
    """Every process's work durations (ms); process k wakes on phase k * phases // processes."""
    start = time.time() + 1.0
    offsets = [TICK_S * (k * phases // processes) / phases for k in range(processes)]
    procs = [subprocess.Popen([sys.executable, __file__, "--worker", str(start + off), "--ticks", str(ticks),
                               "--work-ms", str(work_s * 1e3)], stdout=subprocess.PIPE, start_new_session=True)
             for off in offsets]
    return np.concatenate([json.loads(p.communicate(timeout=ticks * TICK_S + 30)[0]) for p in procs]) * 1e3


def summary(ms: np.ndarray) -> str:
    return f"median {np.median(ms):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms, max {ms.max():.2f} ms"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--processes", type=int, default=8)
    p.add_argument("--work-ms", type=float, default=1.2)
    p.add_argument("--ticks", type=int, default=300)
    p.add_argument("--worker", type=float, help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.worker is not None:
        worker(a.worker, a.ticks, a.work_ms * 1e-3)
        return
    alone = run(1, a.ticks, a.work_ms * 1e-3)
    together = run(a.processes, a.ticks, a.work_ms * 1e-3)
    phased = run(a.processes, a.ticks, a.work_ms * 1e-3, phases=max(a.processes // 2, 1))
    p99 = lambda ms: np.percentile(ms, 99)
    print(f"1 process: {summary(alone)}")
    print(f"{a.processes} processes on the same tick: {summary(together)}  (ratio p99 {p99(together) / p99(alone):.2f})")
    print(f"{a.processes} processes, two per phase: {summary(phased)}  (ratio p99 {p99(phased) / p99(alone):.2f})")


if __name__ == "__main__":
    main()
