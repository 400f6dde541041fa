"""The planned motion of the formation over one leg (smooth transitions), shared by
the planner's leg times, the agents' executor and the run report's reference."""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

PATH_SAMPLES = 65


@dataclass(frozen=True)
class Trapezoid:
    """Motion over ``length_m`` with speed and acceleration limits, from ``v0_m_s`` to
    ``v1_m_s`` (rest to rest by default; a fly-through passes its ends at speed). An end
    speed the length cannot reach or shed is met as closely as the acceleration allows."""
    length_m: float
    speed_m_s: float
    accel_m_s2: float
    v0_m_s: float = 0.0
    v1_m_s: float = 0.0

    @cached_property
    def end_m_s(self) -> float:
        """The end speed flown: ``v1_m_s`` within what the length allows from ``v0_m_s``."""
        reach = 2.0 * self.accel_m_s2 * self.length_m
        v1 = min(self.v1_m_s, self.speed_m_s, math.sqrt(self.v0_m_s ** 2 + reach))
        return max(v1, math.sqrt(max(self.v0_m_s ** 2 - reach, 0.0)))

    @cached_property
    def peak_m_s(self) -> float:
        v0, v1, a = self.v0_m_s, self.end_m_s, self.accel_m_s2
        return max(min(self.speed_m_s, math.sqrt(a * self.length_m + 0.5 * (v0 ** 2 + v1 ** 2))), v0, v1)

    @cached_property
    def _phases(self) -> tuple[float, float, float]:
        """The seconds accelerating, cruising and braking."""
        v0, v1, vp, a = self.v0_m_s, self.end_m_s, self.peak_m_s, self.accel_m_s2
        ramps = (vp ** 2 - v0 ** 2 + vp ** 2 - v1 ** 2) / (2 * a)
        return (vp - v0) / a, max(self.length_m - ramps, 0.0) / max(vp, 1e-9), (vp - v1) / a

    @cached_property
    def duration_s(self) -> float:
        return float(sum(self._phases))

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distance and speed along the line at times ``t`` since the start."""
        t = np.clip(np.asarray(t, float), 0.0, self.duration_s)
        a, v0, vp, v1 = self.accel_m_s2, self.v0_m_s, self.peak_m_s, self.end_m_s
        t_acc, t_cruise, _ = self._phases
        T, d_acc = self.duration_s, (vp ** 2 - v0 ** 2) / (2 * a)
        left = T - t
        s = np.where(t < t_acc, v0 * t + 0.5 * a * t ** 2,
                     np.where(t < t_acc + t_cruise, d_acc + vp * (t - t_acc),
                              self.length_m - (v1 * left + 0.5 * a * left ** 2)))
        v = np.where(t < t_acc, v0 + a * t, np.where(t < t_acc + t_cruise, vp, v1 + a * left))
        return np.clip(s, 0.0, self.length_m), np.maximum(v, 0.0)


def smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def wrap_rad(a):
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def _polar(offset_from: np.ndarray, offset_to: np.ndarray):
    r0, r1 = np.linalg.norm(offset_from, axis=-1), np.linalg.norm(offset_to, axis=-1)
    a0 = np.arctan2(offset_from[..., 1], offset_from[..., 0])
    turn = wrap_rad(np.arctan2(offset_to[..., 1], offset_to[..., 0]) - a0)
    return r0, r1, a0, turn


def dip_factor(u: np.ndarray, dip: float) -> tuple[np.ndarray, np.ndarray]:
    """The baseline's length multiplier 1 - dip sin^2(pi u) and its derivative in u:
    the intermediate formations of a leg, closer together mid-leg, unchanged at its
    ends."""
    return 1.0 - dip * np.sin(np.pi * u) ** 2, -dip * np.pi * np.sin(2 * np.pi * u)


def _radius(r0, r1, u: np.ndarray, dip: float) -> tuple[np.ndarray, np.ndarray]:
    """The baseline's length at fractions u of a leg and its derivative in u."""
    m, dm = dip_factor(u, dip)
    r_lin = r0 + u * (r1 - r0)
    return r_lin * m, (r1 - r0) * m + r_lin * dm


