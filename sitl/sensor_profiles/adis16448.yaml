# PX4 Gazebo Classic (PX4-SITL_gazebo-classic): the IMU plugin's ADIS16448 defaults
# (include/gazebo_imu_plugin.h), its barometer, magnetometer and GPS plugins' defaults.
# Sources and conversions: docs/sensors.md.
name: adis16448
description: Gazebo Classic gazebo_imu_plugin ADIS16448 defaults and the classic GPS/baro/mag plugins
gyro_noise_rad_s_rthz: [3.3937e-4, 3.3937e-4, 3.3937e-4]        # 2 * 35 deg/h/sqrt(Hz)
gyro_bias_walk_rad_s2_rthz: [3.8785e-5, 3.8785e-5, 3.8785e-5]   # 2 * 4 deg/h/sqrt(Hz) per s
gyro_bias_tau_s: 1000.0
gyro_turn_on_bias_rad_s: [8.7266e-3, 8.7266e-3, 8.7266e-3]      # 0.5 deg/s
accel_noise_m_s2_rthz: [4.0e-3, 4.0e-3, 4.0e-3]                 # 2 * 2.0e-3
accel_bias_walk_m_s3_rthz: [6.0e-3, 6.0e-3, 6.0e-3]             # 2 * 3.0e-3
accel_bias_tau_s: 300.0
accel_turn_on_bias_m_s2: [0.196, 0.196, 0.196]                  # 20 mg
mag_rate_hz: 20
mag_noise_gauss: 0.01          # the plugin's noiseDensity default, applied per sample
baro_rate_hz: 50
baro_noise_pa: 1.0             # "1 Pa RMS", no drift by default
gps_rate_hz: 5
gps_delay_s: 0.12
gps_pos_sigma_h_m: 0.0028      # the plugin's bias process as coded, at a 250 Hz world step
gps_pos_sigma_v_m: 0.0056
gps_pos_tau_s: 0.24
gps_vel_sigma_h_m_s: 0.0126    # 0.2 * sqrt(0.004 s), white
gps_vel_sigma_v_m_s: 0.0253    # 0.4 * sqrt(0.004 s)
gps_vel_tau_s: 0.0
gps_satellites: 10
