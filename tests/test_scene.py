"""protocol/scene.py: the scene file's keys, old and new, and their errors."""
import json

import pytest

from protocol.errors import SceneError
from protocol.scene import parse_scene

pytestmark = pytest.mark.unit


BASE = {"name": "t", "flight_altitude_m": 50,
        "camera": {"focal_length_mm": 4.7, "aperture_deg": 60, "resolution_px": 1024},
        "min_resolution_px_per_m": 25, "start": [[0, 0], [0, 10]],
        "cuboids": [{"center": [40, 30], "size": [20, 12], "height_m": 25}]}


def scene(**changes):
    d = json.loads(json.dumps(BASE))
    d.update(changes)
    return parse_scene(d)


@pytest.mark.parametrize("change, needle", [
    ({"colour": 1}, "colour: unknown key"),
    ({"camera": {"focal_length_mm": 4.7, "aperture_deg": 60}}, "camera.resolution_px: missing"),
    ({"cuboids": [{"center": [0, 0], "size": [-1, 3], "height_m": 2}]}, "cuboids[0].size[0]: must be positive"),
    ({"flight_altitude_m": "high"}, "flight_altitude_m: expected a number"),
    ({"start": [[0, 0]]}, "start: needs at least 2 UAVs"),
    ({"start": [[40, 30], [0, 0]]}, "start[0]: [40.0, 30.0] lies inside cuboids[0]"),
    ({"cuboids": [{"center": [0, 0], "size": [1, 1], "height_m": 1, "roof": 2}]}, "cuboids[0].roof: unknown key"),
    ({"min_resolution_px_per_m": float("nan")}, "min_resolution_px_per_m"),
    ({"wind": {"from_deg": 10}}, "wind.speed_m_s: missing"),
    ({"wind": {"speed_m_s": 60}}, "wind.speed_m_s: 60 is above 40"),
    ({"wind": {"speed_m_s": 6, "gusts": 2}}, "wind.gusts: unknown key"),
    ({"battery": {"endurance_s": 600, "power": {"mass_kg": 0}}}, "battery.power.mass_kg: must be positive"),
    ({"battery": {"endurance_s": 600, "power": {"drive_efficiency": 1.5}}}, "battery.power.drive_efficiency"),
    ({"battery": {"endurance_s": 600, "power": {"props": 4}}}, "battery.power.props: unknown key"),
])
def test_scene_errors_name_the_key(change, needle):
    with pytest.raises(SceneError) as err:
        scene(**change)
    assert needle in str(err.value)


def test_the_new_keys_read_with_their_defaults():
    s = scene()
    assert (s.views, s.origin, s.polygons, s.geojson, s.battery, s.teams) == (2, None, (), None, None, 1)
    s = scene(views=3, start=[[0, 0], [0, 5], [0, 10], [10, 0], [10, 5], [10, 10]],
              origin={"lat_deg": 47.3977, "lon_deg": 8.5456, "alt_amsl_m": 488.0},
              battery={"endurance_s": 1200},
              polygons=[{"points": [[0, 60], [30, 60], [30, 70], [10, 70], [10, 85], [0, 85], [0, 60]],
                         "height_m": 18.0}])
    assert s.views == 3 and s.teams == 2 and s.origin.alt_amsl_m == 488.0
    assert s.battery.reserve == 0.2 and s.battery.swap_s == 60.0
    assert len(s.polygons[0].points) == 6, "a closed ring's repeated first point is dropped"


def test_wind_and_a_vehicles_power_read_and_the_plan_carries_them():
    from ground_station.planning.planner import make_plan
    from protocol.plan import parse_plan
    s = scene(wind={"speed_m_s": 6.0, "from_deg": 270.0, "gust_m_s": 2.0},
              battery={"endurance_s": 900, "power": {"mass_kg": 2.2, "avionics_w": 12}})
    assert s.wind.velocity_ned_m_s == pytest.approx([0.0, 6.0, 0.0]), "from the west: blowing east"
    assert s.battery.power.mass_kg == 2.2 and s.battery.power.drag_linear_n_s_m == 0.15
    again = parse_plan(json.loads(make_plan(s).to_json()))
    assert again.wind == s.wind and again.battery == s.battery


def test_a_geojson_scene_resolves_its_path_and_needs_an_origin(tmp_path):
    ring = [[8.001, 47.001], [8.0013, 47.001], [8.0013, 47.0012], [8.001, 47.0012], [8.001, 47.001]]
    (tmp_path / "blocks.geojson").write_text(json.dumps({"type": "Feature", "properties": {"height": 9},
                                                         "geometry": {"type": "Polygon", "coordinates": [ring]}}))
    s = parse_scene({**json.loads(json.dumps(BASE)), "geojson": "blocks.geojson",
                     "origin": {"lat_deg": 47.0, "lon_deg": 8.0}}, tmp_path)
    assert s.geojson == tmp_path / "blocks.geojson" and s.origin.alt_amsl_m == 0.0
    assert len(s.polygons) == 1 and s.polygons[0].height_m == 9.0


@pytest.mark.parametrize("change, needle", [
    ({"views": 5}, "views: 5 is above 4"),
    ({"views": 1}, "views: 1 is below 2"),
    ({"views": 3}, "start: needs at least 3 UAVs for 3 views"),
    ({"start": [[0, 0], [0, 5], [0, 10]]}, "start: 3 UAVs do not make teams of 2"),
    ({"geojson": "x.geojson"}, "geojson: needs `origin`"),
    ({"origin": {"lat_deg": 95.0, "lon_deg": 8.0}}, "origin.lat_deg: 95 is above 90"),
    ({"origin": {"lat_deg": 47.0}}, "origin.lon_deg: missing key"),
    ({"battery": {"endurance_s": 0}}, "battery.endurance_s: must be positive"),
    ({"battery": {"endurance_s": 600, "reserve": 1.5}}, "battery.reserve: 1.5 is above 0.9"),
    ({"polygons": [{"points": [[0, 0], [10, 10], [10, 0], [0, 10]], "height_m": 5}]},
     "polygons[0].points: not a simple polygon: Self-intersection"),
    ({"polygons": [{"points": [[0, 0], [10, 0]], "height_m": 5}]}, "polygons[0].points: needs at least 3 entries"),
    ({"polygons": [{"points": [[0, 0], [1, 1], [2, 2]], "height_m": 5}]}, "polygons[0].points"),
    ({"cuboids": None, "polygons": None}, "cuboids: expected a list"),
])
def test_new_key_errors_name_the_key(change, needle):
    with pytest.raises(SceneError) as err:
        scene(**change)
    assert needle in str(err.value)


def test_a_scene_without_buildings_is_refused():
    d = json.loads(json.dumps(BASE))
    del d["cuboids"]
    with pytest.raises(SceneError, match="cuboids: missing key"):
        parse_scene(d)
