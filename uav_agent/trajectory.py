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

import numpy as np

from protocol.transition import wrap_rad

BRAKE_ACCEL_M_S2 = 1.5          # the vehicle's braking limit (a hold's stopping point, PX4 Hold's)
OFFBOARD_LOSS_S = 1.0           # PX4's COM_OF_LOSS_T: a vehicle without setpoints flies on this long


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
    its last velocity. A changing offset adds its rate to the velocity."""
    t_rows = t0_s + dt_s * np.arange(1, len(states) + 1)
    t_want = t_now_s + period_s * np.arange(1, horizon + 1)
    pos = np.column_stack([np.interp(t_want, t_rows, states[:, c]) for c in (0, 1)])
    vel = np.column_stack([np.interp(t_want, t_rows, states[:, c]) for c in (2, 3)])
    beyond = t_want > t_rows[-1]
    if beyond.any():
        pos[beyond] = states[-1, :2] + np.outer(t_want[beyond] - t_rows[-1], states[-1, 2:4])
    offset_ne = np.asarray(offset_ne, float)
    if offset_ne.ndim == 2:
        rate = np.gradient(offset_ne[:, :2], dt_s, axis=0) if len(offset_ne) > 1 else np.zeros((1, 2))
        vel = vel + np.column_stack([np.interp(t_want, t_rows, rate[:, c], right=0.0) for c in (0, 1)])
        offset_ne = np.column_stack([np.interp(t_want, t_rows, offset_ne[:, c]) for c in (0, 1)])
    return pos + offset_ne, vel


def prediction_at(t0_s: float, dt_s: float, states: np.ndarray, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Position and velocity (north, east) of a prediction (rows as in
    :func:`shifted_prediction`) at t_s; None outside [t0, its last row]."""
    t_rows = t0_s + dt_s * np.arange(1, len(states) + 1)
    if not t0_s <= t_s <= t_rows[-1]:
        return None
    if t_s < t_rows[0]:
        back = t_rows[0] - t_s
        return states[0, :2] - states[0, 2:4] * back + 0.5 * states[0, 4:6] * back ** 2, \
            states[0, 2:4] - states[0, 4:6] * back
    return (np.array([np.interp(t_s, t_rows, states[:, c]) for c in (0, 1)]),
            np.array([np.interp(t_s, t_rows, states[:, c]) for c in (2, 3)]))


def heading_at(t0_s: float, dt_s: float, headings_deg: np.ndarray, t_s: float) -> float:
    """A heading (rad, wrapped) of rows at t0 + k dt, k = 1.., at t_s: linear between
    the two rows around it the shorter way round (the first and last held outside)."""
    if len(headings_deg) == 1:
        return wrap_rad(math.radians(float(headings_deg[0])))
    u = min(max((t_s - t0_s) / dt_s - 1.0, 0.0), len(headings_deg) - 1.0)
    i = min(int(u), len(headings_deg) - 2)
    a = math.radians(float(headings_deg[i]))
    return wrap_rad(a + (u - i) * wrap_rad(math.radians(float(headings_deg[i + 1])) - a))


def hold_reference(target_ne: np.ndarray, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    return np.tile(target_ne, (horizon, 1)), np.zeros((horizon, 2))


def coast_and_brake(vel_ne: np.ndarray, coast_s: float, accel_m_s2: float,
                    t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, 2) displacements and velocities at times ``t_s`` after a vehicle at
    ``vel_ne`` lost its setpoints: on at that velocity for ``coast_s``, then braking at
    ``accel_m_s2`` to rest (PX4's offboard-loss failsafe, then Hold)."""
    speed = float(np.linalg.norm(vel_ne))
    direction = vel_ne / speed if speed > 1e-9 else np.zeros(2)
    t = np.asarray(t_s, float)
    braking = np.clip(t - coast_s, 0.0, speed / accel_m_s2)
    along = speed * np.minimum(t, coast_s) + speed * braking - 0.5 * accel_m_s2 * braking ** 2
    now_speed = np.where(t < coast_s, speed, np.maximum(speed - accel_m_s2 * (t - coast_s), 0.0))
    return direction * along[:, None], direction * now_speed[:, None]
