"""The scene file (design.md, fixed): buildings as cuboids, the camera, the start.

:func:`load_scene` validates every key and raises :class:`SceneError` naming the key
and the problem; unknown keys are errors.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from protocol.downward_camera import DownwardCamera
from protocol.errors import SceneError


@dataclass(frozen=True)
class Camera:
    """The forward-facing capture camera of paper Fig. 2 (1D model)."""
    focal_length_mm: float
    aperture_deg: float
    resolution_px: int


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


@dataclass(frozen=True)
class Scene:
    name: str
    flight_altitude_m: float
    camera: Camera
    min_resolution_px_per_m: float
    weights: tuple[float, float]          # (w1 depth, w2 match), Eq. 5
    start: tuple[tuple[float, float], ...]
    cuboids: tuple[Cuboid, ...]
    min_distance_m: float = 5.0           # clearance between a camera and its wall
    min_baseline_m: float = 2.0           # clearance between the two UAVs
    downward_camera: DownwardCamera = field(default_factory=DownwardCamera)


_TOP = {"name", "flight_altitude_m", "camera", "min_resolution_px_per_m", "weights", "start",
        "cuboids", "min_distance_m", "min_baseline_m", "downward_camera"}
_REQUIRED = {"name", "flight_altitude_m", "camera", "min_resolution_px_per_m", "start", "cuboids"}


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene YAML file."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise SceneError(f"{path}: {exc.strerror}") from None
    except UnicodeDecodeError as exc:
        raise SceneError(f"{path}: not UTF-8 text (byte {exc.start})") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SceneError(f"{path}: not valid YAML ({exc})") from None
    try:
        return parse_scene(data)
    except SceneError as exc:
        raise SceneError(f"{path}: {exc}") from None


def parse_scene(data: Any) -> Scene:
    m = _mapping(data, "scene", _TOP, _REQUIRED)
    camera = _mapping(m["camera"], "camera", {"focal_length_mm", "aperture_deg", "resolution_px"})
    weights = _mapping(m.get("weights", {"depth": 1.0, "match": 1.0}), "weights", {"depth", "match"})
    down = _mapping(m.get("downward_camera", {}), "downward_camera",
                    {"hfov_deg", "width_px", "height_px"}, set())
    aperture = _number(camera["aperture_deg"], "camera.aperture_deg", positive=True)
    if aperture >= 180:
        raise SceneError(f"camera.aperture_deg: {aperture} must be below 180")
    cuboids = tuple(_cuboid(c, f"cuboids[{i}]") for i, c in enumerate(_list(m["cuboids"], "cuboids")))
    starts = _list(m["start"], "start")
    if len(starts) < 2:
        raise SceneError(f"start: needs at least two positions (leader first), got {len(starts)}")
    start = tuple(_pair(p, f"start[{i}]") for i, p in enumerate(starts))
    scene = Scene(
        name=_string(m["name"], "name"),
        flight_altitude_m=_number(m["flight_altitude_m"], "flight_altitude_m", positive=True),
        camera=Camera(_number(camera["focal_length_mm"], "camera.focal_length_mm", positive=True),
                      aperture, int(_number(camera["resolution_px"], "camera.resolution_px",
                                            positive=True, integer=True))),
        min_resolution_px_per_m=_number(m["min_resolution_px_per_m"], "min_resolution_px_per_m",
                                        positive=True),
        weights=(_number(weights.get("depth", 1.0), "weights.depth", nonnegative=True),
                 _number(weights.get("match", 1.0), "weights.match", nonnegative=True)),
        start=start, cuboids=cuboids,
        min_distance_m=_number(m.get("min_distance_m", 5.0), "min_distance_m", positive=True),
        min_baseline_m=_number(m.get("min_baseline_m", 2.0), "min_baseline_m", positive=True),
        downward_camera=DownwardCamera(
            int(_number(down.get("width_px", 640), "downward_camera.width_px", positive=True, integer=True)),
            int(_number(down.get("height_px", 480), "downward_camera.height_px", positive=True, integer=True)),
            _number(down.get("hfov_deg", 60.0), "downward_camera.hfov_deg", positive=True)))
    for i, p in enumerate(scene.start):
        for j, c in enumerate(scene.cuboids):
            if c.contains(np.array(p)):
                raise SceneError(f"start[{i}]: {list(p)} lies inside cuboids[{j}]")
    return scene


def _mapping(value: Any, key: str, allowed: set[str], required: set[str] | None = None) -> dict:
    if not isinstance(value, dict):
        raise SceneError(f"{key}: expected a mapping, got {type(value).__name__}")
    for k in value:
        if k not in allowed:
            raise SceneError(f"{key}.{k}: unknown key (allowed: {', '.join(sorted(allowed))})"
                             if key != "scene" else f"{k}: unknown key")
    for k in sorted((allowed if required is None else required) - value.keys()):
        raise SceneError(f"{key}.{k}: missing key" if key != "scene" else f"{k}: missing key")
    return value


def _list(value: Any, key: str) -> list:
    if not isinstance(value, list):
        raise SceneError(f"{key}: expected a list, got {type(value).__name__}")
    return value


def _string(value: Any, key: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise SceneError(f"{key}: expected a non-empty string")
    return value


def _number(value: Any, key: str, positive: bool = False, nonnegative: bool = False,
            integer: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SceneError(f"{key}: expected a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or abs(value) > 1e7:
        raise SceneError(f"{key}: {value} is not a usable number")
    if positive and value <= 0:
        raise SceneError(f"{key}: must be positive, got {value:g}")
    if nonnegative and value < 0:
        raise SceneError(f"{key}: must not be negative, got {value:g}")
    if integer and value != int(value):
        raise SceneError(f"{key}: must be a whole number, got {value:g}")
    return value


def _pair(value: Any, key: str, positive: bool = False) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise SceneError(f"{key}: expected [north, east], got {value!r}")
    return (_number(value[0], f"{key}[0]", positive=positive),
            _number(value[1], f"{key}[1]", positive=positive))


def _cuboid(value: Any, key: str) -> Cuboid:
    c = _mapping(value, key, {"center", "size", "yaw_deg", "height_m"}, {"center", "size", "height_m"})
    return Cuboid(center=_pair(c["center"], f"{key}.center"),
                  size=_pair(c["size"], f"{key}.size", positive=True),
                  yaw_deg=_number(c.get("yaw_deg", 0.0), f"{key}.yaw_deg"),
                  height_m=_number(c["height_m"], f"{key}.height_m", positive=True))
