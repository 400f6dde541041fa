# The paper-like scene (Fig. 8) flown on a small battery: 6 min of hover, 20 % reserve:
# two sorties with a battery swap between them (mc-demo swaps by itself).
name: paper-sorties
flight_altitude_m: 50
camera:
  focal_length_mm: 4.7
  aperture_deg: 60
  resolution_px: 1024
min_resolution_px_per_m: 25
weights: {depth: 1.0, match: 1.0}
start:
  - [0.0, 0.0]
  - [0.0, 10.0]
cuboids:
  - {center: [60.0, 40.0], size: [20.0, 12.0], yaw_deg: 0.0, height_m: 25.0}
  - {center: [205.0, 220.0], size: [18.0, 14.0], yaw_deg: 30.0, height_m: 30.0}
battery: {endurance_s: 360, reserve: 0.2, swap_s: 60}   # hover endurance, reserve, swap time
