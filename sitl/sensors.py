"""Sensor models: what the vehicle's IMU, magnetometer, barometer and GPS read, and the ground
truth the sim link publishes, from a `sitl.plant.PlantState` snapshot.

Pure: no I/O, no clock; simulated time comes in the snapshot. Inputs are world ENU / body FLU
(the plant's frames); every output is in the frames MAVLink uses (world NED, body FRD), converted
with `quadcommon.frames` only. Units are SI except where a name says otherwise (gauss, hPa, degC).
The figures come from a `sitl.sensor_profile.SensorProfile` (docs/sensors.md cites them).

Models, per sensor (each with its own seeded `random.Random` stream, so a run is the same every
time and changing one sensor's figures does not reshuffle another's draws; a process whose figures
are all zero draws nothing and adds exactly nothing):

- gyroscope, accelerometer (every call, i.e. every control tick of period `imu_period_s`):
  reading = truth + fixed bias + turn-on bias + bias walk + white noise, per FRD axis. The white noise's
  per-sample sigma is density / sqrt(period); vibration adds white noise whose density scales
  with total thrust / weight (motor thrusts from the snapshot). The bias walk is a first-order
  Gauss-Markov process, exact in discrete time: b' = phi b + sigma_b sqrt(1 - phi^2) w with
  phi = exp(-T/tau) and stationary sigma_b = walk sqrt(tau / 2); with tau = inf a pure random
  walk b' = b + walk sqrt(T) w.
- magnetometer: the body-frame Earth field (quadcommon.geomag, one constant vector) plus white
  noise, refreshed at its rate; between refreshes the last value is held and its
  HIL_SENSOR_UPDATED_FLAGS bits are clear.
- barometer: ISA pressure at the true altitude plus white noise and a Gauss-Markov drift (Pa),
  refreshed at its rate; pressure_alt is the ISA altitude of that pressure, temperature the
  true air's.
- GPS: position plus a Gauss-Markov error (stationary sigma, time constant; 0 = white), velocity
  plus its own, at its rate. A fix measured at t is delivered at the first tick at or after
  t + delay: `gps_due()` keeps the queue and returns the fixes due now, each stamped with its
  delivery time (what HIL_GPS.time_usec carries, as a real autopilot stamps a fix on receipt; the
  estimator subtracts EKF2_GPS_DELAY). eph and epv report the error's true 1-sigma per axis.

Failures (`inject_failure`, the pure state the process sets from MAV_CMD_INJECT_FAILURE or a
scheduled list): OFF delivers nothing (HIL_SENSOR: zeros and that sensor's bits cleared; GPS: no
fixes, and the ones in flight are lost), STUCK freezes the last value (bits still set), WRONG (GPS
only) offsets the measured position, OK restores.
"""
from __future__ import annotations

import math
import random
from collections import deque
from enum import IntEnum
from typing import NamedTuple

from quadcommon.frames import (enu_to_ned, flu_to_frd, ned_to_enu, quat_enu_flu_to_ned_frd,
                               quat_rotate_inverse, rates_flu_to_frd)
from quadcommon.geodesy import Home
from quadcommon.geomag import EARTH_FIELD_NED_GAUSS
from sitl.sensor_profile import DEFAULT_PROFILE, SensorProfile, load_profile

Vec3 = tuple[float, float, float]

# International Standard Atmosphere, troposphere (valid below 11 km AMSL).
ISA_SEA_LEVEL_HPA = 1013.25
ISA_SEA_LEVEL_K = 288.15
ISA_LAPSE_K_M = 0.0065
ISA_EXPONENT = 5.255877            # g0 M / (R L), dimensionless
KELVIN_TO_DEGC = -273.15
PA_PER_HPA = 100.0

MAG_FIELD_NED_GAUSS: Vec3 = EARTH_FIELD_NED_GAUSS

GPS_FIX_NONE = 0
GPS_FIX_3D = 3
# Reported accuracy never goes below this: 0 reads as "perfect" and some consumers divide by it.
GPS_MIN_ACCURACY_M = 0.01
GPS_WRONG_OFFSET_NED_M: Vec3 = (50.0, 0.0, 0.0)   # the default "wrong" fix: 50 m north

