# Long legs and large turns: three buildings far apart, rotated, so that legs are
# 100-250 m long and the formation turns by up to 180 degrees between captures.
name: long-legs
flight_altitude_m: 50
camera:
  focal_length_mm: 4.7
  aperture_deg: 60
  resolution_px: 1024
min_resolution_px_per_m: 25
weights: {depth: 1.0, match: 1.0}
start:
  - [0.0, 0.0]
  - [0.0, 8.0]
cuboids:
  - {center: [120.0, 30.0], size: [14.0, 10.0], yaw_deg: 45.0, height_m: 20.0}
  - {center: [-60.0, 220.0], size: [12.0, 18.0], yaw_deg: -20.0, height_m: 30.0}
  - {center: [200.0, 260.0], size: [16.0, 12.0], yaw_deg: 70.0, height_m: 25.0}
