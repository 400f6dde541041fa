# A city block from map data (scenes/geo_block.geojson, written by generate_geo_block.py):
# L-, U- and T-shaped buildings, two row houses wall to wall, a block with a courtyard.
# The walls planned are the boundary of the union of the footprints.
name: geo-block
flight_altitude_m: 50
origin: {lat_deg: 47.3769, lon_deg: 8.5417, alt_amsl_m: 408.0}
camera: {focal_length_mm: 4.7, aperture_deg: 60, resolution_px: 1024}
min_resolution_px_per_m: 25
weights: {depth: 1.0, match: 1.0}
start:
  - [-20.0, -40.0]
  - [-20.0, -30.0]
geojson: geo_block.geojson