# HIL_SENSOR_UPDATED_FLAGS (MAVLink common): which HIL_SENSOR fields hold new data.
FIELDS_ACCEL = 0x007               # XACC | YACC | ZACC
FIELDS_GYRO = 0x038                # XGYRO | YGYRO | ZGYRO
FIELDS_MAG = 0x1C0                 # XMAG | YMAG | ZMAG
# ABS_PRESSURE | DIFF_PRESSURE | PRESSURE_ALT | TEMPERATURE: the pressure sensors. There is no
# airspeed sensor (diff_pressure reads 0); its bit follows the barometer's, as the sim link's
# 0x1FFF always did.
FIELDS_BARO = 0x1E00
FIELDS_ALL = 0x1FFF


class SensorUnit(IntEnum):
    """The sensors failures can be injected into; the values are MAVLink's FAILURE_UNIT."""
    GYRO = 0
    ACCEL = 1
    MAG = 2
    BARO = 3
    GPS = 4


class FailureKind(IntEnum):
    """The failure kinds modelled; the values are MAVLink's FAILURE_TYPE."""
    OK = 0
    OFF = 1
    STUCK = 2
    WRONG = 4


def isa_pressure_hpa(alt_amsl_m: float) -> float:
    """Static pressure (hPa) of the ISA at an altitude (m AMSL)."""
    return ISA_SEA_LEVEL_HPA * (1.0 - ISA_LAPSE_K_M / ISA_SEA_LEVEL_K * alt_amsl_m) ** ISA_EXPONENT


def isa_altitude_m(pressure_hpa: float) -> float:
    """Pressure altitude (m AMSL) of a static pressure (hPa): the inverse of isa_pressure_hpa."""
    return ISA_SEA_LEVEL_K / ISA_LAPSE_K_M * (1.0 - (pressure_hpa / ISA_SEA_LEVEL_HPA) ** (1.0 / ISA_EXPONENT))


def isa_temperature_degc(alt_amsl_m: float) -> float:
    """Air temperature (degC) of the ISA at an altitude (m AMSL)."""
    return ISA_SEA_LEVEL_K - ISA_LAPSE_K_M * alt_amsl_m + KELVIN_TO_DEGC


class InertialSample(NamedTuple):
    """What HIL_SENSOR carries, in MAVLink's frames and units."""
    accel_frd_m_s2: Vec3          # specific force (at rest: 0, 0, -g)
    gyro_frd_rad_s: Vec3
    mag_frd_gauss: Vec3
    abs_pressure_hpa: float
    pressure_alt_m: float         # AMSL, the altitude the measured pressure implies
    temperature_degc: float
    fields_updated: int = FIELDS_ALL   # HIL_SENSOR_UPDATED_FLAGS of the fields that are new


class GpsSample(NamedTuple):
    """What HIL_GPS carries. Without a fix the position and velocity fields are 0 and the
    accuracies NaN ("unknown")."""
    fix_type: int                 # 0 no fix, 3 3D fix
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    vel_ned_m_s: Vec3
    eph_m: float                  # 1-sigma horizontal position accuracy, per axis
    epv_m: float                  # 1-sigma vertical position accuracy
    satellites: int
    time_us: int = 0              # delivery time (HIL_GPS.time_usec)
    measured_us: int = 0          # when the receiver measured it (time_us - the delay)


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


OFF, STUCK = FailureKind.OFF, FailureKind.STUCK
_FAIL_ATTR = {SensorUnit.GYRO: "_fail_gyro", SensorUnit.ACCEL: "_fail_accel", SensorUnit.MAG: "_fail_mag",
              SensorUnit.BARO: "_fail_baro", SensorUnit.GPS: "_fail_gps"}
_NO_FIX = (GPS_FIX_NONE, 0.0, 0.0, 0.0, (0.0, 0.0, 0.0), math.nan, math.nan, 0)
_ZERO3: Vec3 = (0.0, 0.0, 0.0)
_TWO_PI = 2.0 * math.pi            # random.TWOPI


