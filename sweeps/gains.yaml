# Which outer-loop gains are robust? A grid over the x/y position bandwidth wc (Kp = wc^2,
# Kd = 2 wc; the SMC surface slope follows it) and the SMC switching gain lambda, each point
# flown on the same 10 random vehicles (the robustness.yaml ranges) in the eq. 38 wind x0.1,
# with mocap-grade sensing. lambda does not enter LADRC: its rows repeat, as a reference.
#   scripts/sweep sweeps/gains.yaml --out out/gains      (240 runs, ~2 CPU-minutes)
name: gains
description: a small grid over the outer-loop gains, on uncertain airframes
cases: [spiral-wind]
controllers: [smc-aladrc, ladrc]
draws: 10
seed: 3
axes:
  gains.channels.xy.wc: {grid: [1.0, 1.5, 2.0, 2.5]}
  gains.smc.lambda: {grid: [0.1, 0.3, 1.0]}
  mass_scale: {uniform: [0.8, 1.2]}
  inertia_scale: {uniform: [0.7, 1.3]}
  motor_tau_scale: {log-uniform: [0.5, 2.0]}
  thrust_scale: {uniform: [0.9, 1.1]}
  wind_scale: 0.1
  sensors: mocap
metrics: [rmse5_m, rmse_m, sat_fraction]
primary: rmse5_m
