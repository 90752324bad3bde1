# The paper's own gains, Tables 2 and 3, as we read the garbled extraction:
#   row "x 660 10 5 0.2 1 50" = Kp 660, Kd 10, r 5, h 0.2, b0 1, w0 50.
# Used by the paper-literal reproduction mode. With these gains the position loop (~26 rad/s) is as
# fast as the attitude loop (~30 rad/s), so a physically coupled vehicle diverges (CONTROL.md).
# Table 2's TD settings (r 5, h 0.2) are kept in td_r_paper comments only: with them a 1.2 m step
# cannot settle in less than ~1 s, while the paper reports 0.1 s, so its figures were not made
# with that pre-filter in the loop; the reproduction tracks the raw reference.
# Table 3 (alpha1 1000, alpha2 30) is the outer SMC: u_I = r'' - alpha1 d1 - alpha2 d2 (eq. 17
# without its z3, which the inner loop already subtracts), i.e. c = alpha1/alpha2, k_s = alpha2,
# and no switching boundary.
name: paper-table
channels:
  x: {kp: 660, kd: 10, w0: 50, b0: 1, observer: 0}      # td_r_paper 5, td_h_paper 0.2
  y: {kp: 620, kd: 14, w0: 50, b0: 1, observer: 0}      # observer 0: the paper's full-order LESO
  z: {kp: 710, kd: 9, w0: 50, b0: 1, observer: 0}
  roll: {kp: 950, kd: 15, w0: 50, b0: 1}
  pitch: {kp: 910, kd: 18, w0: 50, b0: 1}
  yaw: {kp: 890, kd: 29, w0: 50, b0: 1}
smc:
  x: {c: 33.333333, k_s: 30, lambda: .inf}
  y: {c: 33.333333, k_s: 30, lambda: .inf}
  z: {c: 33.333333, k_s: 30, lambda: .inf}
adaptive:
  gamma_scale: 20
  sigma: 0.5
  kp_range: [0.6, 1.3]
  kd_range: [1.0, 1.5]
tilt_max_deg: 80