def polar_blend(offset_from: np.ndarray, offset_to: np.ndarray, u: np.ndarray, dip: float = 0.0) -> np.ndarray:
    """Offsets (n, 2) from ``offset_from`` to ``offset_to`` at fractions ``u``: the
    baseline's length and bearing interpolated, so a formation that swaps sides
    turns around the leader instead of passing through it; ``dip`` shortens the
    baseline in between (see :func:`dip_factor`)."""
    u = np.asarray(u, float)[:, None]
    r0, r1, a0, turn = _polar(np.asarray(offset_from, float), np.asarray(offset_to, float))
    if min(r0, r1) < 1e-6:
        return offset_from + u * (offset_to - offset_from)
    (r, _), a = _radius(r0, r1, u, dip), a0 + u * turn
    return np.hstack([r * np.cos(a), r * np.sin(a)])


def blend_parameter(u: np.ndarray, rigid_ends: bool) -> tuple[np.ndarray, np.ndarray]:
    """Where the offsets' blend is at path fractions u, and its rate in u: u itself, or
    with ``rigid_ends`` a smoothstep of it, so that the formation holds still relative to
    the leader as a fly-through passes its ends."""
    u = np.asarray(u, float)
    if not rigid_ends:
        return u, np.ones_like(u)
    return smoothstep(u), 6.0 * u * (1.0 - u)


def path_scale_m(leader_move_ne: np.ndarray, offset_from: np.ndarray, offset_to: np.ndarray,
                 dip: float = 0.0, rigid_ends: bool = False) -> np.ndarray:
    """The larger of the two UAVs' path rates over a leg, max over u of |d position /
    du| (the leader's is its straight move), vectorised over leading dimensions: the
    leg is flown as a trapezoid of this length."""
    d, o0, o1 = (np.asarray(x, float) for x in (leader_move_ne, offset_from, offset_to))
    w, dw = blend_parameter(np.linspace(0.0, 1.0, PATH_SAMPLES), rigid_ends)
    r0, r1, a0, turn = (x[..., None] for x in _polar(o0, o1))
    (r, dr), a = _radius(r0, r1, w, dip), a0 + w * turn
    polar = np.stack([dr * np.cos(a) - r * turn * np.sin(a),
                      dr * np.sin(a) + r * turn * np.cos(a)], axis=-1)
    linear = np.broadcast_to((o1 - o0)[..., None, :], polar.shape)
    rate = np.where((np.minimum(r0, r1) < 1e-6)[..., None], linear, polar) * dw[:, None] + d[..., None, :]
    return np.maximum(np.linalg.norm(d, axis=-1), np.linalg.norm(rate, axis=-1).max(-1))


def trapezoid_duration_s(length_m: np.ndarray, speed_m_s: float, accel_m_s2: float) -> np.ndarray:
    """Rest-to-rest time over ``length_m`` (vectorised :class:`Trapezoid`)."""
    length_m = np.asarray(length_m, float)
    ramp = np.minimum(speed_m_s / accel_m_s2, np.sqrt(length_m / accel_m_s2))
    peak = accel_m_s2 * ramp
    return 2 * ramp + np.maximum(length_m - peak * ramp, 0.0) / np.maximum(peak, 1e-9)


def turn_duration_s(yaw_from: np.ndarray, yaw_to: np.ndarray, yaw_rate_rad_s: float) -> np.ndarray:
    """The heading turn's time, smoothstep (peaking at 1.5 times the mean rate), the
    largest over the UAVs (last axis)."""
    return 1.5 * np.abs(wrap_rad(np.asarray(yaw_to) - np.asarray(yaw_from))).max(-1) / yaw_rate_rad_s


