"""Reference trajectories for the MPC (paper IV-C2, Fig. 7).

- :func:`straight_line`: the leader's reference, the paper's trajectory generation:
  the next h points on the straight line from its position toward the target,
  spaced by the desired speed.
- :func:`shifted_prediction`: the follower's reference: the leader's latest
  predicted trajectory, aligned in time by its timestamps and shifted by the
  formation offset.
"""
from __future__ import annotations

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
    east, vn, ve, an, ae) at t_now + k period for k = 1..h, shifted by ``offset_ne``.
    Beyond its end it is extrapolated at its last velocity."""
    t_rows = t0_s + dt_s * np.arange(1, len(states) + 1)
    t_want = t_now_s + period_s * np.arange(1, horizon + 1)
    pos = np.column_stack([np.interp(t_want, t_rows, states[:, c]) for c in (0, 1)])
    vel = np.column_stack([np.interp(t_want, t_rows, states[:, c]) for c in (2, 3)])
    beyond = t_want > t_rows[-1]
    if beyond.any():
        pos[beyond] = states[-1, :2] + np.outer(t_want[beyond] - t_rows[-1], states[-1, 2:4])
    return pos + offset_ne, vel


def hold_reference(target_ne: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    return np.tile(target_ne, (horizon, 1)), np.zeros((horizon, 2))
