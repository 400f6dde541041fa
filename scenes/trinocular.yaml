# A trinocular survey (k = 3): the paper's first building, three UAVs per constellation,
# the leader in the middle of the line and a follower on each side.
name: trinocular
flight_altitude_m: 50
camera:
  focal_length_mm: 4.7
  aperture_deg: 60
  resolution_px: 1024
min_resolution_px_per_m: 25
weights: {depth: 1.0, match: 1.0}
views: 3
start:                      # the leader, then its followers
  - [0.0, 10.0]
  - [0.0, 0.0]
  - [0.0, 20.0]
cuboids:
  - {center: [60.0, 40.0], size: [20.0, 12.0], yaw_deg: 0.0, height_m: 25.0}
