# Two stereo teams (d = 4), a small building each side: small enough for end-to-end tests.
name: two-teams-small
flight_altitude_m: 30
camera: {focal_length_mm: 4.7, aperture_deg: 60, resolution_px: 1024}
min_resolution_px_per_m: 25
weights: {depth: 1.0, match: 1.0}
start:
  - [0.0, 0.0]
  - [0.0, 6.0]
  - [0.0, 20.0]
  - [0.0, 26.0]
cuboids:
  - {center: [25.0, -15.0], size: [10.0, 8.0], yaw_deg: 0.0, height_m: 20.0}
  - {center: [25.0, 40.0], size: [10.0, 8.0], yaw_deg: 0.0, height_m: 20.0}
