# A waypoint square on the EKF with the magnetometer switched off half way (simulated time, so
# every run is the same). The vehicle must notice, say so, and finish on what is left: gyro
# heading, GPS and the barometer (PX4: "mag lost, continue").
name: failure-mag
description: 20 m waypoint square at 5 m; the magnetometer fails at t = 30 s
trajectory: waypoints
frame: local
takeoff_alt_m: 5
failures:
  - {t_s: 30, unit: mag, type: off}
items:
  - {pos: [0, 20, 5], hold_s: 1}
  - {pos: [20, 20, 5], hold_s: 1}
  - {pos: [20, 0, 5], hold_s: 1}
  - {pos: [0, 0, 5], hold_s: 1}
  - {type: land}
