# PX4's Gazebo (gz-sim) x500, the default. Sources and conversions: docs/sensors.md.
# IMU, magnetometer, barometer: PX4-Autopilot Tools/simulation/gz/models/x500_base/model.sdf
# (per-sample standard deviations at its 250 Hz IMU rate, converted to densities: / sqrt(250)).
# The sdf declares no IMU bias, no baro drift and no vibration: none here either.
# GPS: PX4-Autopilot src/modules/simulation/sensor_gps_sim/SensorGpsSim.hpp (Gauss-Markov, 8 Hz),
# as continuous sigma and time constant; fixes at 10 Hz, delivered 110 ms late (our choice, the
# EKF2_GPS_DELAY default: gz itself delivers without delay).
name: px4-gz
description: PX4 gz-sim x500 (IIM42653 IMU, IIS2MDC mag, BMP390 baro) and SensorGpsSim GPS
gyro_noise_rad_s_rthz: [5.519e-5, 5.519e-5, 5.519e-5]      # 0.0008726646 rad/s at 250 Hz
accel_noise_m_s2_rthz: [4.029e-4, 4.029e-4, 4.339e-4]      # 0.00637 / 0.00686 m/s^2 at 250 Hz
mag_rate_hz: 100
mag_noise_gauss: 0.0001                                    # sdf stddev 0.0001, read in gauss
baro_rate_hz: 50
baro_noise_pa: 3.0
gps_rate_hz: 10
gps_delay_s: 0.11
gps_pos_sigma_h_m: 0.0246      # 0.016 / sqrt(1 - 0.76^2): drive 0.02*0.8, coefficient 0.76 at 8 Hz
gps_pos_sigma_v_m: 0.0369      # x 1.5 vertically
gps_pos_tau_s: 0.455           # -0.125 s / ln 0.76
gps_vel_sigma_h_m_s: 0.0238    # 0.02 / sqrt(1 - 0.54^2): drive 0.4*0.05, coefficient 0.54 at 8 Hz
gps_vel_sigma_v_m_s: 0.0285    # x 1.2 vertically
gps_vel_tau_s: 0.203           # -0.125 s / ln 0.54
gps_satellites: 10
