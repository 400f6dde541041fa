"""Kalman filter of the UAV's horizontal state on the identified model.

State per axis (north, east): position, velocity, acceleration. The commanded
reference velocity is the model's input; LOCAL_POSITION_NED's position and velocity
are the measurements (the acceleration is only estimated). The filter's step is
compiled (numba): it runs in every control step.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from protocol.model import UavModel


@dataclass(frozen=True)
class EstimatorSettings:
    position_noise_m: float = 0.5        # white, but GNSS also drifts: trust the velocity more
    velocity_noise_m_s: float = 0.03
    accel_process_m_s2: float = 0.8        # model error, as acceleration noise per sqrt(s)


class HorizontalKalman:
    def __init__(self, model: UavModel, period_s: float, cfg: EstimatorSettings = EstimatorSettings()) -> None:
        self.Ad, self.Bd = (np.ascontiguousarray(m) for m in model.discrete(period_s))
        self.period_s = period_s
        self.cfg = cfg
        g = np.zeros((6, 2))
        g[2, 0] = g[5, 1] = 1.0
        self.Q = g @ g.T * cfg.accel_process_m_s2 ** 2 * period_s + np.eye(6) * 1e-6
        self.x: np.ndarray | None = None
        self.P = np.eye(6)
        self.t_s: float | None = None
        _kalman_step(np.zeros(6), np.eye(6), self.Ad, self.Bd, self.Q, np.zeros(2), 1, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0)
        # ^ compiled (or loaded from numba's cache) now, not in the first control step

    def forget(self) -> None:
        """Start again from the next measurement (its frame moved)."""
        self.x = None

    def reset(self, pos_ne: np.ndarray, vel_ne: np.ndarray, t_s: float) -> None:
        self.x = np.array([pos_ne[0], vel_ne[0], 0.0, pos_ne[1], vel_ne[1], 0.0])
        self.P = np.diag([1.0, 0.25, 1.0] * 2)
        self.t_s = t_s

    def update(self, pos_ne: np.ndarray, vel_ne: np.ndarray, t_s: float, u_prev: np.ndarray,
               pos_noise_m: float | None = None) -> np.ndarray:
        """Predict with the last input over the elapsed periods, then correct; the state."""
        if self.x is None or self.t_s is None or not 0 <= t_s - self.t_s < 5.0:
            self.reset(pos_ne, vel_ne, t_s)
            return self.x.copy()
        steps = int(round((t_s - self.t_s) / self.period_s))
        self.t_s = t_s
        noise = self.cfg.position_noise_m if pos_noise_m is None else pos_noise_m
        _kalman_step(self.x, self.P, self.Ad, self.Bd, self.Q, np.asarray(u_prev, float), max(steps, 0),
                     float(pos_ne[0]), float(vel_ne[0]), float(pos_ne[1]), float(vel_ne[1]), noise ** 2,
                     self.cfg.velocity_noise_m_s ** 2)
        return self.x.copy()


@njit(cache=True)
def _times(M, v):
    out = np.zeros(M.shape[0])
    for r in range(M.shape[0]):
        for k in range(M.shape[1]):
            out[r] += M[r, k] * v[k]
    return out


@njit(cache=True)
def _kalman_step(x, P, Ad, Bd, Q, u, steps, pn, vn, pe, ve, r_pos, r_vel):
    """In place: ``steps`` predictions, then the correction by position and velocity on
    each axis (rows 0-2 north, 3-5 east). The model, its noise and the measurements are
    per axis, so P stays block diagonal and each axis's 2x2 innovation is inverted in
    closed form."""
    n = len(x)
    for _ in range(steps):
        x[:] = _times(Ad, x) + _times(Bd, u)
        AP = np.zeros((n, n))
        for r in range(n):
            for k in range(n):
                for c in range(n):
                    AP[r, c] += Ad[r, k] * P[k, c]
        for r in range(n):
            for c in range(n):
                acc = Q[r, c]
                for k in range(n):
                    acc += AP[r, k] * Ad[c, k]
                P[r, c] = acc
    for i, p_meas, v_meas in ((0, pn, vn), (3, pe, ve)):
        s00, s01 = P[i, i] + r_pos, P[i, i + 1]
        s10, s11 = P[i + 1, i], P[i + 1, i + 1] + r_vel
        det = s00 * s11 - s01 * s10
        i00, i01, i10, i11 = s11 / det, -s01 / det, -s10 / det, s00 / det
        y0, y1 = p_meas - x[i], v_meas - x[i + 1]
        k = np.empty((3, 2))
        for r in range(3):
            a, b = P[i + r, i], P[i + r, i + 1]
            k[r, 0], k[r, 1] = a * i00 + b * i10, a * i01 + b * i11
        for r in range(3):
            x[i + r] += k[r, 0] * y0 + k[r, 1] * y1
        block = P[i:i + 3, i:i + 3].copy()
        for r in range(3):
            for c in range(3):
                P[i + r, i + c] = block[r, c] - k[r, 0] * block[0, c] - k[r, 1] * block[1, c]


class VerticalFilter:
    """Altitude for the altitude hold: a complementary filter (the reported vertical
    speed integrated, pulled toward the reported down position with ``time_s``), so
    that GNSS-grade vertical noise does not become vertical speed commands. Holding
    still it is pulled with ``holding_time_s`` and leans on the speed, as the horizontal
    estimate does then: chasing the position's drifting bias sank a leader at 0.1 m/s
    through a capture in the soak."""

    def __init__(self, time_s: float = 2.0, holding_time_s: float = 20.0) -> None:
        self.time_s, self.holding_time_s = time_s, holding_time_s
        self.down_m: float | None = None
        self.vd_m_s = 0.0
        self.t_s: float | None = None

    def update(self, down_m: float, vd_m_s: float, t_s: float, holding: bool = False) -> float:
        if self.down_m is None or self.t_s is None or not 0 <= t_s - self.t_s < 1.0:
            self.down_m, self.vd_m_s = down_m, vd_m_s
        else:
            dt = t_s - self.t_s
            pull_s = self.holding_time_s if holding else self.time_s
            self.down_m += vd_m_s * dt + (down_m - self.down_m) * min(dt / pull_s, 1.0)
            self.vd_m_s += (vd_m_s - self.vd_m_s) * min(dt / 0.5, 1.0)
        self.t_s = t_s
        return self.down_m
