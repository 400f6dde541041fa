"""Durations of a repeated step (the control step, the MPC solve) in a fixed ring:
the agent's memory does not grow with the length of a mission."""
from __future__ import annotations

import numpy as np

RING = 1 << 16                   # about 55 min of 20 Hz steps


class StepTimes:
    def __init__(self, size: int = RING) -> None:
        self._ring = np.zeros(size)
        self.count = 0

    def add(self, seconds: float) -> None:
        self._ring[self.count % len(self._ring)] = seconds
        self.count += 1

    def summary_ms(self) -> tuple[float, float]:
        """Median and 99th percentile of the stored durations (ms)."""
        kept = self._kept_ms()
        return float(np.median(kept)), float(np.percentile(kept, 99))

    def to_doc(self) -> dict:
        """``{"median", "p99", "max"}`` in ms (summary.json's form), rounded to microseconds."""
        kept = self._kept_ms()
        if not len(kept):
            return {"median": None, "p99": None, "max": None}
        return {"median": round(float(np.median(kept)), 3), "p99": round(float(np.percentile(kept, 99)), 3),
                "max": round(float(kept.max()), 3)}

    def _kept_ms(self) -> np.ndarray:
        return self._ring[:min(self.count, len(self._ring))] * 1e3
