"""Write scenes/geo_block.geojson: a small city block as OpenStreetMap exports it
(Polygon and MultiPolygon features, [lon, lat], a `height` property), with L-, U- and
T-shaped footprints, two buildings wall to wall, a courtyard and a street lamp (a
Point, which is not a building). Run: python scenes/generate_geo_block.py"""
from __future__ import annotations

import json
from pathlib import Path


from protocol.geodesy import to_geodetic
from protocol.scene import Origin

ORIGIN = (47.37690, 8.54170, 408.0)      # lat, lon, ground AMSL (the block's scene file says the same)
# (name, height m, outline in local metres north, east; counter-clockwise or not, as maps have them)
BUILDINGS = [
    ("L-shaped hall", 18.0, [(0, 0), (30, 0), (30, 10), (10, 10), (10, 25), (0, 25)]),
    ("U-shaped school", 14.0, [(0, 45), (28, 45), (28, 75), (0, 75), (0, 66), (16, 66), (16, 54), (0, 54)]),
    ("row house west", 11.0, [(-40, 5), (-25, 5), (-25, 17), (-40, 17)]),
    ("row house east", 12.5, [(-40, 17), (-25, 17), (-25, 29), (-40, 29)]),
    ("T-shaped office", 22.0, [(-45, 50), (-33, 50), (-33, 58), (-18, 58), (-18, 66), (-33, 66), (-33, 74), (-45, 74)]),
]
COURTYARD_BLOCK = ("courtyard block", 16.0, [(45, 10), (70, 10), (70, 40), (45, 40)], [(52, 18), (63, 18), (63, 32),
                                                                                       (52, 32)])


def lonlat(points):
    lat, lon, _ = to_geodetic(Origin(*ORIGIN), [n for n, _ in points], [e for _, e in points])
    ring = [[round(float(o), 8), round(float(a), 8)] for a, o in zip(lat, lon)]
    return ring + ring[:1]


def main() -> None:
    features = [{"type": "Feature", "properties": {"building": "yes", "name": name, "height": h},
                 "geometry": {"type": "Polygon", "coordinates": [lonlat(pts)]}} for name, h, pts in BUILDINGS]
    name, h, outer, hole = COURTYARD_BLOCK
    features.append({"type": "Feature", "properties": {"building": "apartments", "name": name, "height": f"{h} m"},
                     "geometry": {"type": "MultiPolygon", "coordinates": [[lonlat(outer), lonlat(hole)]]}})
    features.append({"type": "Feature", "properties": {"highway": "street_lamp"},
                     "geometry": {"type": "Point", "coordinates": lonlat([(-10, 40)])[0]}})
    out = Path(__file__).with_name("geo_block.geojson")
    out.write_text(json.dumps({"type": "FeatureCollection", "features": features}, indent=1) + "\n")
    print(f"wrote {len(features)} features to {out}")


if __name__ == "__main__":
    main()
