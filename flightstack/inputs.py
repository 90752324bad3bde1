"""The typed values that enter the flight core, and the state estimate it flies on.

Inputs arrive from the sim link decoded at the MAVLink edge (flightstack/mavlink/simlink.py):
still in MAVLink's frames (NED world, FRD body), converted to SI units. The estimate is in the
controllers' frames (ENU world, FLU body, ZYX Euler angles); quadcommon.frames converts.
"""
from __future__ import annotations

import math
from typing import NamedTuple

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


class ImuSample(NamedTuple):
    """From HIL_SENSOR: the IMU, magnetometer and barometer of one control tick."""
    time_us: int                      # simulated time of the sample
    accel_frd_m_s2: Vec3              # specific force (at rest: 0, 0, -g)
    gyro_frd_rad_s: Vec3
    mag_frd_gauss: Vec3
    abs_pressure_hpa: float
    pressure_alt_m: float             # AMSL, the altitude the measured pressure implies
    temperature_degc: float
    fields_updated: int               # HIL_SENSOR's bitmask of the fields that hold new data


class GpsFix(NamedTuple):
    """From HIL_GPS (MAVLink units converted to SI at the edge). `time_us` is when the fix
    arrived; the measurement itself is older by the receiver's delay (EKF2_GPS_DELAY)."""
    time_us: int
    fix_type: int                     # 0-1 no fix, 2 2D, 3 3D
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    vel_ned_m_s: Vec3
    eph_m: float                      # 1-sigma horizontal position accuracy (nan: unknown)
    epv_m: float                      # 1-sigma vertical position accuracy (nan: unknown)
    satellites: int


class TruthSample(NamedTuple):
    """Ground truth from HIL_STATE_QUATERNION + LOCAL_POSITION_NED, sent only when the flight
    controller asks for it (the `truth` estimator, for reproducing the paper)."""
    time_us: int
    quat_ned_frd: Quat                # w, x, y, z; rotates body FRD into NED
    rates_frd_rad_s: Vec3
    pos_ned_m: Vec3                   # from home
    vel_ned_m_s: Vec3


class VehicleState(NamedTuple):
    """The estimate the controllers use."""
    time_us: int
    pos_enu_m: Vec3
    vel_enu_m_s: Vec3
    quat_enu_flu: Quat                # rotates body FLU into ENU
    att_rad: Vec3                     # roll, pitch, yaw (ZYX)
    rates_flu_rad_s: Vec3


def finite(values) -> bool:
    """Whether every number in a flat iterable is finite."""
    try:
        return math.isfinite(math.fsum(values))
    except (TypeError, OverflowError):
        return False
