"""The mission frame and WGS84: local NED around a geodetic origin, through ECEF on the
WGS84 ellipsoid (pyproj: EPSG:4979 geodetic, EPSG:4978 geocentric). Altitudes are
taken above mean sea level as PX4 reports them (the ellipsoid height stands for it:
the geoid offset is the same at both ends of any conversion here)."""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache

import numpy as np
from pyproj import Transformer


@dataclass(frozen=True)
class Origin:
    """The mission frame's origin on the ground, WGS84."""
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float

    def to_doc(self) -> dict:
        return {"lat_deg": self.lat_deg, "lon_deg": self.lon_deg, "alt_amsl_m": self.alt_amsl_m}


PX4_SITL_HOME = Origin(47.397742, 8.545594, 488.0)     # PX4 SITL's default home
_TO_ECEF = Transformer.from_crs("EPSG:4979", "EPSG:4978", always_xy=True)
_FROM_ECEF = Transformer.from_crs("EPSG:4978", "EPSG:4979", always_xy=True)


def ecef(lat_deg, lon_deg, alt_m) -> np.ndarray:
    """Geocentric (x, y, z) of geodetic points, stacked on the last axis."""
    lon, lat, alt = np.broadcast_arrays(*(np.asarray(v, float) for v in (lon_deg, lat_deg, alt_m)))
    return np.stack(_TO_ECEF.transform(lon, lat, alt), axis=-1)


@lru_cache(maxsize=256)
def ned_from_ecef(origin: Origin) -> np.ndarray:
    """The rotation taking ECEF vectors into the NED axes at ``origin`` (read-only, cached)."""
    la, lo = np.radians(origin.lat_deg), np.radians(origin.lon_deg)
    sa, ca, so, co = np.sin(la), np.cos(la), np.sin(lo), np.cos(lo)
    r = np.array([[-sa * co, -sa * so, ca], [-so, co, 0.0], [-ca * co, -ca * so, -sa]])
    r.flags.writeable = False
    return r


@lru_cache(maxsize=256)
def _origin_ecef(origin: Origin) -> np.ndarray:
    e = ecef(origin.lat_deg, origin.lon_deg, origin.alt_amsl_m)
    e.flags.writeable = False
    return e


def to_geodetic(origin: Origin, north_m, east_m, down_m=0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lat_deg, lon_deg, alt_amsl_m) of mission-frame points."""
    ned = np.stack(np.broadcast_arrays(*(np.asarray(v, float) for v in (north_m, east_m, down_m))), axis=-1)
    xyz = ned @ ned_from_ecef(origin) + _origin_ecef(origin)
    lon, lat, alt = _FROM_ECEF.transform(xyz[..., 0], xyz[..., 1], xyz[..., 2])
    return lat, lon, alt


def to_mission_frame(origin: Origin, lat_deg, lon_deg, alt_amsl_m=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(north_m, east_m, down_m) of geodetic points (on the origin's ground if no altitude)."""
    alt = origin.alt_amsl_m if alt_amsl_m is None else alt_amsl_m
    d = ecef(lat_deg, lon_deg, alt) - _origin_ecef(origin)
    ned = d @ ned_from_ecef(origin).T
    return ned[..., 0], ned[..., 1], ned[..., 2]


@dataclass(frozen=True)
class LocalFrame:
    """A vehicle's local NED frame (around its EKF origin) in the mission frame:
    ``mission = rotation @ local + offset_m``. Both are tangent frames of one ellipsoid,
    so the map is rigid and exact; the rotation is a few microradians per 100 m apart."""
    rotation: np.ndarray
    offset_m: np.ndarray

    @classmethod
    def of(cls, vehicle_origin: Origin, mission_origin: Origin) -> "LocalFrame":
        r_m, r_v = ned_from_ecef(mission_origin), ned_from_ecef(vehicle_origin)
        return cls(r_m @ r_v.T, r_m @ (_origin_ecef(vehicle_origin) - _origin_ecef(mission_origin)))

    def to_mission(self, local_ned: np.ndarray) -> np.ndarray:
        return self.rotation @ np.asarray(local_ned, float) + self.offset_m

    def to_local(self, mission_ned: np.ndarray) -> np.ndarray:
        return self.rotation.T @ (np.asarray(mission_ned, float) - self.offset_m)

    def vector_to_mission(self, v: np.ndarray) -> np.ndarray:
        return self.rotation @ np.asarray(v, float)

    def vector_to_local(self, v: np.ndarray) -> np.ndarray:
        return self.rotation.T @ np.asarray(v, float)

    @cached_property
    def yaw_offset_rad(self) -> float:
        """Mission-frame heading minus local heading (the meridians' convergence)."""
        return float(np.arctan2(self.rotation[1, 0], self.rotation[0, 0]))


def origin_at(mission_origin: Origin, north_m: float, east_m: float, down_m: float = 0.0) -> Origin:
    """The geodetic point at mission-frame (north, east, down)."""
    lat, lon, alt = to_geodetic(mission_origin, north_m, east_m, down_m)
    return Origin(float(lat), float(lon), float(alt))
