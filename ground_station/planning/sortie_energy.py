"""What a team's sortie legs cost in time and energy: the vehicle's power model
(protocol.power_model, the scene's ``battery.power``) over each part as it is flown, in
the scene's wind.

- the take-off climbs at MPC_TKO_SPEED to the first constellation's altitude, then flies out;
- a leg between constellations climbs first where the next is higher (at the climb
  rate), then flies at its mean ground velocity against the wind; descents are flown
  along the leg and cost nothing extra;
- a hold and capture hovers in the wind;
- the way home flies at the lowest altitude that clears the roofs on the way
  (:func:`home_altitude_m`), descending on the way where it can, and lands as PX4
  lands (MPC_Z_V_AUTO_DN, then MPC_LAND_SPEED below MPC_LAND_ALT1).

Every UAV of the team is priced and the hungriest counts. Gusts are averaged over their
spread (:meth:`protocol.power_model.PowerModel.mean_w`). The agents price their own way
home with the same :class:`protocol.flight_energy.Conditions`.
"""
from __future__ import annotations

import numpy as np

from protocol import px4
from protocol.flight_energy import CLIMB_M_S, HOME_ENERGY_FACTOR, HOME_MARGIN_PCT, Conditions
from protocol.scene import Battery

from .roof_clearance import ROOF_CLEARANCE_M, Roofs
from .sorties import LANDING_SETTLE_S, TAKEOFF_SETTLE_S, LegCosts, SortieModel

MIN_HOME_ALTITUDE_M = 20.0      # the way home no lower: the downward cameras keep their overlap
HOLD_S_PER_GUST_M_S = 1.0       # a hold in gusts takes longer to settle: 3 s in still air, 4.3 s with 1.5 m/s
                                # gusts (mean of a far_building_wind run's holds after the first of each sortie)


def sortie_model(battery: Battery, conditions: Conditions, capture_s: float) -> SortieModel:
    """The settling after the take-off hovers; a sortie fits when the agents' rule for going
    home (protocol.flight_energy: HOME_ENERGY_FACTOR, HOME_MARGIN_PCT) would let it end."""
    hover_w = conditions.hover_w()
    return SortieModel(TAKEOFF_SETTLE_S, 0.0, capture_s, battery.swap_s, battery.capacity_j * (1.0 - battery.reserve),
                       capture_j=capture_s * hover_w, pack_j=battery.capacity_j, home_factor=HOME_ENERGY_FACTOR,
                       margin_j=HOME_MARGIN_PCT / 100.0 * battery.capacity_j, takeoff_j=TAKEOFF_SETTLE_S * hover_w)


def home_altitude_m(roofs: Roofs, poses_ne: np.ndarray, home_ne: np.ndarray, flight_altitude_m: float) -> float:
    """The lowest altitude the way home from ``poses_ne`` clears every roof at."""
    roof = roofs.highest_under(np.concatenate([poses_ne, home_ne]))
    return max(min(MIN_HOME_ALTITUDE_M, flight_altitude_m), roof + ROOF_CLEARANCE_M if roof > 0 else 0.0)


def leg_costs(start: np.ndarray, poses: np.ndarray, altitudes: np.ndarray, home_alt: np.ndarray, times: np.ndarray,
              conditions: Conditions) -> LegCosts:
    """``start`` (k, 2), ``poses`` (n, k, 2) and their capture ``altitudes`` (n, k),
    ``home_alt`` (n,) the way home's from each, ``times`` (n+1)x(n+1) the horizontal legs'."""
    n = len(poses)
    ne = np.concatenate([start[None], poses])                      # (n+1, k, 2)
    alt = np.concatenate([np.zeros((1, altitudes.shape[1])), altitudes])     # row 0 climbs from the ground
    climb_w = conditions.vertical_w(-CLIMB_M_S)
    t_out = np.zeros((n + 1, n + 1))
    e_out = np.zeros((n + 1, n + 1))
    for i in range(n + 1):
        dt = np.maximum(times[i], 1e-3)[:, None]                   # (n+1, 1)
        ground = (ne - ne[i]) / dt[:, :, None]                     # (n+1, k, 2) mean velocity per UAV
        v = np.concatenate([ground, np.zeros((*ground.shape[:2], 1))], axis=2)
        climb_s = np.maximum(alt - alt[i], 0.0) / CLIMB_M_S         # (n+1, k): up to the higher one first
        e = times[i][:, None] * conditions.watts(v) + climb_s * climb_w
        t_out[i], e_out[i] = times[i] + climb_s.max(axis=1), e.max(axis=1)
    t_home, e_home = _home(ne, alt, home_alt, times[0], conditions)
    t_out[1:, 0], e_out[1:, 0] = t_home, e_home
    t_out[0, 0] = e_out[0, 0] = 0.0
    return LegCosts(t_out, e_out)


def _home(ne: np.ndarray, alt: np.ndarray, home_alt: np.ndarray, times_out: np.ndarray,
          conditions: Conditions) -> tuple[np.ndarray, np.ndarray]:
    """The way home from each constellation (as long as the way out), and the landing."""
    ways = [way_home(ne[0], ne[j], alt[j], times_out[j], home_alt[j - 1], conditions) for j in range(1, len(ne))]
    return tuple(np.array(ways).reshape(-1, 2).T)


def way_home(start: np.ndarray, poses_ne: np.ndarray, altitudes: np.ndarray, fly_s: float, home_alt_m: float,
             conditions: Conditions) -> tuple[float, float]:
    """(seconds, joules) home from a constellation at ``home_alt_m``, landed and disarmed."""
    t, e = conditions.way_home(start - poses_ne, fly_s, altitudes, home_alt_m)
    return t + LANDING_SETTLE_S, e + LANDING_SETTLE_S * conditions.hover_w()


CLIMB_ENERGY = 1.3              # the time-based model's climb: about this much more than a hover


def by_time(times: np.ndarray, battery: Battery, altitude_m: float, capture_altitude_m: float | None,
            capture_s: float) -> tuple[LegCosts, SortieModel]:
    """The sortie model by time, before the energy model: every second at a hover's power,
    a climb at CLIMB_ENERGY of it, the way home as long as the way out and at the flight
    altitude, the landing at MPC_LAND_SPEED. The baseline that benchmarks/energy.py compares with."""
    hover_w = battery.power.hover_w
    climb_home = max(altitude_m - (capture_altitude_m if capture_altitude_m is not None else altitude_m), 0.0)
    takeoff_s = altitude_m / CLIMB_M_S * CLIMB_ENERGY + TAKEOFF_SETTLE_S
    landing_s = climb_home / CLIMB_M_S * CLIMB_ENERGY + altitude_m / px4.MPC_LAND_SPEED + LANDING_SETTLE_S
    costs = LegCosts.of_times(times, hover_w)
    costs.energy_j[0, 1:] += takeoff_s * hover_w
    costs.energy_j[1:, 0] += landing_s * hover_w
    return costs, SortieModel(takeoff_s, landing_s, capture_s, battery.swap_s,
                              battery.capacity_j * (1.0 - battery.reserve), capture_j=capture_s * hover_w,
                              pack_j=battery.capacity_j, priced_climbs=False)
