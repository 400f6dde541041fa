"""What flying costs: the vehicle's power (protocol.power_model) in the wind, over the
parts of a flight as PX4 flies them. The planner prices its sorties with it and each
agent its own way home, so the two count alike."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import px4
from .power_model import PowerModel
from .scene import Battery, Wind

CLIMB_M_S = 3.0                 # MPC_TKO_SPEED and MPC_Z_VEL_MAX_UP: take-offs and climbs
DESCENT_M_S = 1.5               # MPC_Z_VEL_MAX_DN: a descent flown along a leg
HOME_ENERGY_FACTOR, HOME_MARGIN_PCT = 1.05, 1.0  # an agent goes home while its pack holds this much of the
                                                 # way home and this (% of a pack) over the reserve


@dataclass(frozen=True)
class Conditions:
    """The vehicle and the air it flies in."""
    power: PowerModel
    wind_ned_m_s: np.ndarray
    gust_m_s: float = 0.0

    @classmethod
    def of(cls, battery: Battery, wind: Wind | None) -> "Conditions":
        if wind is None:
            return cls(battery.power, np.zeros(3))
        return cls(battery.power, wind.velocity_ned_m_s, wind.gust_m_s)

    def watts(self, ground_velocity_ned_m_s: np.ndarray) -> np.ndarray:
        return self.power.mean_w(np.asarray(ground_velocity_ned_m_s, float) - self.wind_ned_m_s, self.gust_m_s)

    def hover_w(self) -> float:
        return float(self.watts(np.zeros(3)))

    def vertical_w(self, down_m_s: float) -> float:
        return float(self.watts(np.array([0.0, 0.0, down_m_s])))

    def landing(self, height_m: float) -> tuple[float, float]:
        """(seconds, joules) of PX4's landing descent from ``height_m``."""
        pieces = px4.landing_profile(height_m)
        return sum(t for t, _ in pieces), sum(t * self.vertical_w(rate) for t, rate in pieces)

    def way_home(self, to_home_ne_m: np.ndarray, fly_s: float, height_m: np.ndarray,
                 home_altitude_m: float) -> tuple[float, float]:
        """(seconds, joules) home and down for the hungriest of UAVs ``to_home_ne_m`` (k, 2)
        from home, at ``height_m`` (k,), flying ``fly_s``: a climb first if the way home is
        higher, the flight (descending on the way where it is lower), PX4's landing."""
        fly_s = max(fly_s, 1e-3)
        v = np.column_stack([np.asarray(to_home_ne_m, float) / fly_s, np.zeros(len(height_m))])
        height_m = np.asarray(height_m, float)
        climb_s = max(home_altitude_m - float(height_m.min()), 0.0) / CLIMB_M_S
        arrive_m = max(home_altitude_m, float(height_m.max()) - DESCENT_M_S * fly_s)
        land_s, land_j = self.landing(arrive_m)
        fly_j = fly_s * float(self.watts(v).max())
        return climb_s + fly_s + land_s, climb_s * self.vertical_w(-CLIMB_M_S) + fly_j + land_j
