# Two stereo pairs (k = 2, d = 4) split two blocks between them: the planner assigns the
# constellations and orders each team's tour for the shortest makespan, keeping the
# teams at least min_team_separation_m apart.
name: two-teams
flight_altitude_m: 50
camera:
  focal_length_mm: 4.7
  aperture_deg: 60
  resolution_px: 1024
min_resolution_px_per_m: 25
weights: {depth: 1.0, match: 1.0}
start:                      # team 0: UAVs 1, 2; team 1: UAVs 3, 4 (leaders first)
  - [0.0, 0.0]
  - [0.0, 10.0]
  - [0.0, 30.0]
  - [0.0, 40.0]
cuboids:
  - {center: [50.0, -10.0], size: [20.0, 12.0], yaw_deg: 0.0, height_m: 25.0}
  - {center: [50.0, 60.0], size: [18.0, 14.0], yaw_deg: 20.0, height_m: 30.0}
