"""A vehicle's own frame and clock, as PX4 gives them, and the mission's.

PX4 reports LOCAL_POSITION_NED around its EKF origin (GPS_GLOBAL_ORIGIN), stamps
telemetry with its boot time, and tells the common clock in SYSTEM_TIME. The agent
maps telemetry into the mission frame and onto the common clock, and setpoints back
into the vehicle's frame; until it knows the origin, the home and the clock it does
not fly.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np

from protocol import px4
from protocol.geodesy import LocalFrame
from protocol.scene import Origin

from .autopilot_client import Telemetry

MIN_TAKEOFF_CLEARANCE_M = 2.0


@dataclass(frozen=True)
class VehicleClock:
    """Common time = boot time + ``offset_s`` (from SYSTEM_TIME: GNSS time on a vehicle,
    the world's time in the simulator, both counted from px4.COMMON_EPOCH_UNIX_S)."""
    offset_s: float

    @classmethod
    def from_system_time(cls, time_unix_usec: int, time_boot_ms: int) -> "VehicleClock":
        return cls(time_unix_usec * 1e-6 - px4.COMMON_EPOCH_UNIX_S - time_boot_ms * 1e-3)

    def common_s(self, boot_s: float) -> float:
        return round(boot_s + self.offset_s, 3)          # time_boot_ms: a millisecond is the resolution

    def boot_s(self, common_s: float) -> float:
        return common_s - self.offset_s


@dataclass(frozen=True)
class VehicleFrame:
    """The vehicle's EKF origin and home, in the mission frame around ``mission_origin``."""
    ekf_origin: Origin
    home_local_ned_m: np.ndarray
    mission_origin: Origin
    local: LocalFrame

    @classmethod
    def of(cls, ekf_origin: Origin, home_local_ned_m, mission_origin: Origin) -> "VehicleFrame":
        return cls(ekf_origin, np.asarray(home_local_ned_m, float), mission_origin,
                   LocalFrame.of(ekf_origin, mission_origin))

    def for_mission(self, mission_origin: Origin) -> "VehicleFrame":
        return self if mission_origin == self.mission_origin else VehicleFrame.of(
            self.ekf_origin, self.home_local_ned_m, mission_origin)

    @cached_property
    def home_ned_m(self) -> np.ndarray:
        """Home in the mission frame."""
        return self.local.to_mission(self.home_local_ned_m)

    def telemetry(self, raw: Telemetry, clock: VehicleClock) -> Telemetry:
        """LOCAL_POSITION_NED (own frame, boot time) in the mission frame and the common clock."""
        p = self.local.to_mission((raw.north_m, raw.east_m, raw.down_m))
        v = self.local.vector_to_mission((raw.vn_m_s, raw.ve_m_s, raw.vd_m_s))
        return replace(raw, t_s=clock.common_s(raw.t_s), north_m=float(p[0]), east_m=float(p[1]),
                       down_m=float(p[2]), vn_m_s=float(v[0]), ve_m_s=float(v[1]), vd_m_s=float(v[2]))

    def heading_to_mission(self, yaw_rad: float) -> float:
        return _wrap(yaw_rad + self.local.yaw_offset_rad)

    def setpoint_to_local(self, vn: float, ve: float, vd: float, yaw_rad: float) -> tuple[float, float, float, float]:
        v = self.local.vector_to_local((vn, ve, vd))
        return float(v[0]), float(v[1]), float(v[2]), _wrap(yaw_rad - self.local.yaw_offset_rad)

    def takeoff_amsl_m(self, altitude_m: float) -> float:
        """NAV_TAKEOFF's altitude (AMSL, as PX4 takes it) for the mission's flight altitude
        above the mission origin's ground; at least a little above the vehicle's own home."""
        home_amsl = self.ekf_origin.alt_amsl_m - float(self.home_local_ned_m[2])
        return max(self.mission_origin.alt_amsl_m + altitude_m, home_amsl + MIN_TAKEOFF_CLEARANCE_M)


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
