"""Host gaps: how often a thread that never sleeps is kept from running anyway.

On each CPU in turn (the process pinned to it), a loop reads the clock for
``--seconds`` and counts the gaps between two readings longer than 0.5, 1, 2 and 5 ms.
Run on an otherwise idle machine, nothing in it competes for the CPU: a gap is time
the CPU itself was taken away (a virtual machine's vCPU descheduled by its host,
firmware, interrupts). Against the control step's budget: the share of 2 ms steps
that a gap over 1 ms would fall into (the rate of such gaps times 2 ms), as a ratio
to the 1 % of steps above a p99. A ratio near 1 or more: the host alone can set the
step's p99 on this machine, whatever the step does.

Run: .venv/bin/python benchmarks/host_gaps.py [--seconds 20]
"""
from __future__ import annotations

import argparse
import os
import time

THRESHOLDS_MS = (0.5, 1.0, 2.0, 5.0)
STEP_MS = 2.0


def gaps_on(cpu: int, seconds: float) -> tuple[list[int], float, int]:
    """Gaps over each threshold, the worst gap (ms) and the loop's readings, on ``cpu``."""
    os.sched_setaffinity(0, {cpu})
    limits = [int(t * 1e6) for t in THRESHOLDS_MS]
    counts, worst, n = [0] * len(limits), 0, 0
    clock = time.perf_counter_ns
    start = prev = clock()
    end = start + int(seconds * 1e9)
    while prev < end:
        now = clock()
        gap = now - prev
        prev = now
        n += 1
        if gap > limits[0]:
            worst = max(worst, gap)
            for k, limit in enumerate(limits):
                if gap > limit:
                    counts[k] += 1
    return counts, worst / 1e6, n


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=20.0, help="per CPU")
    args = p.parse_args()
    cpus = sorted(os.sched_getaffinity(0))
    for cpu in cpus:
        counts, worst_ms, n = gaps_on(cpu, args.seconds)
        per_s = counts[1] / args.seconds
        share = per_s * STEP_MS / 1e3
        print(f"cpu {cpu}: {n / args.seconds / 1e6:.1f} M readings/s; gaps over "
              + ", ".join(f"{t:g} ms: {c}" for t, c in zip(THRESHOLDS_MS, counts))
              + f"; worst {worst_ms:.2f} ms")
        print(f"  gaps over 1 ms {per_s:.2f}/s: {100 * share:.2f} % of {STEP_MS:g} ms steps would meet one, "
              f"{share / 0.01:.2f}x the 1 % above a p99")
    os.sched_setaffinity(0, set(cpus))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
