"""The mission frame and WGS84: local NED around a geodetic origin (pymap3d, on the
WGS84 ellipsoid). Altitudes are above mean sea level as PX4 reports them (the
ellipsoid height is taken for it: the geoid offset is the same at both ends of any
conversion here)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d

from .scene import Origin

PX4_SITL_HOME = Origin(47.397742, 8.545594, 488.0)     # PX4 SITL's default home


def to_geodetic(origin: Origin, north_m, east_m, down_m=0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lat_deg, lon_deg, alt_amsl_m) of mission-frame points."""
    return pymap3d.ned2geodetic(north_m, east_m, down_m, origin.lat_deg, origin.lon_deg, origin.alt_amsl_m)


def to_mission_frame(origin: Origin, lat_deg, lon_deg, alt_amsl_m=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(north_m, east_m, down_m) of geodetic points (on the origin's ground if no altitude)."""
    alt = origin.alt_amsl_m if alt_amsl_m is None else alt_amsl_m
    return pymap3d.geodetic2ned(lat_deg, lon_deg, alt, origin.lat_deg, origin.lon_deg, origin.alt_amsl_m)


def _ned_from_ecef(origin: Origin) -> np.ndarray:
    """The rotation taking ECEF vectors into the NED axes at ``origin``."""
    la, lo = np.radians(origin.lat_deg), np.radians(origin.lon_deg)
    sa, ca, so, co = np.sin(la), np.cos(la), np.sin(lo), np.cos(lo)
    return np.array([[-sa * co, -sa * so, ca], [-so, co, 0.0], [-ca * co, -ca * so, -sa]])


@dataclass(frozen=True)
class LocalFrame:
    """A vehicle's local NED frame (around its EKF origin) in the mission frame:
    ``mission = rotation @ local + offset_m``. Both are tangent frames of one ellipsoid,
    so the map is rigid and exact; the rotation is a few microradians per 100 m apart."""
    rotation: np.ndarray
    offset_m: np.ndarray

    @classmethod
    def of(cls, vehicle_origin: Origin, mission_origin: Origin) -> "LocalFrame":
        r_m, r_v = _ned_from_ecef(mission_origin), _ned_from_ecef(vehicle_origin)
        ecef_v = np.array(pymap3d.geodetic2ecef(vehicle_origin.lat_deg, vehicle_origin.lon_deg,
                                                vehicle_origin.alt_amsl_m))
        ecef_m = np.array(pymap3d.geodetic2ecef(mission_origin.lat_deg, mission_origin.lon_deg,
                                                mission_origin.alt_amsl_m))
        return cls(r_m @ r_v.T, r_m @ (ecef_v - ecef_m))

    def to_mission(self, local_ned: np.ndarray) -> np.ndarray:
        return self.rotation @ np.asarray(local_ned, float) + self.offset_m

    def to_local(self, mission_ned: np.ndarray) -> np.ndarray:
        return self.rotation.T @ (np.asarray(mission_ned, float) - self.offset_m)

    def vector_to_mission(self, v: np.ndarray) -> np.ndarray:
        return self.rotation @ np.asarray(v, float)

    def vector_to_local(self, v: np.ndarray) -> np.ndarray:
        return self.rotation.T @ np.asarray(v, float)

    @property
    def yaw_offset_rad(self) -> float:
        """Mission-frame heading minus local heading (the meridians' convergence)."""
        return float(np.arctan2(self.rotation[1, 0], self.rotation[0, 0]))


def origin_at(mission_origin: Origin, north_m: float, east_m: float, down_m: float = 0.0) -> Origin:
    """The geodetic point at mission-frame (north, east, down)."""
    lat, lon, alt = to_geodetic(mission_origin, north_m, east_m, down_m)
    return Origin(float(lat), float(lon), float(alt))
