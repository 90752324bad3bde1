# A waypoint square on the EKF while the GPS reports a position 50 m north of the truth for 3 s
# (simulated time). The EKF's 5-sigma gate must reject the jump, dead-reckon through it, and the
# vehicle finish the square as if nothing happened.
name: failure-gps-jump
description: 20 m waypoint square at 5 m; GPS 50 m off for 3 s from t = 30 s
trajectory: waypoints
frame: local
takeoff_alt_m: 5
failures:
  - {t_s: 30, unit: gps, type: wrong, offset_m: [50, 0, 0]}
  - {t_s: 33, unit: gps, type: ok}
items:
  - {pos: [0, 20, 5], hold_s: 1}
  - {pos: [20, 20, 5], hold_s: 1}
  - {pos: [20, 0, 5], hold_s: 1}
  - {pos: [0, 0, 5], hold_s: 1}
  - {type: land}
