"""Sensor models: what the vehicle's IMU, magnetometer, barometer and GPS read, and the ground
truth the sim link publishes, from a `sitl.plant.PlantState` snapshot.

Pure: no I/O, no clock. Inputs are world ENU / body FLU (the plant's frames); every output is in
the frames MAVLink uses (world NED, body FRD), converted with `quadcommon.frames` only. Units are
SI except where a name says otherwise (gauss, hPa, degC). Noise is white Gaussian from seeded
`random.Random` streams, one per sensor, so a run is the same every time and changing one
sensor's noise does not reshuffle the others'. A standard deviation of 0 draws nothing and adds
exactly nothing.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass, fields
from typing import NamedTuple

from quadcommon.frames import (enu_to_ned, flu_to_frd, ned_to_enu, quat_enu_flu_to_ned_frd,
                               quat_rotate_inverse, rates_flu_to_frd)
from quadcommon.geodesy import Home

Vec3 = tuple[float, float, float]

# International Standard Atmosphere, troposphere (valid below 11 km AMSL).
ISA_SEA_LEVEL_HPA = 1013.25
ISA_SEA_LEVEL_K = 288.15
ISA_LAPSE_K_M = 0.0065
ISA_EXPONENT = 5.255877            # g0 M / (R L), dimensionless
KELVIN_TO_DEGC = -273.15

# The earth's field at the default home (Zurich, WMM: about 21 uT north, 1.5 uT east, 43 uT
# down). A fixed vector is enough: a flight covers kilometres, over which it barely changes.
MAG_FIELD_NED_GAUSS: Vec3 = (0.21, 0.015, 0.43)

GPS_SATELLITES = 10
GPS_FIX_NONE = 0
GPS_FIX_3D = 3
# Reported accuracy never goes below this: 0 reads as "perfect" and some consumers divide by it.
GPS_MIN_ACCURACY_M = 0.01


def isa_pressure_hpa(alt_amsl_m: float) -> float:
    """Static pressure (hPa) of the ISA at an altitude (m AMSL)."""
    return ISA_SEA_LEVEL_HPA * (1.0 - ISA_LAPSE_K_M / ISA_SEA_LEVEL_K * alt_amsl_m) ** ISA_EXPONENT


def isa_altitude_m(pressure_hpa: float) -> float:
    """Pressure altitude (m AMSL) of a static pressure (hPa): the inverse of isa_pressure_hpa."""
    return ISA_SEA_LEVEL_K / ISA_LAPSE_K_M * (1.0 - (pressure_hpa / ISA_SEA_LEVEL_HPA) ** (1.0 / ISA_EXPONENT))


def isa_temperature_degc(alt_amsl_m: float) -> float:
    """Air temperature (degC) of the ISA at an altitude (m AMSL)."""
    return ISA_SEA_LEVEL_K - ISA_LAPSE_K_M * alt_amsl_m + KELVIN_TO_DEGC


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the white noise on each reading, per axis.

    Defaults are small, of the order PX4's Gazebo and jMAVSim models use at a few hundred Hz.
    """
    accel_m_s2: float = 0.03      # accelerometer, each FRD axis
    gyro_rad_s: float = 0.003     # gyroscope, each FRD axis
    mag_gauss: float = 0.003      # magnetometer, each FRD axis
    baro_m: float = 0.1           # barometer, as altitude; pressure and pressure_alt follow it
    gps_pos_m: float = 0.1        # GPS position, each NED axis
    gps_vel_m_s: float = 0.05     # GPS velocity, each NED axis

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"noise {f.name} must be a finite number >= 0, got {v!r}")

    @classmethod
    def off(cls) -> "SensorNoise":
        """No noise at all: readings are the exact model values."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class InertialSample(NamedTuple):
    """What HIL_SENSOR carries, in MAVLink's frames and units."""
    accel_frd_m_s2: Vec3          # specific force (at rest: 0, 0, -g)
    gyro_frd_rad_s: Vec3
    mag_frd_gauss: Vec3
    abs_pressure_hpa: float
    pressure_alt_m: float         # AMSL, the altitude the measured pressure implies
    temperature_degc: float


class GpsSample(NamedTuple):
    """What HIL_GPS carries. Without a fix the position and velocity fields are 0 and the
    accuracies NaN ("unknown")."""
    fix_type: int                 # 0 no fix, 3 3D fix
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    vel_ned_m_s: Vec3
    eph_m: float                  # 1-sigma horizontal position accuracy
    epv_m: float                  # 1-sigma vertical position accuracy
    satellites: int


class TruthSample(NamedTuple):
    """Noise-free state, as HIL_STATE_QUATERNION and LOCAL_POSITION_NED carry it."""
    quat_ned_frd: tuple[float, float, float, float]   # w, x, y, z; rotates body FRD into NED
    rates_frd_rad_s: Vec3
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    pos_ned_m: Vec3               # from home
    vel_ned_m_s: Vec3
    accel_frd_m_s2: Vec3          # specific force, noise-free


