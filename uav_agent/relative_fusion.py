"""The follower's relative position to the leader, filtered.

A Kalman filter on r = follower minus leader (north, east): it moves with the two
velocity estimates (own from the autopilot, the leader's from its shared state),
and each relative fix corrects it. GNSS biases never enter, so the formation is as
precise as the fixes averaged over the filter's memory. A fix arrives late (image
processing, transport); its innovation is taken against the filter's own value at
the fix's time and applied now, which is exact for this additive model. Fixes far
outside the filter's uncertainty are rejected (gate); a run of rejections means the
filter is wrong, not the fixes. The filter (re)starts only from fixes that agree
with each other (``acquire_fixes`` of them), at the start, after such a run, and
after a gap that left it too unsure to fly on: one wrong fix is never believed alone.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

CHI2_GATE_2DOF = 11.8           # 99.7 %
_I2 = np.eye(2)


@dataclass(frozen=True)
class FusionSettings:
    fix_sigma_m: float = 0.25
    velocity_sigma_m_s: float = 0.05      # of the relative velocity, per axis
    degraded_after_s: float = 2.0
    fallback_after_s: float = 30.0
    restart_after_rejections: int = 8
    height_window: int = 40                # fixes whose median height difference (and bias) is taken
    height_gate_m: float = 3.0             # a fix's height difference against the altitude estimates'
    bridge_s: float = 0.5                  # a longer gap in the leader's data is not extrapolated over
    gap_sigma_m_s: float = 1.0             # the relative motion's uncertainty over such a gap, per axis
    max_sigma_m: float = 0.3               # a larger uncertainty is degraded, whatever the fixes' age
    usable_sigma_m: float = 1.0            # a larger one is not flown on (gnss): the filter acquires again
    acquire_fixes: int = 3                 # consecutive fixes that (re)start the filter if they agree ...
    acquire_spread_m: float = 0.5          # ... each this close to their median (after the relative motion)


def horizontal_fix(rel_ned_m: np.ndarray, down_m: float) -> np.ndarray:
    """A fix's horizontal part with its vertical replaced by ``down_m`` (a filtered
    height difference): a fix's own vertical component is noisy (about 0.6 m at small
    baselines) and, through the range it must add up to, would shorten or lengthen
    the horizontal part; the range and the horizontal direction are kept."""
    rel = np.asarray(rel_ned_m, float)
    horizontal = float(np.hypot(rel[0], rel[1]))
    if horizontal < 1e-9:
        return rel[:2].copy()
    length = math.sqrt(max(float(rel @ rel) - down_m ** 2, 0.0))
    return rel[:2] * (length / horizontal)


class RelativeFilter:
    def __init__(self, cfg: FusionSettings = FusionSettings()) -> None:
        self.cfg = cfg
        self.r: np.ndarray | None = None
        self.P = np.eye(2)
        self.t_s: float | None = None
        self.last_fix_t = -1e9
        self.rejected_in_row = 0
        self.accepted = self.rejected = 0
        self._history: deque[tuple[float, np.ndarray]] = deque(maxlen=200)   # (t, r less the corrections then)
        self._corrections = np.zeros(2)               # the fixes' corrections since the record began
        self._restarting = True
        self._candidates: deque[np.ndarray] = deque(maxlen=cfg.acquire_fixes)   # innovations while acquiring

    def propagate(self, t_s: float, rel_velocity_ne: np.ndarray, model_sigma_m_s: float = 0.0) -> float:
        """Move the estimate to t_s with the relative velocity (follower minus leader); the
        seconds it moved with it (before t_s). Over a gap in its steps or in the leader's data
        longer than ``bridge_s``, the velocity of its end says nothing of the gap: the estimate moves
        by its last ``bridge_s`` only and its covariance grows by ``gap_sigma_m_s`` for the
        rest, so the next fix is believed over it. ``model_sigma_m_s``: the velocity's own
        uncertainty beyond the estimates' (a leader's on a model), as a random walk."""
        moved = 0.0
        if self.r is not None and self.t_s is not None and t_s > self.t_s:
            dt = t_s - self.t_s
            moved = min(dt, self.cfg.bridge_s)
            self.r = self.r + np.asarray(rel_velocity_ne, float) * moved
            self.P = self.P + _I2 * ((self.cfg.velocity_sigma_m_s ** 2 + model_sigma_m_s ** 2) * moved
                                     + (self.cfg.gap_sigma_m_s * (dt - moved)) ** 2)
        self.t_s = t_s if self.t_s is None else max(self.t_s, t_s)
        if self.r is not None:
            self._history.append((self.t_s, self.r - self._corrections))
        return moved

    def fix(self, t_fix_s: float, rel_ne: np.ndarray) -> bool:
        """Fold in a relative fix of time t_fix_s; whether it was accepted."""
        rel_ne = np.asarray(rel_ne, float)
        if self.acquiring():
            return self._acquire(t_fix_s, rel_ne)
        then = self._at(t_fix_s)
        innovation = rel_ne - then
        S = self.P + _I2 * self.cfg.fix_sigma_m ** 2
        if float(innovation @ np.linalg.solve(S, innovation)) > CHI2_GATE_2DOF:
            self.rejected += 1
            self.rejected_in_row += 1
            if self.rejected_in_row >= self.cfg.restart_after_rejections:
                self._restarting = True
                self._candidates.clear()
            return False
        K = self.P @ np.linalg.inv(S)
        correction = K @ innovation
        self.r = self.r + correction
        self.P = (_I2 - K) @ self.P
        self._corrections = self._corrections + correction     # the record moves with it
        self.last_fix_t = max(self.last_fix_t, t_fix_s)
        self.rejected_in_row = 0
        self.accepted += 1
        return True

    def shift(self, correction_ne: np.ndarray) -> None:
        """Move the estimate (and its record) by what the relative motion was found to be
        since, beyond what it was propagated with."""
        if self.r is not None:
            self.r = self.r + correction_ne
            self._corrections = self._corrections + correction_ne

    def state(self, t_s: float, fixes_possible_since_s: float = -math.inf) -> str:
        """'relative' while fixes come in and the estimate is sure; 'relative_degraded' for
        a while after they stop or while it is not sure; 'gnss' (the estimate is not to
        be used) after the fallback limit without a fix since they could come again (a
        leader silent until ``fixes_possible_since_s`` sent no features)."""
        age = t_s - self.last_fix_t
        if self.acquiring() or t_s - max(self.last_fix_t, fixes_possible_since_s) > self.cfg.fallback_after_s:
            return "gnss"
        sure = self._sigma_m() <= self.cfg.max_sigma_m
        return "relative" if age <= self.cfg.degraded_after_s and sure else "relative_degraded"

    def acquiring(self) -> bool:
        """Whether the estimate waits for agreeing fixes before it is used again."""
        return self.r is None or self._restarting or self._sigma_m() > self.cfg.usable_sigma_m

    def _sigma_m(self) -> float:
        return float(np.sqrt(np.linalg.eigvalsh(self.P)[-1]))

    def _acquire(self, t_fix_s: float, rel_ne: np.ndarray) -> bool:
        """Keep the fix's innovation; (re)start if the last ``acquire_fixes`` agree
        (innovations against the propagated estimate of each fix's time are comparable
        while the UAVs move), from the newest: the motion propagated since it is the
        shortest. As sure as one fix: the agreement only rules out a wrong one."""
        if self.r is None:
            self.r, self.P = rel_ne.copy(), _I2 * (2.0 * self.cfg.usable_sigma_m) ** 2
            self._history.clear()
            self._corrections = np.zeros(2)
            self.t_s = max(self.t_s or t_fix_s, t_fix_s)
        self._candidates.append(rel_ne - self._at(t_fix_s))
        median = np.median(np.array(self._candidates), axis=0)
        if len(self._candidates) < self.cfg.acquire_fixes or \
                max(np.linalg.norm(c - median) for c in self._candidates) > self.cfg.acquire_spread_m:
            return False
        self.shift(self._candidates[-1])
        self.P = _I2 * self.cfg.fix_sigma_m ** 2
        self._restarting = False
        self.accepted += len(self._candidates)
        self._candidates.clear()
        self.last_fix_t = max(self.last_fix_t, t_fix_s)
        self.rejected_in_row = 0
        return True

    def _at(self, t_s: float) -> np.ndarray:
        """The estimate as it was at t_s, corrected since (the first one recorded at or
        after t_s; the oldest or the present one outside the record)."""
        if not self._history or t_s >= self._history[-1][0]:
            return self.r
        then = self._history[0][1]
        for t, r in reversed(self._history):           # a fix is a fraction of a second old
            if t < t_s:
                break
            then = r
        return then + self._corrections
