"""What the estimator reports: a small typed snapshot for telemetry and the commander.

Frames: world ENU, body FLU, as the estimate. Test ratios are PX4's: innovation^2 /
(gate^2 * innovation variance), so a measurement is rejected when its ratio exceeds 1.
The reason texts are PX4's commander words (src/modules/commander/HealthAndArmingChecks/checks/
estimatorCheck.cpp) where PX4 has one; the two marked (ours) are not PX4's.
"""
from __future__ import annotations

from enum import Enum
from typing import NamedTuple


class Source(str, Enum):
    """The measurements the filter fuses, and the inputs it checks."""
    IMU = "imu"
    GPS_POS = "gps_pos"
    GPS_VEL = "gps_vel"
    GPS_HGT = "gps_hgt"
    BARO = "baro"
    MAG = "mag"


class Reason(str, Enum):
    """Why the estimate is not (yet) valid, first failing check first; the value is the text."""
    NONE = ""
    MISSING_DATA = "Preflight Fail: ekf2 missing data"                  # no IMU, or aligning
    IMU_INVALID = "Preflight Fail: ekf2 IMU data invalid"               # (ours): non-finite or absurd
    GPS_FIX = "Preflight Fail: GPS fix too low"
    GPS_SATS = "Preflight Fail: not enough GPS Satellites"
    GPS_EPH = "Preflight Fail: GPS Horizontal Pos Error too high"
    GPS_EPV = "Preflight Fail: GPS Vertical Pos Error too high"
    GPS_HEALTH = "Preflight Fail: GPS not yet healthy for EKF2_REQ_GPS_H"  # (ours)
    NOT_USING_GPS = "Preflight Fail: Estimator not using GPS"
    POSITION = "Preflight Fail: position estimate error"
    VELOCITY = "Preflight Fail: velocity estimate error"
    HEIGHT = "Preflight Fail: height estimate error"
    YAW = "Preflight Fail: Yaw estimate error"
    GYRO_BIAS = "Preflight Fail: High Gyro Bias"
    ACCEL_BIAS = "Preflight Fail: High Accelerometer Bias"


class Measurement(NamedTuple):
    """The last fusion attempt of one measurement (per axis where it has several)."""
    innovation: tuple[float, ...]          # measured - predicted, SI (ENU axes for vectors)
    innovation_var: tuple[float, ...]
    test_ratio: tuple[float, ...]          # innovation^2 / (gate^2 * innovation_var); > 1 rejects
    fused: bool                            # the last attempt was fused
    rejected: bool                         # the last attempt failed its gate
    fused_count: int
    rejected_count: int
    last_fused_us: int                     # -1: never


class Validity(NamedTuple):
    """EkfStatus's validity flags alone (Ekf.validity: cheap, for the failsafes)."""
    attitude_valid: bool
    velocity_valid: bool
    position_valid: bool
    height_valid: bool
    imu_timeout: bool


class EkfStatus(NamedTuple):
    """One snapshot of the filter's health, for telemetry (ESTIMATOR_STATUS-like) and arming."""
    time_us: int
    aligned: bool                          # tilt and heading initialised
    attitude_valid: bool
    velocity_valid: bool
    position_valid: bool                   # horizontal
    height_valid: bool
    valid: bool                            # all of the above: fit to fly on
    reason: Reason                         # first failing check (Reason.NONE when valid)
    gps_checks_passed: bool
    imu_timeout: bool                      # no usable IMU sample for a while
    pos_sigma_enu_m: tuple[float, float, float]        # 1-sigma accuracies of the current estimate
    vel_sigma_enu_m_s: tuple[float, float, float]
    att_sigma_rad: tuple[float, float, float]          # about world east, north, up (tilt, tilt, yaw)
    gyro_bias_flu_rad_s: tuple[float, float, float]
    accel_bias_flu_m_s2: tuple[float, float, float]
    baro_offset_m: float                   # baro height minus true height (the baro offset state)
    gps_pos: Measurement
    gps_vel: Measurement
    gps_hgt: Measurement
    baro: Measurement
    mag: Measurement
    rejected_inputs: dict                  # Source -> count of non-finite or absurd samples refused
    resets: int                            # position/velocity resets to GPS (fusion start, timeout)
    accel_lost: bool = False               # predicting without the accelerometer (ekf docstring)
