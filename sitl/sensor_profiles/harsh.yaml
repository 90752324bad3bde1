# A stress profile. IMU: PX4 SIH (src/modules/simulation/simulator_sih/sih.cpp), per-sample figures
# at its 250 Hz loop converted to densities: the base noise it uses (0.1 m/s^2, 0.01 rad/s) plus,
# growing with thrust, the high-vibration figures it keeps disabled ("too much noise"), from Bulka
# & Nahon, ICRA 2018. Biases as adis16448. GPS, baro drift: our choice (no public figure), a
# consumer receiver without RTK and a weather-like drift. Sources: docs/sensors.md.
name: harsh
description: SIH-like high vibration, consumer GPS, drifting baro
gyro_noise_rad_s_rthz: [6.325e-4, 6.325e-4, 6.325e-4]              # 0.01 rad/s at 250 Hz
gyro_bias_walk_rad_s2_rthz: [3.8785e-5, 3.8785e-5, 3.8785e-5]
gyro_bias_tau_s: 1000.0
gyro_turn_on_bias_rad_s: [8.7266e-3, 8.7266e-3, 8.7266e-3]
gyro_vibration_rad_s_rthz: [8.854e-3, 4.427e-3, 1.897e-3]          # 0.14, 0.07, 0.03 rad/s at 250 Hz
accel_noise_m_s2_rthz: [6.325e-3, 6.325e-3, 6.325e-3]              # 0.1 m/s^2 at 250 Hz
accel_bias_walk_m_s3_rthz: [6.0e-3, 6.0e-3, 6.0e-3]
accel_bias_tau_s: 300.0
accel_turn_on_bias_m_s2: [0.196, 0.196, 0.196]
accel_vibration_m_s2_rthz: [3.162e-2, 1.0752e-1, 8.854e-2]         # 0.5, 1.7, 1.4 m/s^2 at 250 Hz
mag_rate_hz: 100
mag_noise_gauss: 0.003         # 3 mgauss RMS: the IIS2MDC figure in the x500 sdf's comment
baro_rate_hz: 50
baro_noise_pa: 3.0
baro_drift_pa: 12.0            # about 1 m
baro_drift_tau_s: 300.0
gps_rate_hz: 5
gps_delay_s: 0.11
gps_pos_sigma_h_m: 0.5         # EKF2_GPS_P_NOISE's default
gps_pos_sigma_v_m: 0.75
gps_pos_tau_s: 1.0
gps_vel_sigma_h_m_s: 0.1
gps_vel_sigma_v_m_s: 0.15
gps_vel_tau_s: 0.0
gps_satellites: 8
