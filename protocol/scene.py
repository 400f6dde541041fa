"""The scene file (design.md, fixed): buildings, the cameras, the start, and the keys
added since (origin, views, polygons, geojson, battery).

:func:`load_scene` validates every key and raises :class:`SceneError` naming the key
and the problem; unknown keys are errors. Every default of the format is stated here
once.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .document import Reader
from .downward_camera import DownwardCamera
from .power_model import PowerModel
from .errors import SceneError
from .footprint import Footprint, check_outline
from .geodesy import Origin

DEFAULT_VIEWS = 2
MAX_VIEWS = 4
DEFAULT_WEIGHTS = (1.0, 1.0)
DEFAULT_MIN_DISTANCE_M = 5.0       # clearance between a camera and its wall
DEFAULT_MIN_CAPTURE_ALTITUDE_M = 10.0   # the lowest a capture is flown
DEFAULT_MIN_BASELINE_M = 2.0       # clearance between two UAVs of a constellation

_read = Reader(SceneError)


@dataclass(frozen=True)
class Camera:
    """The forward-facing capture camera of paper Fig. 2 on its pitch gimbal:
    ``aperture_deg`` across ``resolution_px`` (the image's width); the image is
    ``height_px`` high (default square), at the same pixel pitch."""
    focal_length_mm: float
    aperture_deg: float
    resolution_px: int
    height_px: int | None = None

    @property
    def rows_px(self) -> int:
        return self.height_px or self.resolution_px

    @property
    def tan_half_h(self) -> float:
        return math.tan(math.radians(self.aperture_deg) / 2)

    @property
    def tan_half_v(self) -> float:
        return self.tan_half_h * self.rows_px / self.resolution_px

    @property
    def focal_px(self) -> float:
        return self.resolution_px / (2 * self.tan_half_h)


DEPTH_MODELS = ("budget", "paper")


@dataclass(frozen=True)
class ErrorBudget:
    """What the depth of a stereo pair's wall point is expected to be off by, beyond the
    paper's bound (docs/captures.md, "The error budget"): the defaults are the measured
    performance of the dense matching and of the relative localization."""
    matching_share: float = 0.075     # dense matching's median error, as a share of Eqs. 3-4's bound
    baseline_m: float = 0.016         # rms error of the baseline's length at a capture (relative position)
    heading_deg: float = 0.02         # rms relative heading left after the images' refinement
    model: str = "budget"             # the planner's J_depth: this whole budget, or the paper's bound alone

    def to_doc(self) -> dict:
        return {"matching_share": self.matching_share, "baseline_m": self.baseline_m,
                "heading_deg": self.heading_deg, "model": self.model}


@dataclass(frozen=True)
class Battery:
    endurance_s: float        # hover flight time on a full battery
    reserve: float            # share of it kept in reserve
    swap_s: float             # time to swap on the ground
    power: PowerModel = field(default_factory=PowerModel)     # what the vehicle draws (docs/sorties.md)

    def to_doc(self) -> dict:
        doc = {"endurance_s": self.endurance_s, "reserve": self.reserve, "swap_s": self.swap_s}
        return doc | ({"power": self.power.to_doc()} if self.power != PowerModel() else {})

    @property
    def capacity_j(self) -> float:
        """The pack's energy: a hover's power for the endurance."""
        return self.power.hover_w * self.endurance_s


@dataclass(frozen=True)
class Wind:
    speed_m_s: float          # the mean wind
    from_deg: float = 0.0     # where it blows from, clockwise from north
    gust_m_s: float = 0.0     # the gusts' standard deviation (horizontal)

    @property
    def velocity_ned_m_s(self) -> np.ndarray:
        """The air's velocity over the ground (NED)."""
        d = math.radians(self.from_deg)
        return -self.speed_m_s * np.array([math.cos(d), math.sin(d), 0.0])

    def to_doc(self) -> dict:
        return {"speed_m_s": self.speed_m_s, "from_deg": self.from_deg, "gust_m_s": self.gust_m_s}


CAPTURE_MODES = ("hold", "fly_through")


@dataclass(frozen=True)
class Capture:
    """How a team captures: ``hold`` (the paper's: it stops, holds, captures) or
    ``fly_through`` (it passes each constellation at up to ``pass_speed_m_s`` and every
    camera fires at one agreed instant; where it passes at rest, it holds still ``settle_s``
    and captures as a hold does); the exposure blurs a moving camera's image."""
    mode: str = "hold"
    exposure_ms: float = 1.0
    pass_speed_m_s: float = 3.0
    settle_s: float = 1.0

    @property
    def fly_through(self) -> bool:
        return self.mode == "fly_through"

    def to_doc(self) -> dict:
        return {"mode": self.mode, "exposure_ms": self.exposure_ms, "pass_speed_m_s": self.pass_speed_m_s,
                "settle_s": self.settle_s}


@dataclass(frozen=True)
class Cuboid:
    center: tuple[float, float]
    size: tuple[float, float]
    yaw_deg: float
    height_m: float

    def corners(self) -> np.ndarray:
        """Footprint corners (north, east), counter-clockwise in the (north, east) plane."""
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        hx, hy = self.size[0] / 2, self.size[1] / 2
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        rot = np.array([[c, -s], [s, c]])
        return local @ rot.T + np.asarray(self.center)

    def contains(self, point: np.ndarray, margin_m: float = 0.0) -> bool:
        c, s = math.cos(math.radians(self.yaw_deg)), math.sin(math.radians(self.yaw_deg))
        d = np.asarray(point, float) - np.asarray(self.center)
        lx, ly = c * d[0] + s * d[1], -s * d[0] + c * d[1]
        return abs(lx) <= self.size[0] / 2 + margin_m and abs(ly) <= self.size[1] / 2 + margin_m

    def to_doc(self) -> dict:
        return {"center": list(self.center), "size": list(self.size), "yaw_deg": self.yaw_deg,
                "height_m": self.height_m}


@dataclass(frozen=True)
class Scene:
    name: str
    flight_altitude_m: float
    camera: Camera
    min_resolution_px_per_m: float
    weights: tuple[float, float]          # (w1 depth, w2 match), Eq. 5
    start: tuple[tuple[float, float], ...]
    cuboids: tuple[Cuboid, ...]
    min_distance_m: float = DEFAULT_MIN_DISTANCE_M
    min_baseline_m: float = DEFAULT_MIN_BASELINE_M
    downward_camera: DownwardCamera = field(default_factory=DownwardCamera)
    views: int = DEFAULT_VIEWS
    origin: Origin | None = None
    polygons: tuple[Footprint, ...] = ()
    geojson: Path | None = None
    battery: Battery | None = None
    wind: Wind | None = None
    min_capture_altitude_m: float = DEFAULT_MIN_CAPTURE_ALTITUDE_M
    error_budget: ErrorBudget = field(default_factory=ErrorBudget)
    capture: Capture = field(default_factory=Capture)

    @property
    def teams(self) -> int:
        return len(self.start) // self.views

    def with_depth_model(self, model: str | None) -> "Scene":
        """The same scene with the planner's J_depth ``model`` (None: as it is)."""
        if model is None:
            return self
        return dataclasses.replace(self, error_budget=dataclasses.replace(self.error_budget, model=model))

    def with_capture_mode(self, mode: str | None) -> "Scene":
        """The same scene captured ``mode`` (hold or fly_through; None: as it is)."""
        if mode is None:
            return self
        return dataclasses.replace(self, capture=dataclasses.replace(self.capture, mode=mode))


def building_outlines(cuboids: tuple[Cuboid, ...], polygons: tuple[Footprint, ...]
                      ) -> list[tuple[np.ndarray, float]]:
    """Every building's outline ((n, 2) north, east, as given) and height: the cuboids',
    then the footprints' (a scene's or a plan's)."""
    return [(c.corners(), c.height_m) for c in cuboids] + \
        [(np.asarray(f.points, float), f.height_m) for f in polygons]


_TOP = {"name", "flight_altitude_m", "camera", "min_resolution_px_per_m", "weights", "start",
        "cuboids", "min_distance_m", "min_baseline_m", "downward_camera", "origin", "views",
        "polygons", "geojson", "battery", "wind", "min_capture_altitude_m", "error_budget", "capture"}
_REQUIRED = {"name", "flight_altitude_m", "camera", "min_resolution_px_per_m", "start"}


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene YAML file, or a GeoJSON file of buildings alone
    (``*.geojson``: :func:`scene_of_geojson`)."""
    if str(path).lower().endswith(".geojson"):
        return scene_of_geojson(path)
    text = _read.read_text(path)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SceneError(f"{path}: not valid YAML ({exc})") from None
    return _read.within(str(path), parse_scene, data, Path(path).parent)


def parse_scene(data: Any, base_dir: Path | None = None) -> Scene:
    """Validate a scene document; ``base_dir`` resolves a relative ``geojson`` path."""
    m = _read.mapping(data, "scene", _TOP, _REQUIRED)
    if not any(k in m for k in ("cuboids", "polygons", "geojson")):
        _read.fail("cuboids", "missing key (a scene needs cuboids, polygons or geojson)")
    views = _read.integer(m.get("views", DEFAULT_VIEWS), "views", DEFAULT_VIEWS, MAX_VIEWS)
    start = _start(m["start"], views)
    cuboids = tuple(_cuboid(c, f"cuboids[{i}]") for i, c in enumerate(_read.list(m.get("cuboids", []), "cuboids")))
    polygons = tuple(_footprint(p, f"polygons[{i}]")
                     for i, p in enumerate(_read.list(m.get("polygons", []), "polygons")))
    origin = _origin(m["origin"]) if "origin" in m else None
    geojson = None
    if "geojson" in m:
        if origin is None:
            _read.fail("geojson", "needs `origin` (the mission frame's origin in WGS84)")
        from .geojson import buildings
        geojson = (base_dir or Path.cwd()) / _read.string(m["geojson"], "geojson")
        polygons += buildings(geojson, origin)
    scene = Scene(
        name=_read.string(m["name"], "name"),
        flight_altitude_m=_read.number(m["flight_altitude_m"], "flight_altitude_m", positive=True),
        camera=_camera(m["camera"]),
        min_resolution_px_per_m=_read.number(m["min_resolution_px_per_m"], "min_resolution_px_per_m",
                                             positive=True),
        weights=_weights(m.get("weights", {})),
        start=start, cuboids=cuboids,
        min_distance_m=_read.number(m.get("min_distance_m", DEFAULT_MIN_DISTANCE_M), "min_distance_m",
                                    positive=True),
        min_baseline_m=_read.number(m.get("min_baseline_m", DEFAULT_MIN_BASELINE_M), "min_baseline_m",
                                    positive=True),
        downward_camera=_downward_camera(m.get("downward_camera", {})),
        views=views, origin=origin, polygons=polygons, geojson=geojson,
        battery=battery(m["battery"], _read) if "battery" in m else None,
        wind=wind(m["wind"], _read) if "wind" in m else None,
        min_capture_altitude_m=_read.number(m.get("min_capture_altitude_m", DEFAULT_MIN_CAPTURE_ALTITUDE_M),
                                            "min_capture_altitude_m", positive=True),
        error_budget=error_budget(m.get("error_budget", {}), _read),
        capture=capture(m.get("capture", {}), _read))
    _check_starts(scene)
    return scene


def _check_starts(scene: Scene) -> None:
    from shapely.geometry import Point, Polygon
    for i, p in enumerate(scene.start):
        for j, c in enumerate(scene.cuboids):
            if c.contains(np.array(p)):
                _read.fail(f"start[{i}]", f"{list(p)} lies inside cuboids[{j}]")
        for j, f in enumerate(scene.polygons):
            if Polygon(f.points).buffer(1e-6).contains(Point(p)):
                _read.fail(f"start[{i}]", f"{list(p)} lies inside building footprint {j}")


def scene_of_geojson(path: str | Path) -> Scene:
    """A scene from buildings alone: the origin is their centroid on the ground (at 0 m
    above sea level: GeoJSON does not say the ground's altitude; a scene YAML with
    ``origin`` does), the UAVs start 20 m south of the southernmost wall, 10 m apart,
    and the rest are the scene file's defaults."""
    from .geojson import centroid, footprints, load_features
    features = load_features(path)
    lat, lon = _read.within(str(path), centroid, features)
    origin = Origin(round(lat, 7), round(lon, 7), 0.0)
    polygons = _read.within(str(path), footprints, features, origin)
    pts = np.array([p for f in polygons for p in f.points])
    south, mid_east = float(pts[:, 0].min()) - 20.0, float(np.median(pts[:, 1]))
    return parse_scene({"name": Path(path).stem, "flight_altitude_m": 50.0, "camera": dict(PAPER_CAMERA),
                        "min_resolution_px_per_m": 25.0,
                        "start": [[round(south, 2), round(mid_east, 2)], [round(south, 2), round(mid_east + 10, 2)]],
                        "origin": origin.to_doc(), "polygons": [{"points": [list(p) for p in f.points],
                                                                 "height_m": f.height_m} for f in polygons]})


PAPER_CAMERA = {"focal_length_mm": 4.7, "aperture_deg": 60.0, "resolution_px": 1024}


def _start(value: Any, views: int) -> tuple[tuple[float, float], ...]:
    starts = _read.list(value, "start")
    if len(starts) < views:
        _read.fail("start", f"needs at least {views} UAVs for {views} views (leader first), got {len(starts)}")
    if len(starts) % views:
        _read.fail("start", f"{len(starts)} UAVs do not make teams of {views} (views): "
                            f"give a multiple of {views}")
    return tuple(_read.pair(p, f"start[{i}]") for i, p in enumerate(starts))


def _camera(value: Any) -> Camera:
    c = _read.mapping(value, "camera", {"focal_length_mm", "aperture_deg", "resolution_px", "height_px"},
                      {"focal_length_mm", "aperture_deg", "resolution_px"})
    aperture = _read.number(c["aperture_deg"], "camera.aperture_deg", positive=True)
    if aperture >= 180:
        _read.fail("camera.aperture_deg", f"{aperture} must be below 180")
    height = (int(_read.number(c["height_px"], "camera.height_px", positive=True, integer=True))
              if "height_px" in c else None)
    return Camera(_read.number(c["focal_length_mm"], "camera.focal_length_mm", positive=True), aperture,
                  int(_read.number(c["resolution_px"], "camera.resolution_px", positive=True, integer=True)), height)


def _weights(value: Any) -> tuple[float, float]:
    w = _read.mapping(value, "weights", {"depth", "match"})
    return (_read.number(w.get("depth", DEFAULT_WEIGHTS[0]), "weights.depth", lo=0.0),
            _read.number(w.get("match", DEFAULT_WEIGHTS[1]), "weights.match", lo=0.0))


def _downward_camera(value: Any) -> DownwardCamera:
    d = _read.mapping(value, "downward_camera", {"hfov_deg", "width_px", "height_px"})
    default = DownwardCamera()
    return DownwardCamera(
        int(_read.number(d.get("width_px", default.width_px), "downward_camera.width_px", positive=True,
                         integer=True)),
        int(_read.number(d.get("height_px", default.height_px), "downward_camera.height_px", positive=True,
                         integer=True)),
        _read.number(d.get("hfov_deg", default.hfov_deg), "downward_camera.hfov_deg", positive=True))


def _origin(value: Any) -> Origin:
    o = _read.mapping(value, "origin", {"lat_deg", "lon_deg", "alt_amsl_m"}, {"lat_deg", "lon_deg"})
    return Origin(_read.number(o["lat_deg"], "origin.lat_deg", -90.0, 90.0),
                  _read.number(o["lon_deg"], "origin.lon_deg", -180.0, 180.0),
                  _read.number(o.get("alt_amsl_m", 0.0), "origin.alt_amsl_m", -500.0, 9000.0))


def error_budget(value: Any, reader: Reader, strict: bool = True) -> ErrorBudget:
    """The ``error_budget`` of a scene (``strict``: unknown keys refused) or of a plan."""
    d, keys = ErrorBudget(), {"matching_share", "baseline_m", "heading_deg", "model"}
    b = reader.mapping(value, "error_budget", keys) if strict else reader.obj(value, "error_budget")
    num = lambda k, hi: reader.number(b.get(k, getattr(d, k)), f"error_budget.{k}", 0.0, hi)
    model = b.get("model", d.model)
    if model not in DEPTH_MODELS:
        reader.fail("error_budget.model", f"{model!r} is not one of {', '.join(DEPTH_MODELS)}")
    return ErrorBudget(num("matching_share", 1.0), num("baseline_m", 10.0), num("heading_deg", 10.0), model)


def battery(value: Any, reader: Reader) -> Battery:
    """A scene's or a plan's ``battery`` (``reader`` names the document)."""
    b = reader.mapping(value, "battery", {"endurance_s", "reserve", "swap_s", "power"}, {"endurance_s"})
    reserve = reader.number(b.get("reserve", 0.2), "battery.reserve", 0.0, 0.9)
    return Battery(reader.number(b["endurance_s"], "battery.endurance_s", positive=True), reserve,
                   reader.number(b.get("swap_s", 60.0), "battery.swap_s", 0.0),
                   _power(b.get("power", {}), reader))


def _power(value: Any, reader: Reader) -> PowerModel:
    names = {f.name for f in dataclasses.fields(PowerModel)}
    p = reader.mapping(value, "battery.power", names, set())
    out = {k: reader.number(v, f"battery.power.{k}", lo=0.0) for k, v in p.items()}
    if "mass_kg" in out and out["mass_kg"] <= 0:
        reader.fail("battery.power.mass_kg", f"must be positive, got {out['mass_kg']:g}")
    if "drive_efficiency" in out:
        out["drive_efficiency"] = reader.number(out["drive_efficiency"], "battery.power.drive_efficiency", 0.05, 1.0)
    return dataclasses.replace(PowerModel(), **out)


def wind(value: Any, reader: Reader) -> Wind:
    """A scene's or a plan's ``wind``."""
    w = reader.mapping(value, "wind", {"speed_m_s", "from_deg", "gust_m_s"}, {"speed_m_s"})
    return Wind(reader.number(w["speed_m_s"], "wind.speed_m_s", 0.0, 40.0),
                reader.number(w.get("from_deg", 0.0), "wind.from_deg", -360.0, 360.0) % 360.0,
                reader.number(w.get("gust_m_s", 0.0), "wind.gust_m_s", 0.0, 20.0))


def capture(value: Any, reader: Reader) -> Capture:
    """A scene's or a plan's ``capture``."""
    c = reader.mapping(value, "capture", {"mode", "exposure_ms", "pass_speed_m_s", "settle_s"}, set())
    d = Capture()
    return Capture(reader.choice(c.get("mode", d.mode), "capture.mode", CAPTURE_MODES),
                   reader.number(c.get("exposure_ms", d.exposure_ms), "capture.exposure_ms", 0.01, 100.0),
                   reader.number(c.get("pass_speed_m_s", d.pass_speed_m_s), "capture.pass_speed_m_s", 0.0, 15.0),
                   reader.number(c.get("settle_s", d.settle_s), "capture.settle_s", 0.0, 10.0))


def _cuboid(value: Any, key: str) -> Cuboid:
    c = _read.mapping(value, key, {"center", "size", "yaw_deg", "height_m"}, {"center", "size", "height_m"})
    return Cuboid(center=_read.pair(c["center"], f"{key}.center"),
                  size=_read.pair(c["size"], f"{key}.size", positive=True),
                  yaw_deg=_read.number(c.get("yaw_deg", 0.0), f"{key}.yaw_deg"),
                  height_m=_read.number(c["height_m"], f"{key}.height_m", positive=True))


def _footprint(value: Any, key: str) -> Footprint:
    p = _read.mapping(value, key, {"points", "height_m"}, {"points", "height_m"})
    pts = tuple(_read.pair(q, f"{key}.points[{i}]") for i, q in enumerate(_read.list(p["points"], f"{key}.points", 3)))
    if pts[0] == pts[-1]:
        pts = pts[:-1]                      # a closed ring as GeoJSON writes it
    check_outline(pts, f"{key}.points", _read)
    return Footprint(pts, _read.number(p["height_m"], f"{key}.height_m", positive=True))
