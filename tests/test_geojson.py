"""protocol/geojson.py and the walls of map footprints (ground_station/planning/surfaces.py: union_walls)."""
import json

import numpy as np
import pytest
from shapely.geometry import LineString, Polygon
from shapely.ops import unary_union

from ground_station.planning.planner import make_plan
from ground_station.planning.surfaces import visible_segments
from protocol.errors import SceneError
from protocol.scene import load_scene, parse_scene

from conftest import ROOT
from test_scene import BASE

pytestmark = pytest.mark.unit
BLOCK = ROOT / "scenes" / "geo_block.yaml"


def test_the_shipped_block_plans_exactly_the_walls_of_its_union_boundary():
    scene = load_scene(BLOCK)
    assert len(scene.polygons) == 6, "five Polygon buildings and one MultiPolygon part; the street lamp is skipped"
    union = unary_union([Polygon(f.points) for f in scene.polygons])
    boundary = unary_union([LineString(g.exterior.coords) for g in union.geoms])   # courtyards filled
    walls = visible_segments(scene)
    assert sum(w.length_m for w in walls) == pytest.approx(boundary.length, abs=0.05)
    for w in walls:
        assert boundary.distance(LineString([w.start, w.end])) < 1e-6
        mid = (np.add(w.start, w.end)) / 2
        outside = mid + 0.5 * w.normal
        assert not union.contains(Polygon([outside + d for d in ((0, 0), (0.01, 0), (0, 0.01))])), "normals face out"
    from shapely.geometry import Point
    shared_wall = Point(-32.5, 17.0)                    # the middle of the wall between the row houses
    assert min(LineString([w.start, w.end]).distance(shared_wall) for w in walls) > 5.0, "no wall between them"


@pytest.mark.heavy
def test_a_geojson_alone_plans_around_its_centroid_with_wgs84_poses():
    plan = make_plan(load_scene(ROOT / "scenes" / "geo_block.geojson"))
    assert plan.origin is not None and plan.origin.alt_amsl_m == 0.0 and plan.version == 2
    assert all(p.lat_deg is not None for c in plan.constellations for p in c.poses)
    assert len(plan.segments) == len(make_plan(load_scene(BLOCK)).segments), "the same walls"


def _geojson(tmp_path, features, origin=True):
    (tmp_path / "b.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": features}))
    doc = {**BASE, "geojson": "b.geojson", "start": [[-100, -100], [-100, -90]]}
    del doc["cuboids"]
    if origin:
        doc["origin"] = {"lat_deg": 47.0, "lon_deg": 8.0}
    return doc


def _feature(ring, kind="Polygon", height=10):
    coords = [ring] if kind == "Polygon" else [[ring]]
    return {"type": "Feature", "properties": {"height": height}, "geometry": {"type": kind, "coordinates": coords}}


SQUARE = [[8.0, 47.0], [8.0003, 47.0], [8.0003, 47.0002], [8.0, 47.0002], [8.0, 47.0]]


@pytest.mark.parametrize("features, needle", [
    ([], "no buildings"),
    ([{"type": "Feature", "properties": {}, "geometry": {"type": "Point", "coordinates": [8.0, 47.0]}},
      {"type": "Feature", "properties": {}, "geometry": {"type": "LineString", "coordinates": [[8, 47], [8.1, 47]]}}],
     "no buildings: no Polygon or MultiPolygon feature (found 1 LineString, 1 Point)"),
    ([_feature([[8.0, 47.0], [8.0003, 47.0002], [8.0003, 47.0], [8.0, 47.0002], [8.0, 47.0]])],
     "features[0].geometry.coordinates: not a simple polygon: Self-intersection"),
    ([_feature([[47.0, 8.0], [47.0, 98.0], [47.0003, 98.0], [47.0, 8.0]])], "latitude 98 is beyond 90"),
    ([_feature([[p[1], p[0]] for p in SQUARE])], "[lat, lon] where GeoJSON has [lon, lat]"),
    ([_feature(SQUARE, height=None)], "features[0].properties.height: missing"),
])
def test_bad_map_data_is_refused_with_the_reason(tmp_path, features, needle):
    with pytest.raises(SceneError) as err:
        parse_scene(_geojson(tmp_path, features), tmp_path)
    assert needle in str(err.value) and "b.geojson" in str(err.value)


def test_a_geojson_scene_needs_an_origin(tmp_path):
    with pytest.raises(SceneError, match="geojson: needs `origin`"):
        parse_scene(_geojson(tmp_path, [_feature(SQUARE)], origin=False), tmp_path)


def test_heights_from_strings_and_levels_and_multipolygons(tmp_path):
    f = _feature(SQUARE, kind="MultiPolygon", height="12.5 m")
    g = {**_feature([[8.001, 47.0], [8.0013, 47.0], [8.0013, 47.0002], [8.001, 47.0]]), "properties": {
        "building:levels": 4}}
    s = parse_scene(_geojson(tmp_path, [f, g]), tmp_path)
    assert [p.height_m for p in s.polygons] == [12.5, 12.0]
    assert abs(Polygon(s.polygons[0].points).area - 22.7 * 22.2) < 20, "about 23 m by 22 m"
