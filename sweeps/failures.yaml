# What does each controller make of a sensor or motor failure at t = 10 s? The nominal iris on
# the spiral in the eq. 38 wind (scale 0.1), on the px4-gz sensors and the EKF, 3 sensor-noise
# seeds per schedule; every schedule flies the same seeds (paired with `none`).
# The in-process runner flies the cascade alone: no commander, so no failsafe reacts (PX4 would
# switch to a land or descend mode on GPS loss, and terminate on a motor failure). This measures
# what the estimator and the control law do by themselves: divergence and tracking.
#   scripts/sweep sweeps/failures.yaml --out out/failures --jobs 2   (84 runs, ~1.5 CPU-minutes)
name: failures
description: failure schedules against divergence and tracking, on the EKF, per controller
cases: [spiral-wind]
controllers:
  - smc-aladrc
  - ladrc
  - {name: ladrc-x1.3, cascade: ladrc, gain_scale: 1.3}
  - pid
draws: 3
seed: 4
axes:
  sensors: px4-gz
  failures: {grid: [none, gps-off-10s, gps-stuck-10s, gps-wrong-10s, mag-off-10s, baro-off-10s, motor1-off-10s]}
metrics: [rmse5_m, rmse_m, max_err_m, sat_fraction]
primary: rmse5_m