class _Markov:
    """Scalar first-order Gauss-Markov processes (one per axis) sampled every `dt_s`, exact in
    discrete time. sigma is the stationary 1-sigma; tau = 0 gives white noise, tau = inf a random
    walk whose `sigma` is then a density (per root hertz). Starts stationary (a random walk
    starts at 0)."""

    def __init__(self, rng: random.Random, sigmas, tau_s: float, dt_s: float):
        self.rng = rng
        if tau_s == 0.0:
            self.phi, drive = 0.0, list(sigmas)
            self.x = [0.0 for _ in sigmas]
        elif math.isinf(tau_s):
            self.phi, drive = 1.0, [s * math.sqrt(dt_s) for s in sigmas]
            self.x = [0.0 for _ in sigmas]
        else:
            self.phi = math.exp(-dt_s / tau_s)
            drive = [s * math.sqrt(1.0 - self.phi * self.phi) for s in sigmas]
            self.x = [rng.gauss(0.0, s) if s > 0.0 else 0.0 for s in sigmas]
        self.drive = drive
        self.active = any(d > 0.0 for d in drive)

    def step(self) -> list[float]:
        if self.active:
            gauss, phi = self.rng.gauss, self.phi
            self.x = [phi * x + d * gauss(0.0, 1.0) for x, d in zip(self.x, self.drive)]
        return self.x


