# How much sensor noise and delay does each controller survive? White position noise
# (0..50 mm std) and a measurement delay (0, 10, 20 ms) on the nominal iris in the eq. 38 wind
# x0.1, 3 noise seeds per point; attitude noise 1 mrad throughout. Read the `lost` column.
#   scripts/sweep sweeps/sensing.yaml --out out/sensing      (216 runs, ~1.5 CPU-minutes)
name: sensing
description: noise level and delay against divergence, per controller
cases: [spiral-wind]
controllers:
  - smc-aladrc
  - ladrc
  - {name: ladrc-x1.3, cascade: ladrc, gain_scale: 1.3}
  - pid
draws: 3
seed: 2
axes:
  noise_pos_m: {grid: [0.0, 0.002, 0.005, 0.01, 0.02, 0.05]}
  delay_s: {grid: [0.0, 0.01, 0.02]}
  noise_att_rad: 0.001
metrics: [rmse5_m, sat_fraction]
primary: rmse5_m
