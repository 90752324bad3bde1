"""The estimator's parameters: one frozen dataclass whose fields are PX4's EKF2 parameter names.

Each field is declared once, with its PX4 default, range, unit and description in its metadata;
`PARAMS` is the same table as data (name <= 16 characters, default, min, max, unit, description)
for the parameter registry to serve over MAVLink. Defaults are PX4's (src/modules/ekf2/module.yaml
and params_*.yaml; EKF2_GPS_DELAY from the release that still had it, before SENS_GPS0_DELAY);
where we differ, or a name is ours, the description says so (docs/estimator.md lists them).

Noise parameters keep PX4's meaning: EKF2_GYR_NOISE is the rate noise sigma of the 100 Hz
(EKF2_PREDICT_US) prediction step, whose delta-angle variance is (sigma dt)^2; written as a
density, sigma^2 * EKF2_PREDICT_US * dt, it stays right for a step of any length dt.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import NamedTuple


class ParamSpec(NamedTuple):
    """One row of the table the parameter registry reads."""
    name: str
    default: float
    min: float
    max: float
    unit: str
    description: str
    integer: bool = False


def _p(default: float, lo: float, hi: float, unit: str, description: str, integer: bool = False):
    return field(default=default, metadata={"spec": (lo, hi, unit, description, integer)})


@dataclass(frozen=True)
class EkfParams:
    """EKF2 parameters, PX4's names and defaults. Frozen: a changed parameter is a new object."""
    EKF2_PREDICT_US: int = _p(10000, 1000, 20000, "us", "EKF covariance prediction period", True)
    EKF2_GYR_NOISE: float = _p(0.015, 0.0001, 0.1, "rad/s", "Rate gyro noise for covariance prediction")
    EKF2_ACC_NOISE: float = _p(0.35, 0.01, 1.0, "m/s^2", "Accelerometer noise for covariance prediction")
    EKF2_GYR_B_NOISE: float = _p(0.001, 0.0, 0.01, "rad/s^2", "Process noise for IMU rate gyro bias prediction")
    EKF2_ACC_B_NOISE: float = _p(0.003, 0.0, 0.01, "m/s^3", "Process noise for IMU accelerometer bias prediction")
    EKF2_GBIAS_INIT: float = _p(0.1, 0.0, 0.2, "rad/s", "1-sigma IMU gyro switch-on bias")
    EKF2_ABIAS_INIT: float = _p(0.2, 0.0, 0.5, "m/s^2", "1-sigma IMU accelerometer switch-on bias")
    EKF2_ANGERR_INIT: float = _p(0.1, 0.0, 0.5, "rad", "1-sigma tilt angle uncertainty after gravity vector alignment")
    EKF2_GYR_B_LIM: float = _p(0.15, 0.0, 0.4, "rad/s", "Gyro bias learning limit")
    EKF2_ABL_LIM: float = _p(0.4, 0.0, 0.8, "m/s^2", "Accelerometer bias learning limit")
    EKF2_GPS_CTRL: int = _p(7, 0, 7, "", "GNSS aiding bitmask: 1 lon/lat, 2 altitude, 4 3D velocity "
                            "(PX4's bit 3, value 8, dual-antenna heading, is not modelled)", True)
    EKF2_GPS_DELAY: float = _p(110.0, 0.0, 300.0, "ms", "GPS measurement delay relative to IMU measurements")
    EKF2_GPS_P_NOISE: float = _p(0.5, 0.01, 10.0, "m", "Measurement noise for GNSS position (floor of eph; "
                                 "x 1.5 is the floor of epv, our choice)")
    EKF2_GPS_V_NOISE: float = _p(0.3, 0.01, 5.0, "m/s", "Measurement noise for GNSS velocity")
    EKF2_GPS_P_GATE: float = _p(5.0, 1.0, 100.0, "SD", "Gate size for GNSS position fusion")
    EKF2_GPS_V_GATE: float = _p(5.0, 1.0, 100.0, "SD", "Gate size for GNSS velocity fusion")
    EKF2_REQ_EPH: float = _p(3.0, 2.0, 100.0, "m", "Required EPH to use GPS")
    EKF2_REQ_EPV: float = _p(5.0, 2.0, 100.0, "m", "Required EPV to use GPS")
    EKF2_REQ_NSATS: int = _p(6, 4, 12, "", "Required satellite count to use GPS", True)
    EKF2_REQ_GPS_H: float = _p(10.0, 0.1, 100.0, "s", "Required GPS health time on startup")
    EKF2_BARO_CTRL: int = _p(1, 0, 1, "", "Barometric sensor height aiding", True)
    EKF2_BARO_DELAY: float = _p(0.0, 0.0, 300.0, "ms", "Barometer measurement delay relative to IMU measurements")
    EKF2_BARO_NOISE: float = _p(3.5, 0.01, 15.0, "m", "Measurement noise for barometric altitude")
    EKF2_BARO_GATE: float = _p(5.0, 1.0, 100.0, "SD", "Gate size for barometric and GPS height fusion")
    EKF2_BARO_RATE: float = _p(20.0, 1.0, 200.0, "Hz", "Maximum barometer fusion rate (samples are averaged)")
    EKF2_BARO_B_NSD: float = _p(0.13, 0.0, 1.0, "m/s/sqrt(Hz)", "Baro offset random walk; not a PX4 "
                                "parameter: PX4's constant baro_bias_nsd (EKF/common.h)")
    EKF2_MAG_TYPE: int = _p(1, 1, 5, "", "Magnetometer fusion: 1 magnetic heading, 5 none (PX4's default 0, "
                            "automatic 3-axis in flight, is not modelled)", True)
    EKF2_MAG_DELAY: float = _p(0.0, 0.0, 300.0, "ms", "Magnetometer measurement delay relative to IMU measurements")
    EKF2_HEAD_NOISE: float = _p(0.3, 0.01, 1.0, "rad", "Measurement noise for magnetic heading fusion")
    EKF2_MAG_GATE: float = _p(3.0, 1.0, 100.0, "SD", "Gate size for magnetometer (heading) fusion")
    EKF2_MAG_RATE: float = _p(15.0, 1.0, 200.0, "Hz", "Maximum magnetometer fusion rate (samples are averaged)")
    EKF2_DECL_TYPE: int = _p(1, 0, 1, "", "Declination: 1 from the shared field model (quadcommon.geomag), "
                             "0 EKF2_MAG_DECL (PX4's bit 1, save on disarm, is the parameter store's)", True)
    EKF2_MAG_DECL: float = _p(0.0, -180.0, 180.0, "deg", "Magnetic declination, used when EKF2_DECL_TYPE is 0")
    EKF2_NOAID_TOUT: int = _p(5000000, 500000, 10000000, "us", "Maximum inertial dead-reckoning time", True)
    EKF2_NOAID_NOISE: float = _p(10.0, 0.5, 50.0, "m", "Measurement noise for non-aiding position hold")
    EKF2_TAU_VEL: float = _p(0.25, 0.0, 1.0, "s", "Time constant of the velocity output prediction and smoothing filter")
    EKF2_TAU_POS: float = _p(0.25, 0.1, 1.0, "s", "Output predictor position time constant")

    def __post_init__(self):
        for f in fields(self):
            lo, hi, unit, _, integer = f.metadata["spec"]
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{f.name} must be a finite number, got {v!r}")
            if integer and v != int(v):
                raise ValueError(f"{f.name} must be an integer, got {v!r}")
            if not lo <= v <= hi:
                raise ValueError(f"{f.name} must be in [{lo:g}, {hi:g}] {unit}, got {v!r}".rstrip())
        if self.EKF2_MAG_TYPE not in (1, 5):
            raise ValueError(f"EKF2_MAG_TYPE must be 1 (heading) or 5 (none), got {self.EKF2_MAG_TYPE!r}")

    def replace(self, **changes) -> "EkfParams":
        """A copy with some parameters changed (checked like the original)."""
        import dataclasses
        return dataclasses.replace(self, **changes)


PARAMS: tuple[ParamSpec, ...] = tuple(
    ParamSpec(f.name, f.default, *f.metadata["spec"]) for f in fields(EkfParams))
assert all(len(p.name) <= 16 for p in PARAMS), [p.name for p in PARAMS if len(p.name) > 16]
