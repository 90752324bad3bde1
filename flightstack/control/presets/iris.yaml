# Gains for the iris airframe (CONTROL.md, "Gains that worked in the prototype"). b0 = 1 because
# every channel's input is a virtual acceleration. wc: PD bandwidth (Kp = wc^2, Kd = 2 wc), rad/s;
# w0: LESO bandwidth, rad/s; td_r: tracking-differentiator acceleration bound (m/s^2 or rad/s^2);
# td_h: its filter factor h0, s (Table 2's h = 0.2); rate_max: limit of the attitude P part's rate demand, rad/s.
name: iris
channels:
  x: {wc: 1.5, w0: 20, td_r: 2.0, td_h: 0.2}
  y: {wc: 1.5, w0: 20, td_r: 2.0, td_h: 0.2}
  z: {wc: 3.0, w0: 20, td_r: 3.0, td_h: 0.2}
  roll: {wc: 12, w0: 48, rate_max: 3.0}
  pitch: {wc: 12, w0: 48, rate_max: 3.0}
  yaw: {wc: 3, w0: 15, rate_max: 0.8, td_r: 1.0, td_h: 0.2}
smc:               # per position axis: c = Kp0/Kd0 = wc/2, k_s = kappa Kd0
  lambda: 0.3      # m/s^2
  kappa: 0.3
adaptive:
  gamma_scale: 20  # gamma = 20 x the nominal gain
  sigma: 0.5       # 1/s, leakage towards the nominal gain
  kp_range: [0.6, 1.3]
  kd_range: [1.0, 1.5]
tilt_max_deg: 30
