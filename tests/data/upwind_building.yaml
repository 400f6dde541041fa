# One building 140 m from the starts in 8 m/s of wind from the north: the way out is
# into it. Priced in the wind, the plan by time's single sortie would land below the
# reserve; the plan by energy flies two.
name: upwind-building
flight_altitude_m: 30
camera: {focal_length_mm: 4.7, aperture_deg: 60, resolution_px: 1024}
min_resolution_px_per_m: 25
weights: {depth: 1.0, match: 1.0}
start:
  - [0.0, 0.0]
  - [0.0, 6.0]
cuboids:
  - {center: [140.0, 20.0], size: [16.0, 10.0], yaw_deg: 0.0, height_m: 20.0}
battery: {endurance_s: 225, reserve: 0.2, swap_s: 10}
wind: {speed_m_s: 8.0, from_deg: 0.0, gust_m_s: 1.5}
