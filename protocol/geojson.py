"""Building footprints from GeoJSON (OpenStreetMap-style exports), into the mission frame.

Polygon and MultiPolygon features are buildings; their height is the ``height``
property in metres (a number, or a string such as "12.5" or "12.5 m"), else
``building:levels`` x 3 m. Coordinates are GeoJSON's [lon, lat]. A hole (a
courtyard) is filled: the formation flies outside the buildings, so a courtyard's
walls are not covered. Other geometries (points, lines) are skipped and counted.
Every problem raises SceneError naming the feature.
"""
from __future__ import annotations

import json
import math
import re
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from .document import Reader
from .errors import SceneError
from .footprint import Footprint, check_outline
from .geodesy import Origin, to_mission_frame

LEVEL_HEIGHT_M = 3.0
MAX_DISTANCE_M = 1_000_000.0      # a footprint farther than this from the origin: a wrong origin or swapped coordinates
_read = Reader(SceneError)


def load_features(path: str | Path) -> list[dict]:
    text = _read.read_text(path)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SceneError(f"{path}: not valid JSON ({exc})") from None
    return _read.within(str(path), _features, doc)


def _features(doc: Any) -> list[dict]:
    d = _read.obj(doc, "geojson")
    if d.get("type") == "FeatureCollection":
        return _read.list(d.get("features"), "features")
    if d.get("type") == "Feature":
        return [d]
    _read.fail("type", f"expected a FeatureCollection or a Feature, got {d.get('type')!r}")


def buildings(path: str | Path, origin: Origin) -> tuple[Footprint, ...]:
    """The building footprints of a GeoJSON file, in the mission frame around ``origin``."""
    return _read.within(str(path), footprints, load_features(path), origin)


def footprints(features: list, origin: Origin) -> tuple[Footprint, ...]:
    out, skipped = [], Counter()
    for i, f in enumerate(features):
        key = f"features[{i}]"
        f = _read.obj(f, key)
        geom = _read.obj(f.get("geometry"), f"{key}.geometry")
        kind = geom.get("type")
        if kind not in ("Polygon", "MultiPolygon"):
            skipped[str(kind)] += 1
            continue
        height = _height(f.get("properties") or {}, key)
        polygons = [geom.get("coordinates")] if kind == "Polygon" else _read.list(geom.get("coordinates"),
                                                                                   f"{key}.geometry.coordinates")
        for j, rings in enumerate(polygons):
            where = f"{key}.geometry.coordinates" + (f"[{j}]" if kind == "MultiPolygon" else "")
            out.append(Footprint(_outline(rings, where, origin), height))
    if not out:
        found = ", ".join(f"{n} {k}" for k, n in sorted(skipped.items())) or "nothing"
        _read.fail("features", f"no buildings: no Polygon or MultiPolygon feature (found {found})")
    return tuple(out)


def _height(props: dict, key: str) -> float:
    for name, scale in (("height", 1.0), ("building:levels", LEVEL_HEIGHT_M)):
        value = props.get(name)
        if isinstance(value, str):
            m = re.fullmatch(r"\s*([0-9]+(?:\.[0-9]+)?)\s*(m)?\s*", value)
            value = float(m.group(1)) if m else None
        if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value > 0:
            return float(value) * scale
    _read.fail(f"{key}.properties.height", "missing (a building needs its height in metres, or building:levels)")


def _outline(rings: Any, key: str, origin: Origin) -> tuple[tuple[float, float], ...]:
    rings = _read.list(rings, key, 1)
    ring = _read.list(rings[0], f"{key}[0]", 4)
    lon_lat = []
    for k, p in enumerate(ring):
        pk = f"{key}[0][{k}]"
        if not isinstance(p, list) or len(p) < 2:
            _read.fail(pk, f"expected [lon, lat], got {p!r}")
        lon, lat = _read.number(p[0], f"{pk}[0]"), _read.number(p[1], f"{pk}[1]")
        if abs(lat) > 90:
            _read.fail(pk, f"latitude {lat:g} is beyond 90: GeoJSON is [lon, lat]; these look like [lat, lon]")
        if abs(lon) > 180:
            _read.fail(pk, f"longitude {lon:g} is beyond 180")
        lon_lat.append((lon, lat))
    arr = np.array(lon_lat)
    north, east, _ = to_mission_frame(origin, arr[:, 1], arr[:, 0])
    if np.hypot(north, east).max() > MAX_DISTANCE_M:
        _read.fail(key, f"{np.hypot(north, east).max() / 1000:.0f} km from the origin: a wrong origin, or "
                        "[lat, lon] where GeoJSON has [lon, lat]")
    pts = tuple((round(float(n), 4), round(float(e), 4)) for n, e in zip(north, east))
    if pts[0] == pts[-1]:
        pts = pts[:-1]
    check_outline(pts, key, _read)
    return pts


def centroid(features: list) -> tuple[float, float]:
    """(lat, lon) of the mean of every polygon vertex (for a scene without an origin)."""
    pts = []
    for f in features:
        geom = f.get("geometry") if isinstance(f, dict) else None
        if isinstance(geom, dict) and geom.get("type") in ("Polygon", "MultiPolygon"):
            polys = [geom["coordinates"]] if geom["type"] == "Polygon" else geom["coordinates"]
            pts += [p[:2] for poly in polys for p in poly[0] if isinstance(p, list) and len(p) >= 2]
    if not pts:
        raise SceneError("features: no buildings: no Polygon or MultiPolygon feature")
    lon, lat = np.mean(np.array(pts, float), axis=0)
    return float(lat), float(lon)
