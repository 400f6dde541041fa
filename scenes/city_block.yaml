# A city block: six buildings wall to wall around a courtyard-free block, and a
# second block across a 30 m street. Shared walls have no segment; a building that
# touches part of a wall removes only that part.
name: city-block
flight_altitude_m: 50
camera:
  focal_length_mm: 4.7
  aperture_deg: 60
  resolution_px: 1024
min_resolution_px_per_m: 25
weights: {depth: 1.0, match: 1.0}
start:
  - [-20.0, -20.0]
  - [-20.0, -10.0]
cuboids:
  - {center: [10.0, 10.0], size: [20.0, 20.0], height_m: 20.0}
  - {center: [10.0, 32.0], size: [20.0, 24.0], height_m: 30.0}
  - {center: [10.0, 54.0], size: [20.0, 20.0], height_m: 18.0}
  - {center: [34.0, 14.0], size: [28.0, 28.0], height_m: 25.0}
  - {center: [36.0, 42.0], size: [32.0, 28.0], height_m: 22.0}
  - {center: [32.0, 60.0], size: [24.0, 8.0], height_m: 15.0}
  - {center: [90.0, 20.0], size: [30.0, 40.0], height_m: 40.0}
  - {center: [90.0, 55.0], size: [20.0, 30.0], yaw_deg: 0.0, height_m: 28.0}
