# Does the ranking of the four controllers hold over airframe uncertainty and wind?
# 200 paired draws (every controller flies the same 200 vehicles, winds and noise seeds):
# mass +-20 %, inertia +-30 %, motor time constants x0.5..2 (log-uniform), thrust coefficient
# +-10 %, eq. 38 wind at scale 0..0.3. The controller keeps the nominal iris model: it does not
# know the drawn vehicle. Each draw is flown twice, with two kinds of sensing (a grid, so the
# comparison between them is paired too):
#   px4-gz       realistic: the plant's simulated IMU, magnetometer, barometer and GPS with PX4's
#                Gazebo noise figures, through the flight controller's EKF (the headline);
#   mocap-noisy  the earlier white-noise stand-in: 5 mm and 2 mrad on the true state, 10 ms delay.
#   scripts/sweep sweeps/robustness.yaml --out out/robustness --jobs 2   (1600 runs, ~20 CPU-minutes)
name: robustness
description: airframe and wind Monte Carlo, all four controllers, paired, realistic and white-noise sensing
cases: [spiral-wind]
controllers:
  - smc-aladrc
  - ladrc
  - {name: ladrc-x1.3, cascade: ladrc, gain_scale: 1.3}
  - pid
draws: 200
seed: 1
axes:
  mass_scale: {uniform: [0.8, 1.2]}
  inertia_scale: {uniform: [0.7, 1.3]}
  motor_tau_scale: {log-uniform: [0.5, 2.0]}
  thrust_scale: {uniform: [0.9, 1.1]}
  wind_scale: {uniform: [0.0, 0.3]}
  sensors: {grid: [px4-gz, mocap-noisy]}
metrics: [rmse5_m, rmse_m, max_err_m, sat_fraction, effort_n2s]
primary: rmse5_m
compare:
  - [smc-aladrc, ladrc-x1.3]
  - [smc-aladrc, ladrc]
  - [smc-aladrc, pid]
  - [ladrc-x1.3, ladrc]
