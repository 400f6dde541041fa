"""Sensor and disturbance models, each seeded and switchable off.

- :class:`GaussMarkov`: a first-order Gauss-Markov process (slowly drifting bias).
- :class:`NavigationNoise`: what an autopilot's EKF reports: position (GNSS-like
  white noise plus a drifting bias, about 1 m), velocity, attitude (white noise plus
  a slow bias: 0.1 deg roll and pitch, 0.5 deg yaw).
- :class:`Wind`: steady wind plus gusts (:class:`DrydenGusts`).
- :func:`uwb_ranges`: the range between every pair of UAVs with white noise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class NoiseSettings:
    gnss_white_m: float = 0.10          # per axis, horizontal, after the EKF
    gnss_bias_m: float = 1.0            # per axis, horizontal, steady-state sigma
    gnss_bias_time_s: float = 120.0
    gnss_vertical_factor: float = 0.5   # vertical noise relative to horizontal
    velocity_white_m_s: float = 0.03
    attitude_white_deg: float = 0.1     # roll, pitch
    yaw_white_deg: float = 0.5
    attitude_bias_deg: float = 0.05
    yaw_bias_deg: float = 0.3
    attitude_bias_time_s: float = 300.0
    uwb_white_m: float = 0.05
    wind_mean_m_s: float = 0.0
    wind_direction_deg: float = 0.0
    wind_gust_m_s: float = 0.0
    wind_height_m: float = 30.0         # the height the gusts' scales are taken at (Dryden)

    def gnss_accuracy_m(self) -> tuple[float, float]:
        """The receiver's stated 1-sigma horizontal and vertical accuracy (GPS_RAW_INT's
        h_acc and v_acc): its bias and white noise together."""
        per_axis = math.hypot(self.gnss_bias_m, self.gnss_white_m)
        return math.sqrt(2.0) * per_axis, self.gnss_vertical_factor * per_axis

    @classmethod
    def rtk(cls) -> "NoiseSettings":
        """A survey receiver with RTK corrections (docs/captures.md, "RTK"): about 2 cm
        horizontal and 3 cm vertical; the rest as the defaults."""
        return cls(gnss_white_m=0.005, gnss_bias_m=0.014, gnss_bias_time_s=600.0, gnss_vertical_factor=2.0)

    @classmethod
    def off(cls) -> "NoiseSettings":
        kept = ("gnss_vertical_factor", "wind_height_m")
        return cls(**{name: 0.0 for name in cls.__dataclass_fields__ if not name.endswith("time_s")
                      and name not in kept})


class GaussMarkov:
    """x' = -x / tau + w, with steady-state standard deviation ``sigma`` per element."""

    def __init__(self, rng: np.random.Generator, shape: tuple[int, ...], sigma: float | np.ndarray,
                 tau_s: float) -> None:
        self.rng, self.sigma, self.tau = rng, np.asarray(sigma, float), tau_s
        self.value = rng.standard_normal(shape) * self.sigma

    def step(self, dt: float) -> np.ndarray:
        phi = math.exp(-dt / self.tau)
        self.value = phi * self.value + math.sqrt(1 - phi * phi) * self.sigma * self.rng.standard_normal(
            self.value.shape)
        return self.value


class NavigationNoise:
    """The errors of the navigation solution an autopilot reports, for N vehicles."""

    def __init__(self, n: int, cfg: NoiseSettings, rng: np.random.Generator) -> None:
        self.cfg, self.rng = cfg, rng
        v = cfg.gnss_vertical_factor
        self.pos_bias = GaussMarkov(rng, (n, 3), np.array([1, 1, v]) * cfg.gnss_bias_m, cfg.gnss_bias_time_s)
        att_sigma = np.radians([cfg.attitude_bias_deg, cfg.attitude_bias_deg, cfg.yaw_bias_deg])
        self.att_bias = GaussMarkov(rng, (n, 3), att_sigma, cfg.attitude_bias_time_s)
        self._pos_white = np.array([1, 1, v]) * cfg.gnss_white_m
        self._att_white = np.radians([cfg.attitude_white_deg, cfg.attitude_white_deg, cfg.yaw_white_deg])

    def step(self, dt: float) -> None:
        self.pos_bias.step(dt)
        self.att_bias.step(dt)

    def position(self, true_pos: np.ndarray) -> np.ndarray:
        return true_pos + self.pos_bias.value + self._pos_white * self.rng.standard_normal(true_pos.shape)

    def velocity(self, true_vel: np.ndarray) -> np.ndarray:
        return true_vel + self.cfg.velocity_white_m_s * self.rng.standard_normal(true_vel.shape)

    def attitude(self, true_euler: np.ndarray) -> np.ndarray:
        return true_euler + self.att_bias.value + self._att_white * self.rng.standard_normal(true_euler.shape)