class Sensors:
    """The vehicle's sensor suite around one home point.

    gravity_m_s2: the plant's gravity (the airframe's), so that the IMU at rest reads exactly -g.
    gps_warmup_s: simulated seconds without a GPS fix after t = 0.
    """

    def __init__(self, home: Home, gravity_m_s2: float, noise: SensorNoise | None = None,
                 seed: int = 0, gps_warmup_s: float = 0.0,
                 mag_field_ned_gauss: Vec3 = MAG_FIELD_NED_GAUSS):
        if not (math.isfinite(gps_warmup_s) and gps_warmup_s >= 0.0):
            raise ValueError(f"GPS warm-up must be a finite number of seconds >= 0, got {gps_warmup_s!r}")
        self.home = home
        self.g_m_s2 = gravity_m_s2
        self.noise = noise if noise is not None else SensorNoise()
        self.gps_warmup_s = gps_warmup_s
        self.mag_field_enu_gauss = ned_to_enu(mag_field_ned_gauss)
        # One stream per sensor (string seeds are hashed deterministically, unlike tuples).
        self._rng_imu = random.Random(f"sitl-imu-{seed}")
        self._rng_mag = random.Random(f"sitl-mag-{seed}")
        self._rng_baro = random.Random(f"sitl-baro-{seed}")
        self._rng_gps = random.Random(f"sitl-gps-{seed}")

    # -- noise-free models -----------------------------------------------------------------
    def specific_force_frd_m_s2(self, state) -> Vec3:
        """What an ideal accelerometer reads: kinematic acceleration minus gravity, in the body.
        In ENU gravity is (0, 0, -g), so f = a + (0, 0, g)."""
        a = state.accel_enu_m_s2
        f_flu = quat_rotate_inverse(state.quat_enu_flu, (a[0], a[1], a[2] + self.g_m_s2))
        return flu_to_frd(f_flu)

    def mag_frd_gauss_exact(self, state) -> Vec3:
        return flu_to_frd(quat_rotate_inverse(state.quat_enu_flu, self.mag_field_enu_gauss))

    # -- sensors ---------------------------------------------------------------------------
    def inertial(self, state, truth: TruthSample | None = None) -> InertialSample:
        """IMU, magnetometer and barometer readings for HIL_SENSOR. Pass the step's `truth`
        (from truth()) to reuse its specific force and rates instead of computing them again."""
        n = self.noise
        if truth is None:
            truth = self.truth(state)
        ax, ay, az = truth.accel_frd_m_s2
        gx, gy, gz = truth.rates_frd_rad_s
        mx, my, mz = self.mag_frd_gauss_exact(state)
        alt_m = truth.alt_amsl_m
        baro_alt_m = alt_m
        if n.accel_m_s2 > 0.0:
            gauss, sd = self._rng_imu.gauss, n.accel_m_s2
            ax += gauss(0.0, sd); ay += gauss(0.0, sd); az += gauss(0.0, sd)
        if n.gyro_rad_s > 0.0:
            gauss, sd = self._rng_imu.gauss, n.gyro_rad_s
            gx += gauss(0.0, sd); gy += gauss(0.0, sd); gz += gauss(0.0, sd)
        if n.mag_gauss > 0.0:
            gauss, sd = self._rng_mag.gauss, n.mag_gauss
            mx += gauss(0.0, sd); my += gauss(0.0, sd); mz += gauss(0.0, sd)
        if n.baro_m > 0.0:
            baro_alt_m += self._rng_baro.gauss(0.0, n.baro_m)
        # The noise is drawn as altitude and the pressure follows from it, so abs_pressure and
        # pressure_alt always agree through the ISA; temperature is the true air's.
        return InertialSample((ax, ay, az), (gx, gy, gz), (mx, my, mz),
                              isa_pressure_hpa(baro_alt_m), baro_alt_m, isa_temperature_degc(alt_m))

    def gps(self, state) -> GpsSample:
        """A GPS fix (or, during the warm-up, none). Noise is drawn only when there is a fix."""
        if state.t_s < self.gps_warmup_s:
            return GpsSample(GPS_FIX_NONE, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), math.nan, math.nan, 0)
        n = self.noise
        pn, pe, pd = enu_to_ned(state.pos_enu_m)
        vn, ve, vd = enu_to_ned(state.vel_enu_m_s)
        if n.gps_pos_m > 0.0:
            gauss, sd = self._rng_gps.gauss, n.gps_pos_m
            pn += gauss(0.0, sd); pe += gauss(0.0, sd); pd += gauss(0.0, sd)
        if n.gps_vel_m_s > 0.0:
            gauss, sd = self._rng_gps.gauss, n.gps_vel_m_s
            vn += gauss(0.0, sd); ve += gauss(0.0, sd); vd += gauss(0.0, sd)
        lat, lon, alt = self.home.to_global(pn, pe, pd)
        acc_m = max(n.gps_pos_m, GPS_MIN_ACCURACY_M)
        return GpsSample(GPS_FIX_3D, lat, lon, alt, (vn, ve, vd), acc_m, acc_m, GPS_SATELLITES)

    def truth(self, state) -> TruthSample:
        """The exact state in MAVLink's frames, for ground-truth messages and as the base of the
        sensor readings."""
        pos_ned = enu_to_ned(state.pos_enu_m)
        lat, lon, alt = self.home.to_global(pos_ned[0], pos_ned[1], pos_ned[2])
        return TruthSample(quat_enu_flu_to_ned_frd(state.quat_enu_flu),
                           rates_flu_to_frd(state.rates_flu_rad_s), lat, lon, alt, pos_ned,
                           enu_to_ned(state.vel_enu_m_s), self.specific_force_frd_m_s2(state))