@dataclass(frozen=True)
class Transition:
    """One leg flown as one planned motion of the formation (smooth transitions).

    One path parameter u in [0, 1] moves every UAV: the leader along the straight
    line, each follower along leader + its offset(u), blended in polar form. u follows
    a trapezoidal profile scaled by the longest of the UAVs' path rates, so no UAV
    exceeds the speed and acceleration limits (the leg takes as long as its longest
    UAV path, as in the paper's tour cost). Every heading turns smoothly, no faster
    than ``yaw_rate_rad_s``, taking at least as long.

    Offsets are (m, 2), one row per follower (a (2,) offset is one follower); yaws are
    the leader's, then each follower's.
    """
    t0_s: float
    start_ne: np.ndarray
    end_ne: np.ndarray
    profile: Trapezoid                   # over u, in path units of the longest path
    path_scale_m: float                  # max over u and UAVs of |d position / du|
    offset_from: np.ndarray              # (m, 2)
    offset_to: np.ndarray
    yaw_from: tuple[float, ...]          # leader, followers (rad)
    yaw_to: tuple[float, ...]
    yaw_rate_rad_s: float
    baseline_dip: float = 0.0            # intermediate formations: the baselines shortened mid-leg
    rigid_ends: bool = False             # a fly-through: the formation still relative to the leader at its ends

    @classmethod
    def plan(cls, t0_s: float, start_ne, end_ne, offset_from, offset_to, yaw_from, yaw_to, speed_m_s: float,
             accel_m_s2: float, yaw_rate_rad_s: float, baseline_dip: float = 0.0,
             pass_m_s: tuple[float, float] = (0.0, 0.0)) -> "Transition":
        """``pass_m_s``: the team's speed through the start and the end (a fly-through;
        the direction is the leg's)."""
        start_ne, end_ne = np.asarray(start_ne, float), np.asarray(end_ne, float)
        offset_from = np.asarray(offset_from, float).reshape(-1, 2)
        offset_to = np.asarray(offset_to, float).reshape(-1, 2)
        move = np.broadcast_to(end_ne - start_ne, offset_from.shape)
        rigid = max(pass_m_s) > 0.0
        scale = float(np.max(path_scale_m(move, offset_from, offset_to, baseline_dip, rigid)))
        per_path = scale / max(float(np.linalg.norm(end_ne - start_ne)), 1e-9)   # path units per leader metre
        v0, v1 = (min(v * per_path, speed_m_s) for v in pass_m_s)
        cruise = min(speed_m_s, max(v0, v1)) if v1 > 0 else speed_m_s      # a pass is reached at a steady speed
        leg = cls(t0_s, start_ne, end_ne, Trapezoid(scale, cruise, accel_m_s2, v0, v1), scale, offset_from,
                  offset_to, tuple(yaw_from), tuple(yaw_to), yaw_rate_rad_s, baseline_dip, rigid)
        if v1 > 0 and leg.turn_s > leg.profile.duration_s + 1e-9:      # the heading would still turn there: stop
            return cls.plan(t0_s, start_ne, end_ne, offset_from, offset_to, yaw_from, yaw_to, speed_m_s, accel_m_s2,
                            yaw_rate_rad_s, baseline_dip, (pass_m_s[0], 0.0))
        return leg

    @cached_property
    def end_speed_m_s(self) -> float:
        """The leader's speed as the leg ends (its planned pass speed, as far as it could)."""
        return self.profile.end_m_s * float(np.linalg.norm(self.end_ne - self.start_ne)) / max(self.path_scale_m, 1e-9)

    @cached_property
    def turn_s(self) -> float:
        return max(self.profile.duration_s, float(turn_duration_s(self.yaw_from, self.yaw_to, self.yaw_rate_rad_s)))

    @cached_property
    def duration_s(self) -> float:
        return max(self.profile.duration_s, self.turn_s)

    @property
    def end_s(self) -> float:
        """When the formation reaches the leg's end poses (on the common clock)."""
        return self.t0_s + self.duration_s

    def sample(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """At absolute times ``t``: leader position and velocity (n, 2), every follower's
        offset ``offsets`` (n, m, 2) and heading ``follower_yaws`` (n, m), the leader's
        ``leader_yaw`` (n,); ``offset`` and ``follower_yaw`` are the first follower's."""
        tau = np.asarray(t, float) - self.t0_s
        s, v = self.profile.at(tau)
        if self.path_scale_m > 1e-9:
            u, du = s / self.path_scale_m, v / self.path_scale_m
        else:
            u, du = np.ones_like(s), np.zeros_like(v)
        d = self.end_ne - self.start_ne
        turn = smoothstep(tau / self.turn_s) if self.turn_s > 0 else np.ones_like(tau)
        yaws = np.column_stack([wrap_rad(a + wrap_rad(b - a) * turn) for a, b in zip(self.yaw_from, self.yaw_to)])
        w, _ = blend_parameter(u, self.rigid_ends)
        offsets = np.stack([polar_blend(a, b, w, self.baseline_dip) for a, b in zip(self.offset_from, self.offset_to)],
                           axis=1)
        return {"pos": self.start_ne + np.outer(u, d), "vel": np.outer(du, d), "offsets": offsets,
                "offset": offsets[:, 0], "leader_yaw": yaws[:, 0], "follower_yaws": yaws[:, 1:],
                "follower_yaw": yaws[:, 1]}
