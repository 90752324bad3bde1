# 3DR Iris, the airframe PX4 SITL flies. Values from RotorS iris.xacro and PX4's Gazebo Iris.
# Body frame FLU (x forward, y left, z up). Units are in the key names.
name: iris
mass_kg: 1.5
gravity_m_s2: 9.81
inertia_kg_m2: [0.0348, 0.0459, 0.0977]   # Jxx, Jyy, Jzz about the body axes
drag_trans_n_s_m: 0.1       # Js for translation: drag force per m/s of velocity
drag_rot_n_m_s_rad: 0.003   # Js for rotation: drag torque per rad/s of body rate
yaw_moment_m: 0.016         # Jf: rotor reaction torque per newton of thrust (N*m/N)
thrust_max_n: 6.0           # per motor; hover needs 3.68 N
motor_tau_up_s: 0.0125      # first-order motor lag while spinning up
motor_tau_down_s: 0.025     # ... and while spinning down
rotors:                     # PX4 quad-X order; yaw_sign is the sign of the reaction torque
  - {name: front_right, x_m: 0.13, y_m: -0.22, yaw_sign: -1}
  - {name: front_left, x_m: 0.13, y_m: 0.22, yaw_sign: 1}
  - {name: rear_left, x_m: -0.13, y_m: 0.20, yaw_sign: -1}
  - {name: rear_right, x_m: -0.13, y_m: -0.20, yaw_sign: 1}
