# How much sensor noise and delay does each controller survive? On the nominal iris in the
# eq. 38 wind (its default scale, 0.1), 3 seeds per point, two kinds of sensing:
# - white noise on the true state (the truth estimator): position noise 0..50 mm std with
#   mocap's 0.5 mrad attitude noise;
# - the plant's simulated sensors through the EKF, for each sensor profile: none (exact readings,
#   GPS at 10 Hz without delay), px4-gz (the default), adis16448, harsh;
# each with an extra delay of 0, 10 or 20 ms on the state the controller gets. White noise does
# not apply to the EKF runs, so those combinations are excluded. Read the `lost` column.
#   scripts/sweep sweeps/sensing.yaml --out out/sensing --jobs 2     (360 runs, ~4 CPU-minutes)
name: sensing
description: noise level, sensor profile and delay against divergence, per controller
cases: [spiral-wind]
controllers:
  - smc-aladrc
  - ladrc
  - {name: ladrc-x1.3, cascade: ladrc, gain_scale: 1.3}
  - pid
draws: 3
seed: 2
axes:
  sensors: {grid: [mocap, none, px4-gz, adis16448, harsh]}
  noise_pos_m: {grid: [0.0, 0.002, 0.005, 0.01, 0.02, 0.05]}
  delay_s: {grid: [0.0, 0.01, 0.02]}
exclude:
  - {sensors: [none, px4-gz, adis16448, harsh], noise_pos_m: [0.002, 0.005, 0.01, 0.02, 0.05]}
metrics: [rmse5_m, sat_fraction]
primary: rmse5_m
