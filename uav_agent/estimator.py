"""Kalman filter of the UAV's horizontal state on the identified model.

State per axis (north, east): position, velocity, acceleration. The commanded
reference velocity is the model's input; LOCAL_POSITION_NED's position and velocity
are the measurements (the acceleration is only estimated).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from protocol.model import UavModel


@dataclass(frozen=True)
class EstimatorSettings:
    position_noise_m: float = 0.5        # white, but GNSS also drifts: trust the velocity more
    velocity_noise_m_s: float = 0.03
    accel_process_m_s2: float = 0.8        # model error, as acceleration noise per sqrt(s)


class HorizontalKalman:
    def __init__(self, model: UavModel, period_s: float, cfg: EstimatorSettings = EstimatorSettings()) -> None:
        self.Ad, self.Bd = model.discrete(period_s)
        self.period_s = period_s
        self.cfg = cfg
        g = np.zeros((6, 2))
        g[2, 0] = g[5, 1] = 1.0
        self.Q = g @ g.T * cfg.accel_process_m_s2 ** 2 * period_s + np.eye(6) * 1e-6
        self.H = np.zeros((4, 6))
        self.H[0, 0] = self.H[1, 1] = self.H[2, 3] = self.H[3, 4] = 1.0
        self.R = np.diag([cfg.position_noise_m ** 2, cfg.velocity_noise_m_s ** 2] * 2)
        self.x: np.ndarray | None = None
        self.P = np.eye(6)
        self._I = np.eye(6)
        self.t_s: float | None = None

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
        for _ in range(max(steps, 0)):
            self.x = self.Ad @ self.x + self.Bd @ u_prev
            self.P = self.Ad @ self.P @ self.Ad.T + self.Q
        self.t_s = t_s
        z = np.array([pos_ne[0], vel_ne[0], pos_ne[1], vel_ne[1]])
        R = self.R.copy()
        if pos_noise_m is not None:
            R[0, 0] = R[2, 2] = pos_noise_m ** 2
        y = z - self.H @ self.x
        S = self.H @ self.P @ self.H.T + R
        K = self.P @ self.H.T @ np.linalg.inv(S)
        self.x = self.x + K @ y
        self.P = (self._I - K @ self.H) @ self.P
        return self.x.copy()


class VerticalFilter:
    """Altitude for the altitude hold: a complementary filter (the reported vertical
    speed integrated, pulled toward the reported down position with ``time_s``), so
    that GNSS-grade vertical noise does not become vertical speed commands."""

    def __init__(self, time_s: float = 2.0) -> None:
        self.time_s = time_s
        self.down_m: float | None = None
        self.vd_m_s = 0.0
        self.t_s: float | None = None

    def update(self, down_m: float, vd_m_s: float, t_s: float) -> float:
        if self.down_m is None or self.t_s is None or not 0 <= t_s - self.t_s < 1.0:
            self.down_m, self.vd_m_s = down_m, vd_m_s
        else:
            dt = t_s - self.t_s
            self.down_m += vd_m_s * dt + (down_m - self.down_m) * min(dt / self.time_s, 1.0)
            self.vd_m_s += (vd_m_s - self.vd_m_s) * min(dt / 0.5, 1.0)
        self.t_s = t_s
        return self.down_m
