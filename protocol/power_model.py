"""The electrical power a multicopter draws in steady flight, and its fit to a flight log.

In steady flight at air velocity ``a`` (NED, the ground velocity less the wind) the
rotors' thrust balances the weight and the drag ``(c_lin + c_quad |a|) a``. The power is
the rotors' shaft power, ``rotor_w_per_n1p5 T^1.5`` (momentum theory: the power of a
thrust T grows as T^1.5), plus the thrust's work against the air when positive
(climbing, pushing into wind) through the drive's efficiency, plus the avionics. The
defaults are the simulated vehicle's (``simulator.battery`` derives the same numbers
from its airframe); :func:`fit` finds a real vehicle's from a log (docs/sorties.md).

The planner and the agents count a flight's energy with it: hover, cruise, climbs and
wind, each at its own power, and gusts by their spread around the mean wind.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

import numpy as np

GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class PowerModel:
    mass_kg: float = 1.5
    rotor_w_per_n1p5: float = 3.6140316             # shaft power / thrust^1.5 / drive efficiency
    drive_efficiency: float = 0.7                 # electrical to shaft power, for the thrust's work
    drag_linear_n_s_m: float = 0.15
    drag_quadratic_n_s2_m2: float = 0.01
    avionics_w: float = 6.0

    def electrical_w(self, air_velocity_ned_m_s: np.ndarray) -> np.ndarray:
        """Power (W) at each air velocity (..., 3), NED: negative down is a climb."""
        a = np.asarray(air_velocity_ned_m_s, float)
        speed = np.linalg.norm(a, axis=-1, keepdims=True)
        drag = (self.drag_linear_n_s_m + self.drag_quadratic_n_s2_m2 * speed) * a
        thrust = drag.copy()
        thrust[..., 2] -= self.mass_kg * GRAVITY_M_S2               # T = drag - m g (NED)
        t = np.linalg.norm(thrust, axis=-1)
        work = np.maximum(np.einsum("...i,...i->...", thrust, a), 0.0)
        return self.rotor_w_per_n1p5 * t ** 1.5 + work / self.drive_efficiency + self.avionics_w

    @property
    def hover_w(self) -> float:
        """Hover in still air: what a pack's endurance is rated at."""
        return float(self.electrical_w(np.zeros(3)))

    def mean_w(self, air_velocity_ned_m_s: np.ndarray, gust_m_s: float = 0.0) -> np.ndarray:
        """The power averaged over gusts of ``gust_m_s`` (standard deviation, horizontal;
        the vertical a third of it): the unscented transform's six points around ``a``."""
        a = np.asarray(air_velocity_ned_m_s, float)
        if gust_m_s <= 0.0:
            return self.electrical_w(a)
        spread = math.sqrt(3.0) * gust_m_s * np.diag([1.0, 1.0, 1.0 / 3.0])
        points = np.concatenate([spread, -spread])                 # (6, 3)
        return self.electrical_w(a[..., None, :] + points).mean(axis=-1)

    def to_doc(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_doc(cls, doc: dict) -> "PowerModel":
        return replace(cls(), **{k: float(v) for k, v in doc.items()})


FIT_FIELDS = ("rotor_w_per_n1p5", "drive_efficiency", "drag_linear_n_s_m", "drag_quadratic_n_s2_m2", "avionics_w")


def fit(air_velocity_ned_m_s: np.ndarray, power_w: np.ndarray, mass_kg: float) -> PowerModel:
    """The model whose power best matches ``power_w`` (N,) at the logged air velocities
    (N, 3), by least squares; the mass is weighed, not fitted. Steady stretches fit best:
    leave out take-off, landing and hard accelerations."""
    from scipy.optimize import least_squares
    a, p = np.asarray(air_velocity_ned_m_s, float), np.asarray(power_w, float)
    if a.ndim != 2 or a.shape[1] != 3 or len(a) != len(p) or len(p) < len(FIT_FIELDS):
        raise ValueError(f"fit: {len(p)} power samples and air velocities of shape {a.shape}: need (N, 3) "
                         f"and N >= {len(FIT_FIELDS)}")
    start = PowerModel(mass_kg=mass_kg)

    def model(x: np.ndarray) -> PowerModel:
        return replace(start, **dict(zip(FIT_FIELDS, x)))

    x0 = np.array([getattr(start, f) for f in FIT_FIELDS])
    found = least_squares(lambda x: model(x).electrical_w(a) - p, x0,
                          bounds=([0.0, 0.2, 0.0, 0.0, 0.0], [np.inf, 1.0, np.inf, np.inf, np.inf]), x_scale=x0)
    return model(found.x)
