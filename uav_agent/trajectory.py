"""Reference trajectories for the MPC (paper IV-C2, Fig. 7).

- :func:`straight_line`: the leader's reference, the paper's trajectory generation:
  the next h points on the straight line from its position toward the target,
  spaced by the desired speed.
- :func:`shifted_prediction`: the follower's reference: the leader's latest
  predicted trajectory, aligned in time by its timestamps and shifted by the
  formation offset.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def straight_line(pos_ne: np.ndarray, target_ne: np.ndarray, speed_m_s: float, period_s: float,
                  horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """(h, 2) positions and velocities at steps 1..h."""
    d = target_ne - pos_ne
    dist = float(np.linalg.norm(d))
    direction = d / dist if dist > 1e-9 else np.zeros(2)
    travel = np.arange(1, horizon + 1) * period_s * speed_m_s
    ref_pos = pos_ne + direction * np.minimum(travel, dist)[:, None]
    moving = (travel < dist)[:, None]
    ref_vel = np.where(moving, direction * speed_m_s, 0.0)
    return ref_pos, ref_vel


def shifted_prediction(t0_s: float, dt_s: float, states: np.ndarray, t_now_s: float, period_s: float,
                       horizon: int, offset_ne: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sample the leader's prediction (rows at t0 + k dt, k = 1..: columns north,
    east, vn, ve, an, ae) at t_now + k period for k = 1..h, shifted by ``offset_ne``
    (one offset, or one per row of ``states``). Beyond its end it is extrapolated at
    its last velocity."""
    t_rows = t0_s + dt_s * np.arange(1, len(states) + 1)
    t_want = t_now_s + period_s * np.arange(1, horizon + 1)
    pos = np.column_stack([np.interp(t_want, t_rows, states[:, c]) for c in (0, 1)])
    vel = np.column_stack([np.interp(t_want, t_rows, states[:, c]) for c in (2, 3)])
    beyond = t_want > t_rows[-1]
    if beyond.any():
        pos[beyond] = states[-1, :2] + np.outer(t_want[beyond] - t_rows[-1], states[-1, 2:4])
    offset_ne = np.asarray(offset_ne, float)
    if offset_ne.ndim == 2:
        offset_ne = np.column_stack([np.interp(t_want, t_rows, offset_ne[:, c]) for c in (0, 1)])
    return pos + offset_ne, vel


def hold_reference(target_ne: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    return np.tile(target_ne, (horizon, 1)), np.zeros((horizon, 2))


@dataclass(frozen=True)
class Trapezoid:
    """Rest-to-rest motion over ``length_m`` with speed and acceleration limits."""
    length_m: float
    speed_m_s: float
    accel_m_s2: float

    @property
    def ramp_s(self) -> float:
        return min(self.speed_m_s / self.accel_m_s2, math.sqrt(self.length_m / self.accel_m_s2))

    @property
    def peak_m_s(self) -> float:
        return self.accel_m_s2 * self.ramp_s

    @property
    def duration_s(self) -> float:
        ramp_len = self.peak_m_s * self.ramp_s
        return 2 * self.ramp_s + max(self.length_m - ramp_len, 0.0) / max(self.peak_m_s, 1e-9)

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance and speed along the line at times ``t`` since the start."""
        t = np.clip(np.asarray(t, float), 0.0, self.duration_s)
        a, tr, vp, T = self.accel_m_s2, self.ramp_s, self.peak_m_s, self.duration_s
        s = np.where(t < tr, 0.5 * a * t ** 2,
                     np.where(t < T - tr, 0.5 * a * tr ** 2 + vp * (t - tr), self.length_m - 0.5 * a * (T - t) ** 2))
        v = np.where(t < tr, a * t, np.where(t < T - tr, vp, a * (T - t)))
        return np.minimum(s, self.length_m), np.maximum(v, 0.0)


def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def wrap_rad(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


@dataclass(frozen=True)
class Transition:
    """One leg flown as one planned motion of the formation (smooth transitions).

    The leader moves along the straight line on a trapezoidal profile; the formation
    offset blends with the leader's progress along it; both headings turn smoothly,
    no faster than ``yaw_rate_rad_s``, taking at least as long as the translation.
    """
    t0_s: float
    start_ne: np.ndarray
    end_ne: np.ndarray
    profile: Trapezoid
    offset_from: np.ndarray
    offset_to: np.ndarray
    yaw_from: tuple[float, float]        # leader, follower (rad)
    yaw_to: tuple[float, float]
    yaw_rate_rad_s: float

    @classmethod
    def plan(cls, t0_s: float, start_ne, end_ne, offset_from, offset_to, yaw_from, yaw_to, speed_m_s: float,
             accel_m_s2: float, yaw_rate_rad_s: float) -> "Transition":
        start_ne, end_ne = np.asarray(start_ne, float), np.asarray(end_ne, float)
        length = float(np.linalg.norm(end_ne - start_ne))
        return cls(t0_s, start_ne, end_ne, Trapezoid(length, speed_m_s, accel_m_s2),
                   np.asarray(offset_from, float), np.asarray(offset_to, float), tuple(yaw_from), tuple(yaw_to),
                   yaw_rate_rad_s)

    @property
    def turn_s(self) -> float:
        turn = max(abs(float(wrap_rad(b - a))) for a, b in zip(self.yaw_from, self.yaw_to))
        return max(self.profile.duration_s, 1.5 * turn / self.yaw_rate_rad_s)   # smoothstep peaks at 1.5x mean

    @property
    def duration_s(self) -> float:
        return max(self.profile.duration_s, self.turn_s)

    def sample(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """Leader position and velocity (n, 2), formation offset (n, 2), leader and
        follower yaw (n,) at absolute times ``t``."""
        tau = np.asarray(t, float) - self.t0_s
        s, v = self.profile.at(tau)
        d = self.end_ne - self.start_ne
        direction = d / self.profile.length_m if self.profile.length_m > 1e-9 else np.zeros(2)
        progress = s / self.profile.length_m if self.profile.length_m > 1e-9 else np.ones_like(s)
        blend = smoothstep(progress)
        turn = smoothstep(tau / self.turn_s) if self.turn_s > 0 else np.ones_like(tau)
        yaws = [a + wrap_rad(b - a) * turn for a, b in zip(self.yaw_from, self.yaw_to)]
        return {"pos": self.start_ne + np.outer(s, direction), "vel": np.outer(v, direction),
                "offset": self.offset_from + np.outer(blend, self.offset_to - self.offset_from),
                "leader_yaw": wrap_rad(yaws[0]), "follower_yaw": wrap_rad(yaws[1])}