class Wind:
    """The mean wind, blowing from ``wind_direction_deg``, plus each vehicle's gusts."""

    def __init__(self, n: int, cfg: NoiseSettings, rng: np.random.Generator) -> None:
        d = math.radians(cfg.wind_direction_deg)
        self.mean = -cfg.wind_mean_m_s * np.array([math.cos(d), math.sin(d), 0.0])   # blowing from d
        self.gust = DrydenGusts(rng, n, cfg.wind_gust_m_s, cfg.wind_height_m, max(cfg.wind_mean_m_s, MIN_ADVECTION_M_S))

    def step(self, dt: float) -> np.ndarray:
        return self.mean + self.gust.step(dt)


MIN_ADVECTION_M_S = 2.0          # the turbulence is carried past a hovering vehicle at the mean wind, at least this


class DrydenGusts:
    """The Dryden turbulence model (MIL-F-8785C, low altitude) per vehicle: the
    longitudinal (north), lateral (east) and vertical gust velocities as white noise
    through the model's shaping filters, first order for the longitudinal and
    (1 + sqrt(3) T s) / (1 + T s)^2 for the others, with T = L / V. The scales L follow
    the height; the turbulence is carried past the vehicle at V (Taylor's frozen field).
    ``sigma_m_s`` is the horizontal gusts' standard deviation; the vertical one is smaller
    by the model's ratio at that height. Each filter is discretised exactly for the step."""

    def __init__(self, rng: np.random.Generator, n: int, sigma_m_s: float, height_m: float, speed_m_s: float) -> None:
        h_ft = max(height_m, 3.0) / 0.3048
        ratio = 0.177 + 0.000823 * h_ft
        self.length_m = np.array([h_ft / ratio ** 1.2, h_ft / ratio ** 1.2, h_ft]) * 0.3048      # L_u, L_v, L_w
        self.sigma = sigma_m_s * np.array([1.0, 1.0, ratio ** 0.4])
        self.rng, self.speed, self.n = rng, speed_m_s, n
        self.state = np.zeros((n, 3, 2))                    # per axis: the filter's two states
        self.state[:, :, 0] = rng.standard_normal((n, 3))    # a first state drawn from its spread
        self._step_for: dict[float, tuple] = {}
        self.value = np.zeros((n, 3))

    def _discrete(self, dt: float) -> tuple:
        """Per axis: the transition (2x2), the noise's square root (2x2) and the output row,
        scaled so that the output's stationary standard deviation is the axis' sigma."""
        from scipy.linalg import expm, solve_discrete_lyapunov
        out = []
        for axis in range(3):
            tau = self.length_m[axis] / self.speed
            a = np.array([[-1.0 / tau, 0.0], [1.0 / tau, -1.0 / tau]])        # a' = (w - a)/T, b' = (a - b)/T
            b = np.array([1.0 / tau, 0.0])
            big = expm(np.block([[-a, np.outer(b, b)], [np.zeros((2, 2)), a.T]]) * dt)   # Van Loan
            phi = big[2:, 2:].T
            q = phi @ big[:2, 2:]
            c = np.array([1.0, 0.0]) if axis == 0 else np.array([math.sqrt(3.0), 1.0 - math.sqrt(3.0)])
            p = solve_discrete_lyapunov(phi, q)
            c = c * self.sigma[axis] / max(math.sqrt(float(c @ p @ c)), 1e-12)
            ell = np.linalg.cholesky(q + 1e-15 * np.eye(2))
            out.append((phi, ell, c, math.sqrt(max(float(p[0, 0]), 1e-30))))
        return tuple(out)

    def step(self, dt: float) -> np.ndarray:
        if dt not in self._step_for:
            parts = self._discrete(dt)
            self.state[:, :, 0] *= np.array([f[3] for f in parts])      # the first draw, at its spread
            self._step_for[dt] = tuple(np.stack([f[k] for f in parts]) for k in range(3))   # per axis, stacked
        phi, ell, c = self._step_for[dt]
        noise = self.rng.standard_normal((self.n, 3))
        self.state = np.einsum("naj,aij->nai", self.state, phi) + noise[:, :, None] * ell[None, :, :, 0]
        self.value = np.einsum("nai,ai->na", self.state, c)
        return self.value


def uwb_ranges(pos: np.ndarray, sigma_m: float, rng: np.random.Generator) -> list[tuple[int, int, float]]:
    """(i, j, range) for every pair i < j (vehicle indices from 0)."""
    out = []
    for i in range(len(pos)):
        for j in range(i + 1, len(pos)):
            r = float(np.linalg.norm(pos[i] - pos[j]) + sigma_m * rng.standard_normal())
            out.append((i, j, max(r, 0.0)))
    return out