class Sensors:
    """The vehicle's sensor suite around one home point.

    home: the geodetic origin of the local frame. gravity_m_s2: the plant's gravity (the
    airframe's), so that the IMU at rest reads exactly -g. profile: a SensorProfile or a profile
    name/path (default px4-gz). seed: one integer seeds every sensor's own stream. gps_warmup_s:
    simulated seconds without a GPS fix after t = 0. imu_period_s: the interval between calls of
    `inertial` (the control period), which turns noise densities into per-sample sigmas.
    mass_kg: the vehicle's mass, needed only by a profile with vibration noise (it scales with
    thrust / weight).
    """

    def __init__(self, home: Home, gravity_m_s2: float, profile: SensorProfile | str = DEFAULT_PROFILE,
                 seed: int = 0, gps_warmup_s: float = 0.0, imu_period_s: float = 0.002,
                 mass_kg: float | None = None, mag_field_ned_gauss: Vec3 = MAG_FIELD_NED_GAUSS):
        if not (math.isfinite(gps_warmup_s) and gps_warmup_s >= 0.0):
            raise ValueError(f"GPS warm-up must be a finite number of seconds >= 0, got {gps_warmup_s!r}")
        if not (math.isfinite(imu_period_s) and imu_period_s > 0.0):
            raise ValueError(f"IMU period must be a positive number of seconds, got {imu_period_s!r}")
        p = load_profile(profile)
        vibrates = any(p.gyro_vibration_rad_s_rthz) or any(p.accel_vibration_m_s2_rthz)
        if vibrates and not (mass_kg is not None and math.isfinite(mass_kg) and mass_kg > 0.0):
            raise ValueError(f"sensor profile {p.name} has vibration noise: it needs the vehicle's mass")
        self.home = home
        self.g_m_s2 = gravity_m_s2
        self.profile = p
        self.gps_warmup_s = gps_warmup_s
        self.imu_period_s = imu_period_s
        self.mag_field_enu_gauss = ned_to_enu(mag_field_ned_gauss)
        self._inv_weight_n = 1.0 / (mass_kg * gravity_m_s2) if vibrates else 0.0
        # One stream per sensor (string seeds are hashed deterministically, unlike tuples).
        self._rng = {u: random.Random(f"sitl-{u.name.lower()}-{seed}") for u in SensorUnit}
        rg, ra = self._rng[SensorUnit.GYRO], self._rng[SensorUnit.ACCEL]
        root = 1.0 / math.sqrt(imu_period_s)
        self._gyro_white = tuple(d * root for d in p.gyro_noise_rad_s_rthz)
        self._gyro_vib = tuple(d * root for d in p.gyro_vibration_rad_s_rthz) if any(p.gyro_vibration_rad_s_rthz) else None
        self._accel_white = tuple(d * root for d in p.accel_noise_m_s2_rthz)
        self._accel_vib = tuple(d * root for d in p.accel_vibration_m_s2_rthz) if any(p.accel_vibration_m_s2_rthz) else None
        self._gyro_bias0 = tuple(b + (rg.gauss(0.0, s) if s > 0.0 else 0.0)
                                 for b, s in zip(p.gyro_bias_rad_s, p.gyro_turn_on_bias_rad_s))
        self._accel_bias0 = tuple(b + (ra.gauss(0.0, s) if s > 0.0 else 0.0)
                                  for b, s in zip(p.accel_bias_m_s2, p.accel_turn_on_bias_m_s2))
        self._gyro_walk = _Markov(rg, _walk_sigmas(p.gyro_bias_walk_rad_s2_rthz, p.gyro_bias_tau_s),
                                  p.gyro_bias_tau_s, imu_period_s)
        self._accel_walk = _Markov(ra, _walk_sigmas(p.accel_bias_walk_m_s3_rthz, p.accel_bias_tau_s),
                                   p.accel_bias_tau_s, imu_period_s)
        self._gyro_plain = not (any(self._gyro_white) or self._gyro_vib or any(self._gyro_bias0)
                                or self._gyro_walk.active)
        self._accel_plain = not (any(self._accel_white) or self._accel_vib or any(self._accel_bias0)
                                 or self._accel_walk.active)
        # The white noise can be drawn ahead (`draw_ahead`) only where it is all the sensor's
        # stream draws per sample, at a fixed sigma: with no bias walk and no vibration.
        self._gyro_ahead_ok = any(self._gyro_white) and not (self._gyro_vib or self._gyro_walk.active)
        self._accel_ahead_ok = any(self._accel_white) and not (self._accel_vib or self._accel_walk.active)
        self._gyro_ahead: Vec3 | None = None       # the next sample's white noise, drawn ahead
        self._accel_ahead: Vec3 | None = None
        self._mag_period_us = _period_us(p.mag_rate_hz)
        self._baro_period_us = _period_us(p.baro_rate_hz)
        self._gps_period_us = _period_us(p.gps_rate_hz)
        self._gps_delay_us = int(round(p.gps_delay_s * 1e6))
        self._baro_drift = _Markov(self._rng[SensorUnit.BARO], (p.baro_drift_pa,), p.baro_drift_tau_s,
                                   self._baro_period_us * 1e-6)
        gps_dt = self._gps_period_us * 1e-6
        sh, sv = p.gps_pos_sigma_h_m, p.gps_pos_sigma_v_m
        self._gps_pos_err = _Markov(self._rng[SensorUnit.GPS], (sh, sh, sv), p.gps_pos_tau_s, gps_dt)
        vh, vv = p.gps_vel_sigma_h_m_s, p.gps_vel_sigma_v_m_s
        self._gps_vel_err = _Markov(self._rng[SensorUnit.GPS], (vh, vh, vv), p.gps_vel_tau_s, gps_dt)
        self._eph_m = max(sh, GPS_MIN_ACCURACY_M)
        self._epv_m = max(sv, GPS_MIN_ACCURACY_M)
        self.reset_schedule()
        self._fail_gyro = self._fail_accel = self._fail_mag = self._fail_baro = self._fail_gps = FailureKind.OK
        self._gps_offset_ned_m: Vec3 = _ZERO3

    def reset_schedule(self) -> None:
        """Forget when each sensor last refreshed and the fixes in flight (a restart at t = 0)."""
        self._next_mag_us = self._next_baro_us = self._next_gps_us = 0
        self._gps_queue: deque[GpsSample] = deque()
        self._last_gyro = self._last_accel = self._last_mag = _ZERO3
        self._last_baro = (0.0, 0.0, 0.0)         # abs pressure hPa, pressure alt m, temperature degC
        self._last_fix: GpsSample | None = None

    # -- failures ----------------------------------------------------------------------------
    def inject_failure(self, unit: SensorUnit, kind: FailureKind,
                       offset_ned_m: Vec3 = GPS_WRONG_OFFSET_NED_M) -> None:
        """Set one sensor's failure state (OK restores it). WRONG is modelled for GPS only: its
        measured position is offset by `offset_ned_m`. Raises ValueError for a combination that
        is not modelled (the process answers MAV_RESULT_UNSUPPORTED)."""
        unit, kind = SensorUnit(unit), FailureKind(kind)
        if kind is FailureKind.WRONG and unit is not SensorUnit.GPS:
            raise ValueError(f"failure {kind.name.lower()} is not modelled for the {unit.name.lower()}")
        if kind is FailureKind.WRONG:
            if not all(math.isfinite(v) for v in offset_ned_m):
                raise ValueError(f"GPS offset must be finite, got {offset_ned_m!r}")
            self._gps_offset_ned_m = tuple(float(v) for v in offset_ned_m)
        if unit is SensorUnit.GPS and kind is FailureKind.OFF:
            self._gps_queue.clear()               # a dead receiver delivers nothing more
        setattr(self, _FAIL_ATTR[unit], kind)

    def failure(self, unit: SensorUnit) -> FailureKind:
        return getattr(self, _FAIL_ATTR[SensorUnit(unit)])

    # -- noise-free models -----------------------------------------------------------------
    def specific_force_frd_m_s2(self, state) -> Vec3:
        """What an ideal accelerometer reads: kinematic acceleration minus gravity, in the body.
        In ENU gravity is (0, 0, -g), so f = a + (0, 0, g)."""
        a = state.accel_enu_m_s2
        f_flu = quat_rotate_inverse(state.quat_enu_flu, (a[0], a[1], a[2] + self.g_m_s2))
        return flu_to_frd(f_flu)

    def altitude_amsl_m(self, state) -> float:
        """The true altitude AMSL: the one `truth()` gets from `Home.to_global`, which is
        home's altitude less the NED down coordinate."""
        return self.home.alt_m - enu_to_ned(state.pos_enu_m)[2]

    def mag_frd_gauss_exact(self, state) -> Vec3:
        return flu_to_frd(quat_rotate_inverse(state.quat_enu_flu, self.mag_field_enu_gauss))

    # -- sensors ---------------------------------------------------------------------------
    def inertial(self, state, truth: TruthSample | None = None) -> InertialSample:
        """IMU, magnetometer and barometer readings for HIL_SENSOR at the snapshot's time. Call
        once per control tick. Pass the step's `truth` (from truth()) to reuse its specific force,
        rates and altitude instead of computing them again; without it only those three are
        computed (the same values truth() would give), not the whole truth: in a flight on
        sensors nobody needs the rest before the step's datagram has gone."""
        if truth is None:
            rates = rates_flu_to_frd(state.rates_flu_rad_s)
            specific_force = self.specific_force_frd_m_s2(state)
            alt_amsl_m = None                 # computed when the barometer refreshes
        else:
            rates, specific_force, alt_amsl_m = truth.rates_frd_rad_s, truth.accel_frd_m_s2, truth.alt_amsl_m
        t_us = int(round(state.t_s * 1e6))
        fields = 0
        scale = 0.0
        if self._inv_weight_n:
            th = state.thrust_n
            scale = (th[0] + th[1] + th[2] + th[3]) * self._inv_weight_n
        # -- gyro
        kind = self._fail_gyro
        if kind is OFF:
            gyro = _ZERO3
        else:
            fields = FIELDS_GYRO
            if kind is STUCK:
                gyro = self._last_gyro
            elif self._gyro_plain:
                gyro = self._last_gyro = rates
            else:
                gyro = self._last_gyro = _imu(rates, self._gyro_bias0, self._gyro_walk,
                                              self._gyro_white, self._gyro_vib, scale, self._rng[SensorUnit.GYRO],
                                              self._gyro_ahead)
                self._gyro_ahead = None
        # -- accel
        kind = self._fail_accel
        if kind is OFF:
            accel = _ZERO3
        else:
            fields |= FIELDS_ACCEL
            if kind is STUCK:
                accel = self._last_accel
            elif self._accel_plain:
                accel = self._last_accel = specific_force
            else:
                accel = self._last_accel = _imu(specific_force, self._accel_bias0, self._accel_walk,
                                                self._accel_white, self._accel_vib, scale,
                                                self._rng[SensorUnit.ACCEL], self._accel_ahead)
                self._accel_ahead = None
        # -- magnetometer, at its rate
        mag = self._last_mag
        if t_us >= self._next_mag_us:
            self._next_mag_us = _next_due(self._next_mag_us, self._mag_period_us, t_us)
            kind = self._fail_mag
            if kind is OFF:
                mag = _ZERO3
            else:
                fields |= FIELDS_MAG
                if kind is not STUCK:
                    mag = self.mag_frd_gauss_exact(state)
                    sd = self.profile.mag_noise_gauss
                    if sd > 0.0:
                        nx, ny, nz = _gauss3(self._rng[SensorUnit.MAG], sd, sd, sd)
                        mag = (mag[0] + nx, mag[1] + ny, mag[2] + nz)
            self._last_mag = mag
        # -- barometer, at its rate
        baro = self._last_baro
        if t_us >= self._next_baro_us:
            self._next_baro_us = _next_due(self._next_baro_us, self._baro_period_us, t_us)
            kind = self._fail_baro
            if kind is OFF:
                baro = (0.0, 0.0, 0.0)
            else:
                fields |= FIELDS_BARO
                if kind is not STUCK:
                    if alt_amsl_m is None:
                        alt_amsl_m = self.altitude_amsl_m(state)
                    baro = self._baro(alt_amsl_m)
            self._last_baro = baro
        return InertialSample(accel, gyro, mag, baro[0], baro[1], baro[2], fields)

    def draw_ahead(self) -> None:
        """Draw the next IMU sample's white noise now, where that is all its sensor's stream
        draws per sample; the next `inertial` adds it instead of drawing. The numbers are the
        ones it would have drawn, in the same order from the same stream, whenever this is
        called between two samples, and however often (a noise drawn ahead waits, through a
        failure, until a sample uses it). The plant calls it right after sending a step's
        datagram, so that the draws happen while the flight controller computes."""
        if self._gyro_ahead_ok and self._gyro_ahead is None:
            self._gyro_ahead = _gauss3(self._rng[SensorUnit.GYRO], *self._gyro_white)
        if self._accel_ahead_ok and self._accel_ahead is None:
            self._accel_ahead = _gauss3(self._rng[SensorUnit.ACCEL], *self._accel_white)

    def _baro(self, alt_m: float) -> tuple[float, float, float]:
        p = self.profile
        err_pa = self._baro_drift.step()[0]
        if p.baro_noise_pa > 0.0:
            err_pa += self._rng[SensorUnit.BARO].gauss(0.0, p.baro_noise_pa)
        pressure_hpa = isa_pressure_hpa(alt_m)
        if err_pa == 0.0:
            return (pressure_hpa, alt_m, isa_temperature_degc(alt_m))
        pressure_hpa += err_pa / PA_PER_HPA
        return (pressure_hpa, isa_altitude_m(pressure_hpa), isa_temperature_degc(alt_m))

    def gps_due(self, state) -> list[GpsSample]:
        """Call once per control tick: measures a fix when one is due at the profile's rate, and
        returns the fixes whose delivery time has come (usually none, at most one), each with
        time_us = now."""
        t_us = int(round(state.t_s * 1e6))
        if t_us >= self._next_gps_us:
            self._next_gps_us = _next_due(self._next_gps_us, self._gps_period_us, t_us)
            if self._fail_gps is not OFF:
                self._gps_queue.append(self._measure_gps(state, t_us))
        queue = self._gps_queue
        out = []
        while queue and queue[0].time_us <= t_us:
            fix = queue.popleft()
            if self._fail_gps is STUCK and self._last_fix is not None:
                fix = self._last_fix._replace(time_us=fix.time_us, measured_us=fix.measured_us)
            self._last_fix = fix
            out.append(fix._replace(time_us=t_us))
        return out

    def _measure_gps(self, state, t_us: int) -> GpsSample:
        deliver_us = t_us + self._gps_delay_us
        if state.t_s < self.gps_warmup_s:
            return GpsSample(*_NO_FIX, deliver_us, t_us)
        pn, pe, pd = enu_to_ned(state.pos_enu_m)
        vn, ve, vd = enu_to_ned(state.vel_enu_m_s)
        en, ee, ed = self._gps_pos_err.step()
        wn, we, wd = self._gps_vel_err.step()
        pn, pe, pd = pn + en, pe + ee, pd + ed
        if self._fail_gps is FailureKind.WRONG:
            on, oe, od = self._gps_offset_ned_m
            pn, pe, pd = pn + on, pe + oe, pd + od
        lat, lon, alt = self.home.to_global(pn, pe, pd)
        return GpsSample(GPS_FIX_3D, lat, lon, alt, (vn + wn, ve + we, vd + wd), self._eph_m, self._epv_m,
                         self.profile.gps_satellites, deliver_us, t_us)

    def truth(self, state) -> TruthSample:
        """The exact state in MAVLink's frames, for ground-truth messages and as the base of the
        sensor readings."""
        pos_ned = enu_to_ned(state.pos_enu_m)
        lat, lon, alt = self.home.to_global(pos_ned[0], pos_ned[1], pos_ned[2])
        return TruthSample(quat_enu_flu_to_ned_frd(state.quat_enu_flu),
                           rates_flu_to_frd(state.rates_flu_rad_s), lat, lon, alt, pos_ned,
                           enu_to_ned(state.vel_enu_m_s), self.specific_force_frd_m_s2(state))


