# One long, low building: its long walls take several constellations in a line, which a
# fly-through passes at speed. Small enough for end-to-end tests.
name: long-wall
flight_altitude_m: 20
camera: {focal_length_mm: 4.7, aperture_deg: 60, resolution_px: 1024}
min_resolution_px_per_m: 25
weights: {depth: 1.0, match: 1.0}
start:
  - [0.0, 0.0]
  - [0.0, 6.0]
cuboids:
  - {center: [20.0, 40.0], size: [8.0, 60.0], yaw_deg: 0.0, height_m: 10.0}
capture: {mode: fly_through}
