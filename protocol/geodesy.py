"""The mission frame and WGS84: local NED around a geodetic origin (pymap3d, on the
WGS84 ellipsoid). Altitudes are above mean sea level as PX4 reports them (the
ellipsoid height is taken for it: the geoid offset is the same at both ends of any
conversion here)."""
from __future__ import annotations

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