def _imu(true3: Vec3, bias0: Vec3, walk: _Markov, white: Vec3, vib: Vec3 | None, scale: float,
         rng: random.Random, ahead: Vec3 | None = None) -> Vec3:
    """One IMU reading: truth + turn-on bias + bias walk + white noise (with vibration, whose
    sigma scales with thrust / weight and adds to the sensor's in variance), the white noise
    `ahead` if it was drawn ahead. Written out per axis: it runs every control tick."""
    bx, by, bz = bias0
    if walk.active:
        w = walk.step()
        bx += w[0]
        by += w[1]
        bz += w[2]
    sx, sy, sz = white
    if vib is not None:
        vx, vy, vz = vib[0] * scale, vib[1] * scale, vib[2] * scale
        sx, sy, sz = (math.sqrt(sx * sx + vx * vx), math.sqrt(sy * sy + vy * vy),
                      math.sqrt(sz * sz + vz * vz))
    if sx or sy or sz:
        nx, ny, nz = ahead if ahead is not None else _gauss3(rng, sx, sy, sz)
        return (true3[0] + bx + nx, true3[1] + by + ny, true3[2] + bz + nz)
    return (true3[0] + bx, true3[1] + by, true3[2] + bz)


def _gauss3(rng: random.Random, sx: float, sy: float, sz: float) -> Vec3:
    """(rng.gauss(0.0, sx), rng.gauss(0.0, sy), rng.gauss(0.0, sz)), drawn in that order: the
    same numbers, and the same state of `rng` after, as CPython's Random.gauss (Box-Muller in
    pairs, the second of a pair kept in `gauss_next`), written out because three calls took
    1.0 us of every IMU sample against 0.7 us. tests/test_sensors.py pins it to Random.gauss."""
    rand = rng.random
    z = rng.gauss_next
    x2pi = rand() * _TWO_PI
    g2rad = math.sqrt(-2.0 * math.log(1.0 - rand()))
    if z is None:                  # two pairs: this one gives x and y, the next z and a spare
        x, y = math.cos(x2pi) * g2rad, math.sin(x2pi) * g2rad
        x2pi = rand() * _TWO_PI
        g2rad = math.sqrt(-2.0 * math.log(1.0 - rand()))
        rng.gauss_next = math.sin(x2pi) * g2rad
        return (0.0 + x * sx, 0.0 + y * sy, 0.0 + math.cos(x2pi) * g2rad * sz)
    rng.gauss_next = None          # the spare gives x, one new pair y and z
    return (0.0 + z * sx, 0.0 + math.cos(x2pi) * g2rad * sy, 0.0 + math.sin(x2pi) * g2rad * sz)


def _walk_sigmas(walk3, tau_s: float):
    """The Gauss-Markov sigmas of a bias walk density: stationary walk sqrt(tau / 2); a pure
    random walk (tau = inf) keeps the density."""
    if math.isinf(tau_s) or tau_s == 0.0:
        return walk3
    return tuple(w * math.sqrt(0.5 * tau_s) for w in walk3)


def _period_us(rate_hz: float) -> int:
    return max(1, int(round(1e6 / rate_hz)))


def _next_due(next_us: int, period_us: int, t_us: int) -> int:
    """The next refresh mark after t_us: marks are multiples of the period, so a rate that does
    not divide the control rate still keeps its average (the first tick at or after each mark)."""
    while next_us <= t_us:
        next_us += period_us
    return next_us
