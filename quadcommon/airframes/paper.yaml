# Table 1 of Qiao, Zhu & Zhao (Appl. Sci. 2023, 13, 6904), as printed.
# The inertia of 0.8 kg*m^2 is physically implausible for a 1.6 kg, 0.35 m quadrotor (the upper
# bound is about 0.2-0.4); it is kept because it is what the paper states. See CONTROL.md.
# Body frame FLU. The torque map tau_phi = c*(-T1 + T2 + T3 - T4) etc. puts the rotors at (+-c, +-c).
name: paper
mass_kg: 1.6
gravity_m_s2: 9.8
inertia_kg_m2: [0.8, 0.8, 0.8]   # h1, h2, h3
drag_trans_n_s_m: 0.04           # Js ("torque coefficient", used as linear drag in eq. 5)
drag_rot_n_m_s_rad: 0.04         # Js in the attitude channels of eq. 6
yaw_moment_m: 0.01               # Jf
thrust_max_n: 7.84               # not in the paper: assumed 2x hover thrust
motor_tau_up_s: 0.0              # no motor lag in the paper
motor_tau_down_s: 0.0
rotors:
  - {name: front_right, x_m: 0.35, y_m: -0.35, yaw_sign: -1}
  - {name: front_left, x_m: 0.35, y_m: 0.35, yaw_sign: 1}
  - {name: rear_left, x_m: -0.35, y_m: 0.35, yaw_sign: -1}
  - {name: rear_right, x_m: -0.35, y_m: -0.35, yaw_sign: 1}
