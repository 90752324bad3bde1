# Generated from the paper's equations by missions/make_paper_missions.py: edit that.
# The paper's step reference, eq. 39, on all three axes (ENU m): 1.2 for 0 <= t < 5 s,
# 0.2 for 5 <= t < 10 s, 3.7 for 10 <= t < 15 s of mission time t, then land.
#
# Two clocks. The timed sequence starts at start_at_s = 25 s of simulated time
# (MIS_START_T; by then the vehicle has taken off and reached the first item), so mission
# time t = simulated time - 25 s. Disturbance times are simulated world time (the
# plant knows nothing of missions): t_s = 37 is mission time 12 s, where the paper
# applies its 2 m/s^2 step disturbance (on x, the axis its error is reported on).
name: step
description: eq. 39 steps 1.2 / 0.2 / 3.7 m with a 2 m/s^2 step disturbance at mission time 12 s
trajectory: timed-step
frame: local
start_at_s: 25
takeoff_alt_m: 1.2
default_yaw_deg: 0    # ENU: face east, yaw held at 0 as in the paper's case
disturbance: {type: step, t_s: 37, accel: [2, 0, 0]}
items:
  - {pos: [1.2, 1.2, 1.2], hold_s: 5}   # t = 0 .. 5 s
  - {pos: [0.2, 0.2, 0.2], hold_s: 5}   # t = 5 .. 10 s
  - {pos: [3.7, 3.7, 3.7], hold_s: 5}   # t = 10 .. 15 s
  - {type: land}
