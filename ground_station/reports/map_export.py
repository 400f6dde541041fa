"""A plan as GeoJSON for any map viewer: the walls, every UAV's constellation poses and
its path from its start through them, and the fence, in WGS84 ([lon, lat])."""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from protocol.geodesy import to_geodetic
from protocol.plan import Plan
from protocol.scene import Origin, building_outlines

FENCE_VERTICES = 72


def _lonlat(origin: Origin, ne: np.ndarray) -> list[list[float]]:
    ne = np.atleast_2d(np.asarray(ne, float))
    lat, lon, _ = to_geodetic(origin, ne[:, 0], ne[:, 1])
    return [[round(float(o), 8), round(float(a), 8)] for a, o in zip(np.atleast_1d(lat), np.atleast_1d(lon))]


def _feature(geometry: str, coords, **props) -> dict:
    return {"type": "Feature", "properties": props, "geometry": {"type": geometry, "coordinates": coords}}


def _east_north(ne: np.ndarray) -> list[list[float]]:
    ne = np.atleast_2d(np.asarray(ne, float))
    return [[round(float(e), 3), round(float(n), 3)] for n, e in ne]


def plan_geojson(plan: Plan, origin: Origin) -> dict:
    return {"type": "FeatureCollection", "features": plan_features(plan, lambda ne: _lonlat(origin, ne))}


def plan_features(plan: Plan, coords: Callable[[np.ndarray], list]) -> list[dict]:
    """The plan's walls, poses, paths and fence, their positions by ``coords`` (north,
    east in, GeoJSON positions out)."""
    segment_of = {c.id: c.segment for c in plan.constellations}
    features = [_feature("LineString", coords([s.start, s.end]), kind="wall", segment=s.id,
                         length_m=round(s.length_m, 2)) for s in plan.segments]
    for team in plan.teams:
        for member, uav in enumerate(team.uavs):
            poses = [plan.constellation(cid).poses[member] for cid in team.order]
            for cid, p in zip(team.order, poses):
                features.append(_feature("Point", coords([p.north_m, p.east_m])[0], kind="pose",
                                         constellation=cid, segment=segment_of[cid], uav=uav, team=team.id,
                                         yaw_deg=p.yaw_deg, altitude_m=plan.altitude_m(p)))
            path = np.array([team.start[member]] + [[p.north_m, p.east_m] for p in poses])
            features.append(_feature("LineString", coords(path), kind="path", uav=uav, team=team.id))
    if plan.fence_m is not None:
        for team in plan.teams:
            for member, uav in enumerate(team.uavs):
                a = np.linspace(0, 2 * math.pi, FENCE_VERTICES + 1)
                ring = np.asarray(team.start[member]) + plan.fence_m * np.column_stack([np.cos(a), np.sin(a)])
                features.append(_feature("Polygon", [coords(ring)], kind="fence", uav=uav,
                                         radius_m=plan.fence_m))
    return features


def live_map(plan: Plan) -> dict:
    """The live view's map of a plan: its buildings and plan features in WGS84
    ([lon, lat]) when the plan has an origin, else in the mission frame ([east, north])."""
    coords = (lambda ne: _lonlat(plan.origin, ne)) if plan.origin is not None else _east_north
    buildings = [_feature("Polygon", [coords(np.vstack([outline, outline[:1]]))], kind="building",
                          height_m=round(height, 2))
                 for outline, height in building_outlines(plan.cuboids, plan.polygons)]
    o = plan.origin
    return {"crs": "wgs84" if o is not None else "local",
            "origin": None if o is None else {"lat_deg": o.lat_deg, "lon_deg": o.lon_deg, "alt_amsl_m": o.alt_amsl_m},
            "features": buildings + plan_features(plan, coords),
            "min_team_separation_m": plan.min_team_separation_m if len(plan.teams) > 1 else None,
            "teams": [{"id": t.id, "uavs": list(t.uavs), "order": list(t.order)} for t in plan.teams]}
