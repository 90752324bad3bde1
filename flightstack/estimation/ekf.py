"""An error-state extended Kalman filter on the IMU, GPS, barometer and magnetometer, with PX4
EKF2's structure: a delayed fusion horizon and an output predictor.

Frames and units: world ENU, body FLU, SI (the project's convention). Inputs arrive in MAVLink's
frames (NED/FRD, `flightstack.inputs`) and are converted with quadcommon.frames on entry; the
estimate (`VehicleState`) is ENU/FLU at the current time.

State. Nominal: position p, velocity v (ENU), attitude q (FLU -> ENU), gyro bias bg and
accelerometer bias ba (FLU), baro offset bb (baro height minus true height, m). Error (16):
dp, dv, dtheta, dbg, dba, dbb, where dtheta is a rotation in the world frame (R = Exp(dtheta) R^).

Delay compensation (PX4 EKF2's scheme). GPS fixes are delivered EKF2_GPS_DELAY after they were
measured (the plant stamps HIL_GPS with the delivery time, as a receiver's host does). So the
filter runs at a delayed time horizon t_h = now - D, D = the largest configured sensor delay:
each IMU sample is buffered and applied to the filter D later, and every observation is buffered
and fused when the horizon reaches its measurement time. A fix is thus fused against the state of
the instant it was measured, and the velocity estimate does not lag an accelerating vehicle.
The controllers need the present, so an output predictor integrates the same IMU samples (bias
corrected with the filter's estimate) at the current time, and is pulled towards the filter:
at each horizon step the output state stored for t_h is compared with the filter's state; the
attitude error is fed back as a delta-angle correction with gain 0.5 dt / D (half the error over
one delay), the velocity and position errors by a complementary filter with time constants
EKF2_TAU_VEL / EKF2_TAU_POS (proportional plus a small integral term, PX4's form, here in its
continuous-time equivalent so it does not depend on the IMU rate). The correction is applied to
every buffered output state too (one running offset), so it is not fed back again D later.

Prediction. Nominal at every IMU sample (the control rate): trapezoidal delta angle and delta
velocity, q <- q (x) Exp(dtheta), the delta velocity rotated at mid-interval, trapezoidal
position. Covariance every EKF2_PREDICT_US (100 Hz) and before any fusion, over the interval
since the last step: P <- Phi P Phi^T + Q with
    Phi = I + [dp/dv = T I; dv/dtheta = -[a_w T]x; dv/dba = -R T; dtheta/dbg = -R T]
(a_w T the world specific-force increment over the interval) and Q from PX4's noise parameters
as densities (params module).

Fusion: sequential scalar updates, each gated by its test ratio innovation^2 / (gate^2 S):
GPS horizontal position (both axes rejected if either fails), GPS height, GPS velocity (3 axes
together), baro height (z + bb), magnetic heading (the direction of the measured field rotated
into the world, against magnetic north from the declination of quadcommon.geomag, with the tilt
terms of its Jacobian). A source whose fusion times out (EKF2_NOAID_TOUT) and then
returns resets the position and velocity to it, as PX4 does. Without GPS a fake position is
fused with EKF2_NOAID_NOISE so the velocity cannot run away, and zero velocity while the IMU
shows the vehicle at rest (on the ground before take-off).

Alignment: on a static period (ALIGN_S, gyro and accelerometer quiet), tilt from the averaged
specific force, heading from the averaged magnetometer; `reset(known)` instead initialises at a
known state (the in-process paper cases, which start in free air).

Bad input never reaches the state: a sample with a non-finite or out-of-range field is refused
and counted (EkfStatus.rejected_inputs), and a missing IMU stops the prediction and, after
IMU_TIMEOUT_US, makes the estimate invalid.

Accelerometer lost (its HIL_SENSOR bits absent while the gyro's are present: off, or found stuck
by the flight controller's flightstack.sensorcheck): the attitude is still integrated from the
gyro, and the velocity is predicted from the specific force the flight controller's actuator model says
the motors deliver (set_assumed_force: the collective thrust over the mass, along body up; zero
world acceleration when none is given), with ACCEL_LOST_Q of process noise for what that model
misses (drag, wind, motor spread), and GPS velocity and position and the baro correct it. The model says nothing about tilt or accelerometer bias, so
those states stop being coupled to velocity (their cross-covariances are cleared and Phi's
dv/dtheta, dv/dba blocks are zero): GPS cannot mis-correct the tilt. EkfStatus.accel_lost says so.

Cost: scalar floats on the per-sample path (nominal and output predictor); numpy only for the
covariance (100 Hz) and the fusions. closedloop/bench_ekf.py measures it.
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np

from quadcommon.frames import euler_to_quat, frd_to_flu, ned_to_enu, quat_to_euler, wrap_pi
from quadcommon.geodesy import DEFAULT_HOME, Home
from quadcommon.geomag import declination_rad
from flightstack.estimation.params import EkfParams
from flightstack.estimation.status import EkfStatus, Measurement, Reason, Source, Validity
from flightstack.inputs import GpsFix, ImuSample, VehicleState

N_STATES = 16
IP, IV, IT, IBG, IBA, IBB = 0, 3, 6, 9, 12, 15

# HIL_SENSOR_UPDATED_FLAGS (MAVLink common)
_ACCEL_BITS, _GYRO_BITS, _MAG_BITS = 0x007, 0x038, 0x1C0
_BARO_BITS = 0x200 | 0x800                   # ABS_PRESSURE | PRESSURE_ALT
_TEMP_BIT = 0x1000

# Plausibility limits: beyond a MEMS IMU's full scale (16 g, 2000 deg/s), a magnetometer's range,
# the troposphere's pressures and a multicopter's speeds a reading is not physical.
ACCEL_LIMIT_M_S2 = 16.0 * 9.80665
GYRO_LIMIT_RAD_S = math.radians(2000.0)
MAG_LIMIT_GAUSS = 8.0
PRESSURE_RANGE_HPA = (100.0, 1200.0)
ALTITUDE_RANGE_M = (-1000.0, 15000.0)
GPS_SPEED_LIMIT_M_S = 100.0                  # PX4's EKF2_VEL_LIM default

DT_MIN_S, DT_MAX_S = 0.000125, 0.02          # PX4's mc_rate_control clamp of the IMU interval
IMU_TIMEOUT_US = 100_000
ALIGN_S = 1.0                                # static period for gravity and heading alignment
ALIGN_GYRO_MAX_RAD_S = 0.1
ALIGN_ACCEL_TOL = 0.1                        # | |f| - g | / g while aligning
FAKE_POS_PERIOD_US = 200_000                 # fake position and zero velocity at 5 Hz without GPS
REST_GYRO_RAD_S = 0.05                       # at rest: every sample this quiet for REST_S
REST_ACCEL_TOL = 0.05                        # | |f| - g | / g
REST_S = 0.5
ZERO_VEL_NOISE_M_S = 0.1                     # our choice (PX4 fuses zero velocity at rest too)
ACCEL_LOST_Q = 1.0                           # (m/s)^2 per s of velocity random walk, accel lost
OBS_RATE_TOL_US = 1000                       # a fusion window may close this much early
BIAS_CHECK_FRACTION = 0.75                   # PX4 commander: bias > 0.75 limit + 3 sigma fails


class _Track:
    """Fusion bookkeeping of one measurement, turned into a status Measurement on request."""
    __slots__ = ("innov", "var", "ratio", "fused", "rejected", "n_fused", "n_rejected", "last_fused_us",
                 "last_try_us")

    def __init__(self):
        self.innov = self.var = self.ratio = ()
        self.fused = self.rejected = False
        self.n_fused = self.n_rejected = 0
        self.last_fused_us = -1
        self.last_try_us = -1

    def record(self, t_us, innov, var, ratio, fused: bool):
        self.innov, self.var, self.ratio = tuple(innov), tuple(var), tuple(ratio)
        self.fused, self.rejected = fused, not fused
        self.last_try_us = t_us
        if fused:
            self.n_fused += 1
            self.last_fused_us = t_us
        else:
            self.n_rejected += 1

    def snapshot(self) -> Measurement:
        return Measurement(self.innov, self.var, self.ratio, self.fused, self.rejected, self.n_fused,
                           self.n_rejected, self.last_fused_us)


class _Averager:
    """Averages the samples of one sensor over windows of at least 1/rate (EKF2_*_RATE), so the
    filter fuses at most that often without throwing samples away."""
    __slots__ = ("period_us", "sum", "n", "t_sum", "t_last")

    def __init__(self, rate_hz: float, width: int):
        self.period_us = max(0, int(1e6 / rate_hz) - OBS_RATE_TOL_US)
        self.sum = [0.0] * width
        self.n = 0
        self.t_sum = 0
        self.t_last = None

    def add(self, t_us: int, values):
        """Add a sample; return (mean time, mean values) when a window closes, else None."""
        s = self.sum
        for i, v in enumerate(values):
            s[i] += v
        self.n += 1
        self.t_sum += t_us
        if self.t_last is not None and t_us - self.t_last < self.period_us:
            return None
        n = self.n
        out = (self.t_sum // n, [v / n for v in s])
        self.sum = [0.0] * len(s)
        self.n = 0
        self.t_sum = 0
        self.t_last = t_us
        return out


def _rot(q):
    """Rotation matrix (body FLU -> world ENU) of a unit quaternion, as nested tuples."""
    w, x, y, z = q
    return ((1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)),
            (2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)),
            (2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)))


def _exp_left(q, dx, dy, dz):
    """Exp(d) (x) q: q rotated by the small world-frame rotation vector d (rad), normalised."""
    a = math.sqrt(dx * dx + dy * dy + dz * dz)
    if a > 1e-12:
        s = math.sin(0.5 * a) / a
        ew, ex, ey, ez = math.cos(0.5 * a), dx * s, dy * s, dz * s
    else:
        ew, ex, ey, ez = 1.0, 0.5 * dx, 0.5 * dy, 0.5 * dz
    w, x, y, z = q
    nw = ew * w - ex * x - ey * y - ez * z
    nx = ew * x + ex * w + ey * z - ez * y
    ny = ew * y - ex * z + ey * w + ez * x
    nz = ew * z + ex * y - ey * x + ez * w
    n = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    if nw < 0.0:
        n = -n
    return (nw * n, nx * n, ny * n, nz * n)


class Ekf:
    """The estimator. Call `on_imu` with every HIL_SENSOR sample (the control tick) and `on_gps`
    with every fix; read `state` (the present, output-predicted), `valid` and `status`.

    params: EkfParams (PX4's EKF2 names and defaults). home: the geodetic origin of the local
    frame (what GPS fixes refer to). gravity_m_s2: the gravity the accelerometer feels at rest.
    """

    def __init__(self, params: EkfParams | None = None, home: Home | None = None,
                 gravity_m_s2: float = 9.80665, defer: bool = False):
        if not (math.isfinite(gravity_m_s2) and gravity_m_s2 > 0.0):
            raise ValueError(f"gravity must be a positive number of m/s^2, got {gravity_m_s2!r}")
        self.home = home if home is not None else Home(*DEFAULT_HOME)
        self.g = gravity_m_s2
        self.defer = defer
        self._pending = False                    # deferred horizon work not yet done (catch_up)
        self._apply_params(params if params is not None else EkfParams())
        self.reset()

    # -- configuration ------------------------------------------------------------------------
    def _apply_params(self, p: EkfParams) -> None:
        self.params = p
        self._lag_us = int(round(1000.0 * max(p.EKF2_GPS_DELAY, p.EKF2_BARO_DELAY, p.EKF2_MAG_DELAY)))
        self._gps_delay_us = int(round(1000.0 * p.EKF2_GPS_DELAY))
        self._baro_delay_us = int(round(1000.0 * p.EKF2_BARO_DELAY))
        self._mag_delay_us = int(round(1000.0 * p.EKF2_MAG_DELAY))
        t_px4 = p.EKF2_PREDICT_US * 1e-6
        self._predict_s = t_px4
        # Variance densities (per second of prediction) equal to PX4's (sigma T)^2 per step T.
        self._q_vel = p.EKF2_ACC_NOISE ** 2 * t_px4
        self._q_ang = p.EKF2_GYR_NOISE ** 2 * t_px4
        self._q_bg = p.EKF2_GYR_B_NOISE ** 2 * t_px4
        self._q_ba = p.EKF2_ACC_B_NOISE ** 2 * t_px4
        self._q_bb = p.EKF2_BARO_B_NSD ** 2
        self._q_rate = np.array([0.0] * 3 + [self._q_vel] * 3 + [self._q_ang] * 3 + [self._q_bg] * 3
                                + [self._q_ba] * 3 + [self._q_bb])
        if getattr(self, "_accel_lost", False):
            self._q_rate[3:6] = ACCEL_LOST_Q
        self._gain_dt = -1.0                     # output-predictor gains, computed for this dt
        self._decl = declination_rad() if p.EKF2_DECL_TYPE == 1 else math.radians(p.EKF2_MAG_DECL)
        self._mag_north_enu = 0.5 * math.pi - self._decl     # ENU angle of magnetic north

    def set_landed(self, landed: bool) -> None:
        """The vehicle's land detector (PX4 feeds EKF2 vehicle_land_detected): zero velocity is
        fused only on the ground. A hover, or a climb or descent at constant speed, reads like
        rest to the IMU, and fusing zero velocity then would pull the estimate off the motion."""
        self._landed = landed

    def set_params(self, params: EkfParams) -> None:
        """Take new parameters. Noise, gates and limits apply from the next sample; a change of
        the delays moves the fusion horizon and so restarts the filter (reset)."""
        self.catch_up()                          # the sample before the change, with the old values
        old_lag = self._lag_us
        self._apply_params(params)
        if self._lag_us != old_lag:
            self.reset()

    def reset(self, known: VehicleState | None = None) -> None:
        """Forget everything and align again on the next static period; or, given the `known`
        state (ENU/FLU), start aligned there with small uncertainty: the documented shortcut of
        the in-process paper cases, whose vehicle starts at rest in free air."""
        p = self.params
        self._pending = False
        self._euler_of = self._euler = None      # the output attitude _publish last converted
        self._aligned = False
        self._state: VehicleState | None = None
        self._t_imu = None                       # time of the last accepted IMU sample (us)
        self._t_input = None                     # time of the last HIL_SENSOR, usable or not
        self._gyro_prev = self._accel_prev = None
        self._align_n = 0
        self._align_t0 = None
        self._align_f = [0.0, 0.0, 0.0]
        self._align_m = [0.0, 0.0, 0.0]
        self._align_mn = 0
        self._imu_buf: deque = deque()
        self._out_buf: deque = deque()
        self._gps_q: deque = deque()
        self._baro_q: deque = deque()
        self._mag_q: deque = deque()
        self._baro_avg = _Averager(p.EKF2_BARO_RATE, 1)
        self._mag_avg = _Averager(p.EKF2_MAG_RATE, 3)
        self._track = {s: _Track() for s in (Source.GPS_POS, Source.GPS_VEL, Source.GPS_HGT, Source.BARO,
                                              Source.MAG)}
        self._rejected = {s: 0 for s in (Source.IMU, Source.GPS_POS, Source.BARO, Source.MAG)}
        self._imu_rejected_us = -1
        self._accel_lost = False
        self._assumed_f = None
        self.last_reset_m = 0.0
        self._q_rate[3:6] = self._q_vel
        self._resets = 0
        self._gps_fix: GpsFix | None = None
        self._gps_fail = Reason.GPS_FIX
        self._gps_pass_since_us = None
        self._gps_checks_passed = False
        self._gps_aiding = False                 # GPS position fusion active (reset done)
        self._gps_hgt_started = False
        self._bb_init = False
        self._fake_next_us = 0
        self._rest_s = 0.0                       # how long the IMU has looked at rest
        self._landed = getattr(self, "_landed", True)   # the land detector's verdict (set_landed)
        self._landed_h = self._landed            # ... as it stood when the horizon step was due
        self._fake_pos = (0.0, 0.0)
        self._t_h = 0
        # nominal state at the horizon
        self._p = (0.0, 0.0, 0.0)
        self._v = (0.0, 0.0, 0.0)
        self._q = (1.0, 0.0, 0.0, 0.0)
        self._bg = (0.0, 0.0, 0.0)
        self._ba = (0.0, 0.0, 0.0)
        self._bb = 0.0
        self._P = np.zeros((N_STATES, N_STATES))
        self._dx = np.zeros(N_STATES)
        self._acc_dt = 0.0
        self._acc_dv = [0.0, 0.0, 0.0]           # world specific-force increment since the last step
        # output predictor at the current time
        self._qo, self._vo, self._po = self._q, self._v, self._p
        self._att_corr = (0.0, 0.0, 0.0)
        self._off_v = (0.0, 0.0, 0.0)            # correction applied to every buffered output
        self._off_p = (0.0, 0.0, 0.0)
        self._int_v = (0.0, 0.0, 0.0)            # integral of the output error (m/s * s, m * s)
        self._int_p = (0.0, 0.0, 0.0)
        if known is not None:
            self._start(known.quat_enu_flu, known.pos_enu_m, known.vel_enu_m_s, known.time_us,
                        att_sigma=0.005, pos_sigma=0.01, vel_sigma=0.01)

    # -- public interface ---------------------------------------------------------------------
    @property
    def state(self) -> VehicleState | None:
        """The current estimate (output predictor), or None before alignment."""
        return self._state

    @property
    def valid(self) -> bool:
        """Fit to fly on: aligned, IMU alive, attitude, velocity, position and height valid."""
        if not self._aligned or self._imu_timed_out():
            return False
        return self._pos_valid() and self._vel_valid() and self._hgt_valid()

    def on_imu(self, s: ImuSample) -> None:
        """One HIL_SENSOR sample (IMU, magnetometer and barometer, MAVLink frames)."""
        if self._pending:
            self.catch_up()
        t = s.time_us
        if self._t_input is not None and t <= self._t_input:
            return                               # a repeated or older sample: nothing new
        self._t_input = t
        fu = s.fields_updated
        if fu & _MAG_BITS == _MAG_BITS and self.params.EKF2_MAG_TYPE == 1:
            self._mag_sample(t, s.mag_frd_gauss)
        if fu & _BARO_BITS == _BARO_BITS:
            self._baro_sample(t, s)
        if fu & _GYRO_BITS != _GYRO_BITS:
            return                               # no gyro this tick: no prediction
        accel_lost = fu & _ACCEL_BITS != _ACCEL_BITS
        if accel_lost != self._accel_lost:
            if not self._aligned:
                return                           # alignment needs both
            self._set_accel_lost(accel_lost)
        ax, ay, az = self._assumed_accel_frd() if accel_lost else s.accel_frd_m_s2
        gx, gy, gz = s.gyro_frd_rad_s
        chk = ax + ay + az + gx + gy + gz
        if (chk - chk != 0.0 or abs(ax) > ACCEL_LIMIT_M_S2 or abs(ay) > ACCEL_LIMIT_M_S2
                or abs(az) > ACCEL_LIMIT_M_S2 or abs(gx) > GYRO_LIMIT_RAD_S or abs(gy) > GYRO_LIMIT_RAD_S
                or abs(gz) > GYRO_LIMIT_RAD_S):
            self._rejected[Source.IMU] += 1
            self._imu_rejected_us = t
            return
        self._imu(t, frd_to_flu((ax, ay, az)), frd_to_flu((gx, gy, gz)))

    def on_gps(self, fix: GpsFix) -> None:
        """One HIL_GPS fix; its time_us is the delivery time (measured EKF2_GPS_DELAY earlier)."""
        if self._pending:
            self.catch_up()
        if fix.fix_type >= 3:
            vals = (fix.lat_deg, fix.lon_deg, fix.alt_amsl_m, *fix.vel_ned_m_s, fix.eph_m, fix.epv_m)
            chk = sum(vals)
            if (chk - chk != 0.0 or not -90.0 <= fix.lat_deg <= 90.0 or not -180.0 <= fix.lon_deg <= 180.0
                    or not ALTITUDE_RANGE_M[0] <= fix.alt_amsl_m <= ALTITUDE_RANGE_M[1]
                    or max(abs(v) for v in fix.vel_ned_m_s) > GPS_SPEED_LIMIT_M_S
                    or fix.eph_m < 0.0 or fix.epv_m < 0.0):
                self._rejected[Source.GPS_POS] += 1
                return
        t = fix.time_us
        self._gps_fix = fix
        self._gps_fail = self._gps_check(fix)
        if self._gps_fail is not Reason.NONE:
            self._gps_pass_since_us = None
            self._gps_checks_passed = self._gps_checks_passed and self._aligned and self._gps_aiding
            return
        if self._gps_pass_since_us is None:
            self._gps_pass_since_us = t
        if t - self._gps_pass_since_us >= self.params.EKF2_REQ_GPS_H * 1e6:
            self._gps_checks_passed = True
        if not self._gps_checks_passed or not self._aligned:
            return                               # (a fix measured before alignment is of no use)
        north, east, down = self.home.to_local(fix.lat_deg, fix.lon_deg, fix.alt_amsl_m)
        self._gps_q.append((t - self._gps_delay_us, (east, north, -down), ned_to_enu(fix.vel_ned_m_s),
                            fix.eph_m, fix.epv_m))

    @property
    def reset_count(self) -> int:
        """Position resets to GPS so far (the first starts GPS aiding); `last_reset_m` is the
        horizontal jump of the last one."""
        return self._resets

    def rejecting(self, src: Source) -> bool:
        """The last fusion attempt of this measurement failed its gate (cheap: no snapshot)."""
        return self._track[src].rejected

    @property
    def imu_ok(self) -> bool:
        """The IMU still drives the prediction (cheap: no snapshot)."""
        return self._aligned and not self._imu_timed_out()

    def set_assumed_force(self, f_flu) -> None:
        """The specific force (body FLU, m/s^2) the flight controller's actuator model says the
        motors deliver, to stand in for a lost accelerometer; None: assume zero acceleration."""
        self._assumed_f = f_flu

    def _assumed_accel_frd(self):
        """What the lost accelerometer would read: the actuator model's specific force, or else
        that of zero world acceleration at the present attitude; plus the bias the filter knows
        (which the prediction subtracts again)."""
        bx, by, bz = self._ba
        f = self._assumed_f
        if f is not None:
            return (f[0] + bx, -(f[1] + by), -(f[2] + bz))     # FLU -> FRD
        w, x, y, z = self._qo
        g = self.g                               # R^T (0, 0, g): the third row of R, times g
        return (2.0 * (x * z - w * y) * g + bx, -(2.0 * (y * z + w * x) * g + by),
                -((1.0 - 2.0 * (x * x + y * y)) * g + bz))

    def _set_accel_lost(self, lost: bool) -> None:
        self._accel_lost = lost
        if lost:
            P = self._P
            P[0:6, 6:15] = 0.0                   # tilt and biases no longer seen through velocity
            P[6:15, 0:6] = 0.0
            self._q_rate[3:6] = ACCEL_LOST_Q
        else:
            self._q_rate[3:6] = self._q_vel

    def validity(self) -> Validity:
        """The validity flags of `status` (the same values), without building the rest of it:
        the flight core's failsafe facts need only these, at the navigator rate."""
        imu_to = self._imu_timed_out()
        return Validity(self._aligned and not imu_to, self._vel_valid(), self._pos_valid(), self._hgt_valid(),
                        imu_to)

    @property
    def status(self) -> EkfStatus:
        P = self._P
        # sqrt(max(var, 0)) per state, as np.sqrt(np.maximum(np.diag(P), 0.0)) gives it (NaN
        # passes through, -0.0 gives 0.0), in scalar math: numpy's per-call cost dominates 16 numbers
        sqrt = math.sqrt
        d = [0.0 if v <= 0.0 else sqrt(v) for v in P.diagonal().tolist()]
        aligned = self._aligned
        imu_to = self._imu_timed_out()
        pos_v, vel_v, hgt_v = self._pos_valid(), self._vel_valid(), self._hgt_valid()
        att_v = aligned and not imu_to
        return EkfStatus(
            time_us=self._t_imu if self._t_imu is not None else -1,
            aligned=aligned, attitude_valid=att_v, velocity_valid=vel_v, position_valid=pos_v,
            height_valid=hgt_v, valid=att_v and pos_v and vel_v and hgt_v, reason=self._reason(),
            gps_checks_passed=self._gps_checks_passed, imu_timeout=imu_to,
            pos_sigma_enu_m=tuple(d[IP:IP + 3]), vel_sigma_enu_m_s=tuple(d[IV:IV + 3]),
            att_sigma_rad=tuple(d[IT:IT + 3]), gyro_bias_flu_rad_s=self._bg, accel_bias_flu_m_s2=self._ba,
            baro_offset_m=self._bb,
            gps_pos=self._track[Source.GPS_POS].snapshot(), gps_vel=self._track[Source.GPS_VEL].snapshot(),
            gps_hgt=self._track[Source.GPS_HGT].snapshot(), baro=self._track[Source.BARO].snapshot(),
            mag=self._track[Source.MAG].snapshot(), rejected_inputs=dict(self._rejected), resets=self._resets,
            accel_lost=self._accel_lost)

    # -- the filter's state at its horizon, for tests (ENU/FLU) -------------------------------
    def horizon_state(self):
        """(time_us, p, v, q, bg, ba, bb, P): the filter's own estimate at the delayed horizon and
        its covariance (a copy), the pair a consistency test needs."""
        self.catch_up()
        return self._t_h, self._p, self._v, self._q, self._bg, self._ba, self._bb, self._P.copy()

    # -- validity ------------------------------------------------------------------------------
    def _imu_timed_out(self) -> bool:
        return self._t_imu is None or (self._t_input is not None and self._t_input - self._t_imu > IMU_TIMEOUT_US)

    def _recent(self, src: Source) -> bool:
        last = self._track[src].last_fused_us
        return last >= 0 and self._t_h - last <= self.params.EKF2_NOAID_TOUT

    def _pos_valid(self) -> bool:
        return self._aligned and self._recent(Source.GPS_POS)

    def _vel_valid(self) -> bool:
        return self._aligned and (self._recent(Source.GPS_VEL) or self._recent(Source.GPS_POS))

    def _hgt_valid(self) -> bool:
        return self._aligned and (self._recent(Source.BARO) or self._recent(Source.GPS_HGT))

    def _reason(self) -> Reason:
        if self._t_imu is None or not self._aligned:
            return Reason.MISSING_DATA
        if self._imu_timed_out():
            return Reason.IMU_INVALID if self._imu_rejected_us >= self._t_imu else Reason.MISSING_DATA
        if self._gps_fail is not Reason.NONE:
            return self._gps_fail
        if not self._gps_checks_passed:
            return Reason.GPS_HEALTH
        if not self._pos_valid():
            return Reason.NOT_USING_GPS
        tr = self._track
        if tr[Source.GPS_POS].rejected:
            return Reason.POSITION
        if tr[Source.GPS_VEL].rejected:
            return Reason.VELOCITY
        if tr[Source.BARO].rejected or tr[Source.GPS_HGT].rejected:
            return Reason.HEIGHT
        if tr[Source.MAG].rejected:
            return Reason.YAW
        P, p = self._P, self.params
        for i in range(3):
            if abs(self._bg[i]) > BIAS_CHECK_FRACTION * p.EKF2_GYR_B_LIM + 3.0 * math.sqrt(max(P[IBG + i, IBG + i], 0.0)):
                return Reason.GYRO_BIAS
            if abs(self._ba[i]) > BIAS_CHECK_FRACTION * p.EKF2_ABL_LIM + 3.0 * math.sqrt(max(P[IBA + i, IBA + i], 0.0)):
                return Reason.ACCEL_BIAS
        return Reason.NONE

    def _gps_check(self, fix: GpsFix) -> Reason:
        p = self.params
        if fix.fix_type < 3:
            return Reason.GPS_FIX
        if fix.satellites < p.EKF2_REQ_NSATS:
            return Reason.GPS_SATS
        if not fix.eph_m <= p.EKF2_REQ_EPH:
            return Reason.GPS_EPH
        if not fix.epv_m <= p.EKF2_REQ_EPV:
            return Reason.GPS_EPV
        return Reason.NONE

    # -- inputs ---------------------------------------------------------------------------------
    def _mag_sample(self, t: int, m_frd) -> None:
        mx, my, mz = m_frd
        chk = mx + my + mz
        if chk - chk != 0.0 or abs(mx) > MAG_LIMIT_GAUSS or abs(my) > MAG_LIMIT_GAUSS or abs(mz) > MAG_LIMIT_GAUSS:
            self._rejected[Source.MAG] += 1
            return
        m = frd_to_flu(m_frd)
        if not self._aligned:
            am = self._align_m
            am[0] += m[0]
            am[1] += m[1]
            am[2] += m[2]
            self._align_mn += 1
            return
        out = self._mag_avg.add(t, m)
        if out is not None:
            self._mag_q.append((out[0] - self._mag_delay_us, out[1]))

    def _baro_sample(self, t: int, s: ImuSample) -> None:
        pr, alt, temp = s.abs_pressure_hpa, s.pressure_alt_m, s.temperature_degc
        chk = pr + alt + (temp if s.fields_updated & _TEMP_BIT else 0.0)
        if (chk - chk != 0.0 or not PRESSURE_RANGE_HPA[0] <= pr <= PRESSURE_RANGE_HPA[1]
                or not ALTITUDE_RANGE_M[0] <= alt <= ALTITUDE_RANGE_M[1]):
            self._rejected[Source.BARO] += 1
            return
        if not self._aligned or not self.params.EKF2_BARO_CTRL:
            return
        out = self._baro_avg.add(t, (alt - self.home.alt_m,))
        if out is not None:
            self._baro_q.append((out[0] - self._baro_delay_us, out[1][0]))

    # -- the IMU step ---------------------------------------------------------------------------
    def _imu(self, t: int, accel, gyro) -> None:
        t_prev = self._t_imu
        self._t_imu = t
        if t_prev is None:
            self._gyro_prev, self._accel_prev = gyro, accel
            if not self._aligned:
                self._align(t, accel, gyro)
            return
        dt = (t - t_prev) * 1e-6
        dt = DT_MIN_S if dt < DT_MIN_S else (DT_MAX_S if dt > DT_MAX_S else dt)
        g0, a0 = self._gyro_prev, self._accel_prev
        self._gyro_prev, self._accel_prev = gyro, accel
        if not self._aligned:
            self._align(t, accel, gyro)
            return
        fx, fy, fz = accel
        if (abs(gyro[0]) < REST_GYRO_RAD_S and abs(gyro[1]) < REST_GYRO_RAD_S and abs(gyro[2]) < REST_GYRO_RAD_S
                and abs(math.sqrt(fx * fx + fy * fy + fz * fz) - self.g) < REST_ACCEL_TOL * self.g):
            self._rest_s += dt
        else:
            self._rest_s = 0.0
        h = 0.5 * dt
        dth = ((g0[0] + gyro[0]) * h, (g0[1] + gyro[1]) * h, (g0[2] + gyro[2]) * h)
        dvr = ((a0[0] + accel[0]) * h, (a0[1] + accel[1]) * h, (a0[2] + accel[2]) * h)
        self._output_predict(dth, dvr, dt)
        self._imu_buf.append((t, dth, dvr, dt))
        self._landed_h = self._landed
        if self.defer:
            self._pending = True
            self._publish()                      # the present before this sample's correction
        else:
            self._horizon()

    def catch_up(self) -> None:
        """With `defer`: the horizon work of the last IMU sample (the delayed filter's
        prediction and fusions and the output correction), which `on_imu` left pending so that
        the flight controller can answer first. The filter's numbers are those of an undeferred
        run; `state` is then the corrected present. Until then the health readers (`valid`,
        `validity`, `status`, `rejecting`, `reset_count`) describe the filter as of the sample
        before: a flight core's navigator that reads them during the tick sees its health 2 ms
        late, as PX4's commander sees the last estimator_status ekf2 published. `on_imu`, `on_gps`,
        `set_params` and `horizon_state` catch up first themselves."""
        if self._pending:
            self._pending = False
            self._horizon()

    def _horizon(self) -> None:
        """Bring the filter up to the horizon of the last IMU sample, then publish the present."""
        horizon = self._t_imu - self._lag_us
        buf = self._imu_buf
        while buf and buf[0][0] <= horizon:
            ts, d_th, d_v, d_t = buf.popleft()
            self._predict(d_th, d_v, d_t)
            self._t_h = ts
            if self._acc_dt >= self._predict_s - 1e-9:
                self._predict_covariance()
            self._fuse_due(ts)
            self._correct_output(self._out_buf.popleft(), d_t)
        self._publish()

    def _publish(self) -> None:
        bgx, bgy, bgz = self._bg
        qo, gyro = self._qo, self._gyro_prev
        if qo is not self._euler_of:             # (catch_up publishes the same attitude again)
            self._euler_of, self._euler = qo, quat_to_euler(qo)
        # tuple.__new__ fills the named tuple without its generated Python __new__ (0.2 of its
        # 0.4 us, twice a sample), as quadcommon.fastmav fills its frames
        self._state = _new_tuple(VehicleState, (self._t_imu, self._po, self._vo, qo, self._euler,
                                                (gyro[0] - bgx, gyro[1] - bgy, gyro[2] - bgz)))

    def _predict(self, dth, dvr, dt) -> None:
        """Nominal state at the horizon over one IMU interval (scalar: runs every sample)."""
        bgx, bgy, bgz = self._bg
        bax, bay, baz = self._ba
        dx, dy, dz = dth[0] - bgx * dt, dth[1] - bgy * dt, dth[2] - bgz * dt
        ux, uy, uz = dvr[0] - bax * dt, dvr[1] - bay * dt, dvr[2] - baz * dt
        q, (vx, vy, vz), (px, py, pz) = self._q, self._v, self._p
        q, wx, wy, wz = _step(q, dx, dy, dz, ux, uy, uz)
        self._q = q
        nvx, nvy, nvz = vx + wx, vy + wy, vz + wz - self.g * dt
        h = 0.5 * dt
        self._p = (px + (vx + nvx) * h, py + (vy + nvy) * h, pz + (vz + nvz) * h)
        self._v = (nvx, nvy, nvz)
        a = self._acc_dv
        a[0] += wx
        a[1] += wy
        a[2] += wz
        self._acc_dt += dt

    def _output_predict(self, dth, dvr, dt) -> None:
        """The output predictor over one IMU interval, with the filter's biases and the attitude
        correction of the last horizon step."""
        bgx, bgy, bgz = self._bg
        bax, bay, baz = self._ba
        cx, cy, cz = self._att_corr
        dx, dy, dz = dth[0] - bgx * dt + cx, dth[1] - bgy * dt + cy, dth[2] - bgz * dt + cz
        ux, uy, uz = dvr[0] - bax * dt, dvr[1] - bay * dt, dvr[2] - baz * dt
        (vx, vy, vz), (px, py, pz) = self._vo, self._po
        q, wx, wy, wz = _step(self._qo, dx, dy, dz, ux, uy, uz)
        nvx, nvy, nvz = vx + wx, vy + wy, vz + wz - self.g * dt
        h = 0.5 * dt
        p = (px + (vx + nvx) * h, py + (vy + nvy) * h, pz + (vz + nvz) * h)
        self._qo, self._vo, self._po = q, (nvx, nvy, nvz), p
        ov, op = self._off_v, self._off_p
        self._out_buf.append((q, (nvx - ov[0], nvy - ov[1], nvz - ov[2]), (p[0] - op[0], p[1] - op[1], p[2] - op[2])))

    def _correct_output(self, out, dt) -> None:
        """Pull the output predictor towards the filter (module docstring). Written out per
        axis: it runs every IMU sample."""
        qh, vr, pr = out
        # attitude error in the body frame: q_h^-1 (x) q_filter
        w1, x1, y1, z1 = qh
        w2, x2, y2, z2 = self._q
        ew = w1 * w2 + x1 * x2 + y1 * y2 + z1 * z2
        if dt != self._gain_dt:
            self._set_gains(dt)
        k = self._k_att if ew >= 0.0 else -self._k_att
        self._att_corr = ((w1 * x2 - x1 * w2 - y1 * z2 + z1 * y2) * k,
                          (w1 * y2 + x1 * z2 - y1 * w2 - z1 * x2) * k,
                          (w1 * z2 - x1 * y2 + y1 * x2 - z1 * w2) * k)
        kv, kvi, kp, kpi = self._k_out
        (ovx, ovy, ovz), (opx, opy, opz) = self._off_v, self._off_p
        v, p = self._v, self._p
        evx, evy, evz = v[0] - vr[0] - ovx, v[1] - vr[1] - ovy, v[2] - vr[2] - ovz
        epx, epy, epz = p[0] - pr[0] - opx, p[1] - pr[1] - opy, p[2] - pr[2] - opz
        ivx, ivy, ivz = self._int_v
        ipx, ipy, ipz = self._int_p
        ivx, ivy, ivz = ivx + evx * dt, ivy + evy * dt, ivz + evz * dt
        ipx, ipy, ipz = ipx + epx * dt, ipy + epy * dt, ipz + epz * dt
        self._int_v = (ivx, ivy, ivz)
        self._int_p = (ipx, ipy, ipz)
        cvx, cvy, cvz = evx * kv + ivx * kvi, evy * kv + ivy * kvi, evz * kv + ivz * kvi
        cpx, cpy, cpz = epx * kp + ipx * kpi, epy * kp + ipy * kpi, epz * kp + ipz * kpi
        self._off_v = (ovx + cvx, ovy + cvy, ovz + cvz)
        self._off_p = (opx + cpx, opy + cpy, opz + cpz)
        vo, po = self._vo, self._po
        self._vo = (vo[0] + cvx, vo[1] + cvy, vo[2] + cvz)
        self._po = (po[0] + cpx, po[1] + cpy, po[2] + cpz)

    def _set_gains(self, dt: float) -> None:
        p = self.params
        self._gain_dt = dt
        self._k_att = dt / max(self._lag_us * 1e-6, dt)          # 2 x PX4's 0.5 dt / D (q error is half-angle)
        kv = dt / max(p.EKF2_TAU_VEL, dt)
        kp = dt / max(p.EKF2_TAU_POS, dt)
        # PX4's integral gain is 0.1 g^2 per 100 Hz update; this is the same per second of error
        self._k_out = (kv, 0.1 * kv * kv / dt, kp, 0.1 * kp * kp / dt)

    # -- alignment ------------------------------------------------------------------------------
    def _align(self, t: int, accel, gyro) -> None:
        fx, fy, fz = accel
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        moving = (abs(fn - self.g) > ALIGN_ACCEL_TOL * self.g
                  or max(abs(gyro[0]), abs(gyro[1]), abs(gyro[2])) > ALIGN_GYRO_MAX_RAD_S)
        if moving or self._align_t0 is None:
            self._align_t0 = t
            self._align_n = 0
            self._align_f = [0.0, 0.0, 0.0]
            self._align_m = [0.0, 0.0, 0.0]
            self._align_mn = 0
            if moving:
                return
        af = self._align_f
        af[0] += fx
        af[1] += fy
        af[2] += fz
        self._align_n += 1
        need_mag = self.params.EKF2_MAG_TYPE == 1
        if t - self._align_t0 < ALIGN_S * 1e6 or (need_mag and self._align_mn == 0):
            return
        n = self._align_n
        fx, fy, fz = af[0] / n, af[1] / n, af[2] / n
        roll = math.atan2(fy, fz)
        pitch = math.atan2(-fx, math.hypot(fy, fz))
        yaw = 0.0
        if need_mag:
            k = 1.0 / self._align_mn
            yaw = self._heading((self._align_m[0] * k, self._align_m[1] * k, self._align_m[2] * k), roll, pitch)
        pos = (0.0, 0.0, 0.0)
        fix = self._gps_fix
        if fix is not None and fix.fix_type >= 3:
            north, east, down = self.home.to_local(fix.lat_deg, fix.lon_deg, fix.alt_amsl_m)
            pos = (east, north, -down)
        p = self.params
        self._start(euler_to_quat(roll, pitch, yaw), pos, (0.0, 0.0, 0.0), t,
                    att_sigma=p.EKF2_ANGERR_INIT, pos_sigma=max(p.EKF2_GPS_P_NOISE, 0.01),
                    vel_sigma=max(p.EKF2_GPS_V_NOISE, 0.01), yaw_sigma=p.EKF2_HEAD_NOISE)

    def _start(self, q, pos, vel, t: int, att_sigma: float, pos_sigma: float, vel_sigma: float,
               yaw_sigma: float | None = None) -> None:
        """Initialise the nominal state, the covariance and the output predictor at time t."""
        p = self.params
        self._q = tuple(q)
        self._p = tuple(pos)
        self._v = tuple(vel)
        self._bg = self._ba = (0.0, 0.0, 0.0)
        var = [pos_sigma ** 2] * 2 + [max(p.EKF2_BARO_NOISE, 0.01) ** 2] + [vel_sigma ** 2] * 3
        var += [att_sigma ** 2] * 2 + [(yaw_sigma if yaw_sigma is not None else att_sigma) ** 2]
        var += [p.EKF2_GBIAS_INIT ** 2] * 3 + [p.EKF2_ABIAS_INIT ** 2] * 3 + [max(p.EKF2_BARO_NOISE, 0.01) ** 2]
        if pos_sigma < p.EKF2_BARO_NOISE:                      # a known state knows its height too
            var[2] = pos_sigma ** 2
        self._P = np.diag(var)
        self._dx = np.zeros(N_STATES)
        self._acc_dt = 0.0
        self._acc_dv = [0.0, 0.0, 0.0]
        self._qo, self._vo, self._po = self._q, self._v, self._p
        self._att_corr = (0.0, 0.0, 0.0)
        self._t_h = t
        self._fake_pos = (self._p[0], self._p[1])
        self._aligned = True
        self._state = VehicleState(t, self._p, self._v, self._q, quat_to_euler(self._q), (0.0, 0.0, 0.0))

    def _heading(self, m_flu, roll: float, pitch: float) -> float:
        """ENU yaw (rad) from a body-frame field and the tilt: the field levelled by the tilt
        points at magnetic north, whose ENU angle is pi/2 - declination."""
        mx, my, mz = m_flu
        cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        # Ry(pitch) Rx(roll) m: the field in the level frame that shares the vehicle's heading
        hy = cr * my - sr * mz
        hx = cp * mx + sp * (sr * my + cr * mz)
        return wrap_pi(self._mag_north_enu - math.atan2(hy, hx))

    # -- covariance -----------------------------------------------------------------------------
    def _predict_covariance(self) -> None:
        dt = self._acc_dt
        if dt <= 0.0:
            return
        ax, ay, az = self._acc_dv
        phi = _PHI_TEMPLATE.copy()               # dense 16x16 products beat block updates here
        phi[0, 3] = phi[1, 4] = phi[2, 5] = dt
        b = np.array(_rot(self._q))
        b *= -dt                                                                # -R T
        if not self._accel_lost:
            phi[3:6, 6:9] = ((0.0, az, -ay), (-az, 0.0, ax), (ay, -ax, 0.0))  # -[a_w T]x
            phi[3:6, 12:15] = b
        phi[6:9, 9:12] = b
        pn = phi @ self._P @ phi.T
        # the diagonal through a strided view of the flat array: the same additions as
        # indexing it with arange(16) twice, without the index arrays' gather and scatter
        pn.flat[::N_STATES + 1] += self._q_rate * dt
        pn += pn.T
        pn *= 0.5
        self._P = pn
        self._acc_dt = 0.0
        self._acc_dv = [0.0, 0.0, 0.0]

    # -- fusion ---------------------------------------------------------------------------------
    def _fuse_due(self, t_h: int) -> None:
        # The nominal state is exactly at the measurement's time; the covariance is at most one
        # EKF2_PREDICT_US step old (PX4 fuses at its 100 Hz update in the same way).
        gq, bq, mq = self._gps_q, self._baro_q, self._mag_q
        while gq and gq[0][0] <= t_h:
            self._fuse_gps(*gq.popleft())
        while bq and bq[0][0] <= t_h:
            self._fuse_baro(*bq.popleft())
        while mq and mq[0][0] <= t_h:
            self._fuse_mag(*mq.popleft())
        if t_h >= self._fake_next_us:
            self._fake_next_us = t_h + FAKE_POS_PERIOD_US
            if self._gps_aiding and not self._recent(Source.GPS_POS):
                self._gps_aiding = False                 # GPS lost: hold the position loosely
                self._fake_pos = (self._p[0], self._p[1])
            if not self._gps_aiding:
                self._fuse_fake_position()
                if self._landed_h and self._rest_s >= REST_S + self._lag_us * 1e-6:
                    self._fuse_zero_velocity()      # at rest since before the horizon

    def _scalar(self, i: int, innov: float, r: float) -> None:
        """Fuse one measurement of state i (H = e_i) into dx and P; innov is against the nominal."""
        P = self._P
        pht = P[:, i].copy()
        s = pht[i] + r
        k = pht / s
        dx = self._dx
        dx += k * (innov - dx[i])
        P -= _outer(k, pht)

    def _inject(self) -> None:
        """Move the error estimate into the nominal state (and reset it to zero)."""
        dx = self._dx.tolist()
        p, v = self._p, self._v
        self._p = (p[0] + dx[0], p[1] + dx[1], p[2] + dx[2])
        self._v = (v[0] + dx[3], v[1] + dx[4], v[2] + dx[5])
        self._q = _exp_left(self._q, dx[6], dx[7], dx[8])
        lg, la = self.params.EKF2_GYR_B_LIM, self.params.EKF2_ABL_LIM
        bg, ba = self._bg, self._ba
        self._bg = tuple(min(lg, max(-lg, bg[i] + dx[9 + i])) for i in range(3))
        self._ba = tuple(min(la, max(-la, ba[i] + dx[12 + i])) for i in range(3))
        self._bb += dx[15]
        self._dx[:] = 0.0

    def _fuse_gps(self, t_obs: int, z_p, z_v, eph: float, epv: float) -> None:
        p = self.params
        P = self._P
        ctrl = p.EKF2_GPS_CTRL
        if not self._gps_aiding:
            self._reset_to_gps(t_obs, z_p, z_v)
            return
        pos = self._p
        fused_any = False
        if ctrl & 1:
            r = max(eph, p.EKF2_GPS_P_NOISE) ** 2
            innov = (z_p[0] - pos[0], z_p[1] - pos[1])
            var = (P[0, 0] + r, P[1, 1] + r)
            g2 = p.EKF2_GPS_P_GATE ** 2
            ratio = (innov[0] ** 2 / (g2 * var[0]), innov[1] ** 2 / (g2 * var[1]))
            ok = max(ratio) <= 1.0
            if ok:
                self._scalar(0, innov[0], r)
                self._scalar(1, innov[1], r)
                fused_any = True
            self._track[Source.GPS_POS].record(t_obs, innov, var, ratio, ok)
            if not ok and t_obs - max(self._track[Source.GPS_POS].last_fused_us, 0) > p.EKF2_NOAID_TOUT:
                self._inject()
                self._reset_to_gps(t_obs, z_p, z_v)         # PX4: reset on fusion timeout
                return
        if ctrl & 2:
            r = max(epv, 1.5 * p.EKF2_GPS_P_NOISE) ** 2
            innov = z_p[2] - pos[2]
            var = P[2, 2] + r
            ratio = innov ** 2 / (p.EKF2_BARO_GATE ** 2 * var)
            ok = ratio <= 1.0
            if ok:
                self._scalar(2, innov, r)
                fused_any = True
            self._track[Source.GPS_HGT].record(t_obs, (innov,), (var,), (ratio,), ok)
        if ctrl & 4:
            r = p.EKF2_GPS_V_NOISE ** 2
            v = self._v
            innov = (z_v[0] - v[0], z_v[1] - v[1], z_v[2] - v[2])
            var = (P[3, 3] + r, P[4, 4] + r, P[5, 5] + r)
            g2 = p.EKF2_GPS_V_GATE ** 2
            ratio = tuple(innov[i] ** 2 / (g2 * var[i]) for i in range(3))
            ok = max(ratio) <= 1.0
            if ok:
                for i in range(3):
                    self._scalar(IV + i, innov[i], r)
                fused_any = True
            self._track[Source.GPS_VEL].record(t_obs, innov, var, ratio, ok)
        if fused_any:
            self._inject()

    def _reset_to_gps(self, t_obs: int, z_p, z_v) -> None:
        """Start (or restart) GPS aiding: position and velocity jump to the fix, with the fix's
        uncertainty and no correlation to the rest; the output predictor moves with them."""
        p = self.params
        ctrl = p.EKF2_GPS_CTRL
        dp = [z_p[0] - self._p[0], z_p[1] - self._p[1], 0.0]
        if ctrl & 2 and not self._gps_hgt_started:
            # GNSS is the height reference: the first fix sets the height, and the baro offset
            # moves with it so that the barometer still agrees
            dp[2] = z_p[2] - self._p[2]
            self._bb -= dp[2]
            self._gps_hgt_started = True
        # The velocity jumps too unless the filter already knows it better than the fix does
        # (zero-velocity fusion at rest): a noisy jump is otherwise explained away as tilt.
        reset_v = bool(ctrl & 4) and max(self._P[IV + i, IV + i] for i in range(3)) > p.EKF2_GPS_V_NOISE ** 2
        dv = [z_v[i] - self._v[i] for i in range(3)] if reset_v else [0.0, 0.0, 0.0]
        self._p = tuple(self._p[i] + dp[i] for i in range(3))
        self._v = tuple(self._v[i] + dv[i] for i in range(3))
        P = self._P
        idx = [0, 1] + ([2] if dp[2] else []) + ([3, 4, 5] if reset_v else [])
        var = {0: p.EKF2_GPS_P_NOISE ** 2, 1: p.EKF2_GPS_P_NOISE ** 2, 2: (1.5 * p.EKF2_GPS_P_NOISE) ** 2,
               3: p.EKF2_GPS_V_NOISE ** 2, 4: p.EKF2_GPS_V_NOISE ** 2, 5: p.EKF2_GPS_V_NOISE ** 2}
        for i in idx:
            P[i, :] = 0.0
            P[:, i] = 0.0
            P[i, i] = var[i]
        ov, op = self._off_v, self._off_p        # the output predictor and its buffer move too
        self._off_v = (ov[0] + dv[0], ov[1] + dv[1], ov[2] + dv[2])
        self._off_p = (op[0] + dp[0], op[1] + dp[1], op[2] + dp[2])
        self._vo = tuple(self._vo[i] + dv[i] for i in range(3))
        self._po = tuple(self._po[i] + dp[i] for i in range(3))
        self._gps_aiding = True
        self._resets += 1
        self.last_reset_m = math.hypot(dp[0], dp[1])
        self._track[Source.GPS_POS].record(t_obs, (0.0, 0.0), (var[0], var[1]), (0.0, 0.0), True)
        if reset_v:
            self._track[Source.GPS_VEL].record(t_obs, (0.0, 0.0, 0.0), (var[3],) * 3, (0.0,) * 3, True)

    def _fuse_baro(self, t_obs: int, z: float) -> None:
        if not self._bb_init:                   # the first sample sets the offset
            self._bb = z - self._p[2]
            self._bb_init = True
            self._track[Source.BARO].record(t_obs, (0.0,), (0.0,), (0.0,), True)
            return
        p = self.params
        P = self._P
        r = p.EKF2_BARO_NOISE ** 2
        innov = z - (self._p[2] + self._bb)
        pht = P[:, 2] + P[:, IBB]
        s = pht[2] + pht[IBB] + r
        ratio = innov * innov / (p.EKF2_BARO_GATE ** 2 * s)
        ok = ratio <= 1.0
        if ok and self._recent(Source.GPS_HGT):
            k = pht / s
            dx = self._dx
            dx += k * (innov - dx[2] - dx[IBB])
            P -= _outer(k, pht)
            self._inject()
        elif ok:
            # Without GPS height the baro is the height reference (PX4's EKF2_HGT_REF falls back
            # to it): its offset is only observable against another height, so it is held (a
            # "consider" state, Schmidt's update) instead of absorbing every height change.
            k = pht / s
            k[IBB] = 0.0
            dx = self._dx
            dx += k * (innov - dx[2] - dx[IBB])
            khp = _outer(k, pht)
            P += -khp - khp.T + s * _outer(k, k)
            self._inject()
        self._track[Source.BARO].record(t_obs, (innov,), (s,), (ratio,), ok)

    def _fuse_mag(self, t_obs: int, m_flu) -> None:
        """Magnetic heading. The measured field is rotated into the world with the whole estimated
        attitude, and the measurement is the angle of its horizontal part, which must point at
        magnetic north. Its Jacobian keeps the tilt terms: with the field's steep inclination a
        small tilt error moves the levelled field (by up to twice as much at Zurich), and a filter
        that left them out would be overconfident in its yaw (the NEES test shows it)."""
        p = self.params
        R = _rot(self._q)
        mx, my, mz = m_flu
        wx = R[0][0] * mx + R[0][1] * my + R[0][2] * mz
        wy = R[1][0] * mx + R[1][1] * my + R[1][2] * mz
        wz = R[2][0] * mx + R[2][1] * my + R[2][2] * mz
        h2 = wx * wx + wy * wy
        if h2 < 1e-6:
            return                               # no horizontal field to point with
        innov = wrap_pi(self._mag_north_enu - math.atan2(wy, wx))
        # the estimate's field is Exp(-dtheta) m_w: d angle / d dtheta = -(m_w x dtheta)_angle
        h = np.array((-wx * wz / h2, -wy * wz / h2, 1.0))
        P = self._P
        pht = P[:, IT:IT + 3] @ h
        s = float(h @ pht[IT:IT + 3]) + p.EKF2_HEAD_NOISE ** 2
        ratio = innov * innov / (p.EKF2_MAG_GATE ** 2 * s)
        ok = ratio <= 1.0
        if ok:
            k = pht / s
            dx = self._dx
            dx += k * (innov - float(h @ dx[IT:IT + 3]))
            P -= _outer(k, pht)
            self._inject()
        self._track[Source.MAG].record(t_obs, (innov,), (s,), (ratio,), ok)

    def _fuse_zero_velocity(self) -> None:
        """At rest without GPS (on the ground before take-off): the velocity is zero, which keeps
        the tilt and the gyro bias observable (PX4's zero-velocity update)."""
        r = ZERO_VEL_NOISE_M_S ** 2
        v = self._v
        for i in range(3):
            self._scalar(IV + i, -v[i], r)
        self._inject()

    def _fuse_fake_position(self) -> None:
        """Without GPS hold the horizontal position loosely (PX4's fake position fusion)."""
        r = self.params.EKF2_NOAID_NOISE ** 2
        fx, fy = self._fake_pos
        self._scalar(0, fx - self._p[0], r)
        self._scalar(1, fy - self._p[1], r)
        self._inject()


_PHI_TEMPLATE = np.eye(N_STATES)
# np.outer(a, b) is multiply(a[:, None], b[None, :]) behind a Python wrapper (ravel, asarray)
# that costs 1 us of its 2.7 us per 16-vector pair; the ufunc's outer gives the same products
_outer = np.multiply.outer
_new_tuple = tuple.__new__


def _step(q, dx, dy, dz, ux, uy, uz):
    """One strapdown step: q (x) Exp(d) (normalised) and the body delta velocity u rotated into
    the world at mid-interval, R(q') (u - d x u / 2). Returns (q', world dv x, y, z)."""
    a2 = dx * dx + dy * dy + dz * dz
    cw = 1.0 - 0.125 * a2                       # cos(a/2), sin(a/2)/a to second order (a < 0.1)
    s = 0.5 - a2 * (1.0 / 48.0)
    ex, ey, ez = dx * s, dy * s, dz * s
    w, x, y, z = q
    nw = w * cw - x * ex - y * ey - z * ez
    nx = w * ex + x * cw + y * ez - z * ey
    ny = w * ey - x * ez + y * cw + z * ex
    nz = w * ez + x * ey - y * ex + z * cw
    n = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    w, x, y, z = nw * n, nx * n, ny * n, nz * n
    # half-interval back-rotation of the delta velocity
    vx = ux - 0.5 * (dy * uz - dz * uy)
    vy = uy - 0.5 * (dz * ux - dx * uz)
    vz = uz - 0.5 * (dx * uy - dy * ux)
    # rotate into the world: t = 2 q_vec x v; v' = v + w t + q_vec x t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return ((w, x, y, z), vx + w * tx + y * tz - z * ty, vy + w * ty + z * tx - x * tz,
            vz + w * tz + x * ty - y * tx)
