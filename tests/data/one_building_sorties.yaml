# One building, four walls, a small battery: two sorties with a battery swap between them.
name: one-building-sorties
flight_altitude_m: 30
camera: {focal_length_mm: 4.7, aperture_deg: 60, resolution_px: 1024}
min_resolution_px_per_m: 25
weights: {depth: 1.0, match: 1.0}
start:
  - [0.0, 0.0]
  - [0.0, 6.0]
cuboids:
  - {center: [30.0, 20.0], size: [16.0, 10.0], yaw_deg: 0.0, height_m: 20.0}
battery: {endurance_s: 120, reserve: 0.2, swap_s: 10}
