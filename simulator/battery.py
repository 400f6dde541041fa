"""Each vehicle's battery: a 4S LiPo pack drained by the power the quadrotor draws.

The rotors' power is their shaft power (yaw torque times speed, summed over the four)
plus the work the thrust does against the air (climbing, pushing into wind), through
the drive's efficiency, plus the avionics. Its capacity is what a hover on a full pack
uses in the scene's ``battery.endurance_s``: hover, forward flight, climbs and wind all
drain it at their own rates. The terminal voltage sags with the current across the
pack's internal resistance.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.power_model import PowerModel

from .quadrotor import QuadParams, QuadState, rotation_matrices


@dataclass(frozen=True)
class BatterySpec:
    endurance_s: float = 1200.0          # hover on a full pack
    cells: int = 4
    cell_full_v: float = 4.2
    cell_empty_v: float = 3.5
    internal_ohm: float = 0.025
    drive_efficiency: float = 0.7        # motors and ESCs: electrical to shaft power
    avionics_w: float = 6.0              # flight controller, companion computer, radios, cameras


def rotor_power_w(q: QuadParams, state: QuadState, wind_m_s: np.ndarray) -> np.ndarray:
    """Shaft power and the thrust's work against the air, per vehicle (W)."""
    thrust = q.thrust_coeff_n_s2 * state.motor ** 2                       # (N, 4) N
    shaft = (q.torque_ratio_m * thrust * state.motor).sum(axis=1)
    up = -rotation_matrices(state.quat)[:, :, 2]                          # the thrust's direction (NED)
    work = np.einsum("ni,ni->n", up * thrust.sum(axis=1)[:, None], state.vel - wind_m_s)
    return shaft + np.maximum(work, 0.0)


def power_model(q: QuadParams, spec: BatterySpec) -> PowerModel:
    """The steady-flight power model (protocol.power_model) of this airframe and drive:
    four rotors of thrust T/4 each turn at sqrt(T / 4k) against a torque kq T / 4."""
    rotor = q.torque_ratio_m / (2.0 * math.sqrt(q.thrust_coeff_n_s2) * spec.drive_efficiency)
    return PowerModel(mass_kg=q.mass_kg, rotor_w_per_n1p5=rotor,
                      drive_efficiency=spec.drive_efficiency, drag_linear_n_s_m=q.drag_linear_n_s_m,
                      drag_quadratic_n_s2_m2=q.drag_quadratic_n_s2_m2, avionics_w=spec.avionics_w)


def hover_power_w(q: QuadParams, spec: BatterySpec) -> float:
    """The electrical power of a hover in still air."""
    return power_model(q, spec).hover_w


class Batteries:
    """Every vehicle's pack: its charge (fraction), voltage and current."""

    def __init__(self, spec: BatterySpec, quad: QuadParams, n: int, charge: float = 1.0) -> None:
        self.spec, self.quad = spec, quad
        self.capacity_j = hover_power_w(quad, spec) * spec.endurance_s
        self.charge = np.full(n, float(charge))
        self.voltage_v = np.full(n, self._open_circuit_v(self.charge))
        self.current_a = np.zeros(n)
        self.used_mah = np.zeros(n)

    def _open_circuit_v(self, charge: np.ndarray) -> np.ndarray:
        s = self.spec
        return s.cells * (s.cell_empty_v + (s.cell_full_v - s.cell_empty_v) * np.sqrt(np.clip(charge, 0.0, 1.0)))

    def step(self, dt_s: float, state: QuadState, wind_m_s: np.ndarray, armed: np.ndarray) -> None:
        """Drain every pack for ``dt_s`` at the power its vehicle draws now."""
        s = self.spec
        power = np.where(armed, rotor_power_w(self.quad, state, wind_m_s) / s.drive_efficiency, 0.0) + s.avionics_w
        emf = self._open_circuit_v(self.charge)
        sag = np.maximum(emf ** 2 - 4.0 * power * s.internal_ohm, 0.0)
        self.voltage_v = 0.5 * (emf + np.sqrt(sag))
        self.current_a = power / self.voltage_v
        self.charge = np.maximum(self.charge - power * dt_s / self.capacity_j, 0.0)
        self.used_mah += self.current_a * dt_s / 3.6

    def swap(self, i: int) -> None:
        """A full pack in vehicle ``i``."""
        self.charge[i], self.used_mah[i], self.current_a[i] = 1.0, 0.0, 0.0
        self.voltage_v[i] = self._open_circuit_v(np.ones(1))[0]
