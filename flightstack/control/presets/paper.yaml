# Gains for the paper's Table 1 airframe flown physically (CONTROL.md, prototype gains). Its
# 0.8 kg m^2 inertia and 0.196 rad/s^2 yaw authority force slow attitude and yaw loops.
name: paper
channels:
  x: {wc: 1.5, w0: 15, td_r: 0.5, td_h: 0.2}
  y: {wc: 1.5, w0: 15, td_r: 0.5, td_h: 0.2}
  z: {wc: 3.0, w0: 15, td_r: 1.5, td_h: 0.2}
  roll: {wc: 10, w0: 40, rate_max: 1.0}
  pitch: {wc: 10, w0: 40, rate_max: 1.0}
  yaw: {wc: 1, w0: 10, rate_max: 0.3, td_r: 0.1, td_h: 0.2}
smc:
  lambda: 0.3
  kappa: 0.3
adaptive:
  gamma_scale: 20
  sigma: 0.5
  kp_range: [0.6, 1.3]
  kd_range: [1.0, 1.5]
tilt_max_deg: 30
