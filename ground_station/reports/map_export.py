"""A plan as GeoJSON for any map viewer: the walls, every UAV's constellation poses and
its path from its start through them, and the fence, in WGS84 ([lon, lat])."""
from __future__ import annotations

import math

import numpy as np

from protocol.geodesy import to_geodetic
from protocol.plan import Plan
from protocol.scene import Origin

FENCE_VERTICES = 72


def _lonlat(origin: Origin, ne: np.ndarray) -> list[list[float]]:
    ne = np.atleast_2d(np.asarray(ne, float))
    lat, lon, _ = to_geodetic(origin, ne[:, 0], ne[:, 1])
    return [[round(float(o), 8), round(float(a), 8)] for a, o in zip(np.atleast_1d(lat), np.atleast_1d(lon))]


def _feature(geometry: str, coords, **props) -> dict:
    return {"type": "Feature", "properties": props, "geometry": {"type": geometry, "coordinates": coords}}


def plan_geojson(plan: Plan, origin: Origin) -> dict:
    features = [_feature("LineString", _lonlat(origin, [s.start, s.end]), kind="wall", segment=s.id,
                         length_m=round(s.length_m, 2)) for s in plan.segments]
    for team in plan.teams:
        for member, uav in enumerate(team.uavs):
            poses = [plan.constellation(cid).poses[member] for cid in team.order]
            for cid, p in zip(team.order, poses):
                features.append(_feature("Point", _lonlat(origin, [p.north_m, p.east_m])[0], kind="pose",
                                         constellation=cid, uav=uav, team=team.id, yaw_deg=p.yaw_deg,
                                         altitude_m=plan.altitude_m(p)))
            path = np.array([team.start[member]] + [[p.north_m, p.east_m] for p in poses])
            features.append(_feature("LineString", _lonlat(origin, path), kind="path", uav=uav, team=team.id))
    if plan.fence_m is not None:
        for team in plan.teams:
            for member, uav in enumerate(team.uavs):
                a = np.linspace(0, 2 * math.pi, FENCE_VERTICES + 1)
                ring = np.asarray(team.start[member]) + plan.fence_m * np.column_stack([np.cos(a), np.sin(a)])
                features.append(_feature("Polygon", [_lonlat(origin, ring)], kind="fence", uav=uav,
                                         radius_m=plan.fence_m))
    return {"type": "FeatureCollection", "features": features}
