"""The flight core: estimator -> commander/navigator -> cascade -> motor commands, per tick of
simulated time. Pure: no sockets, no clock. The process shell (app.py) feeds it typed values
decoded at the MAVLink edge, with the facts it measured in wall time, and sends what it returns.

The core owns the vehicle's parts and wires them through constructors: the mission store and
the offboard setpoint store are the commander's MISSION and OFFBOARD providers; everything the
parts report comes back as typed events (`take_events`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from quadcommon import failures as fl
from quadcommon.airframe import Airframe
from quadcommon.geodesy import Home
from flightstack.battery import Battery
from flightstack.commander import Commander, Readiness, WallFacts
from flightstack.control.cascade import Cascade, Measurement, Reference
from flightstack.control.gains import CascadeGains
from flightstack.estimation import EkfParams
from flightstack.estimator import TruthEstimator
from flightstack.events import ACCEPTED, Event, LandedState, PlantRequest, Reply, Result, Severity
from flightstack.failsafe import Facts
from flightstack.inputs import GpsFix, ImuSample, TruthSample, VehicleState, finite
from flightstack.mission.store import MissionStore
from flightstack.modes import Mode
from flightstack.motorcheck import MotorCheck
from flightstack.sensorcheck import ACCEL_MOVED_M_S2, GYRO_MOVED_RAD_S, MOVING_M_S, StuckCheck
from flightstack.estimation.status import Source
from flightstack.vibration import VibrationMonitor
from flightstack.offboard import OffboardStore
from flightstack.params import EKF_NAMES, ParamRegistry, cascade_gains, cascade_kind
from flightstack.scheduler import Scheduler

NAV_HZ = 50.0                    # commander and navigator
BATTERY_HZ = 50.0
REPORT_EVERY = 500               # repeat a recurring problem's message every this many times
AIRBORNE_CHECK_M = 0.5          # the motor check runs this high above the ground, and higher
LANDING_NO_CHECK_M = 2.0        # and not in a landing's last metres
SENSOR_LOST_US = 500_000         # a sensor whose HIL_SENSOR fields stay stale this long is lost
GPS_LOST_US = 500_000            # no GPS fix this long (5 missed at 10 Hz): GPS lost
# HIL_SENSOR_UPDATED_FLAGS of each sensor (MAVLink common)
SENSOR_FIELDS = {"accelerometer": 0x007, "gyroscope": 0x038, "magnetometer": 0x1C0, "barometer": 0x200 | 0x800}
_SENSOR_FIELDS = tuple(SENSOR_FIELDS.items())
_MAG_BITS, _BARO_BITS = SENSOR_FIELDS["magnetometer"], SENSOR_FIELDS["barometer"]
# Without a gyroscope there is no attitude: the motors share one thrust, a little under hover,
# until the vehicle must be down (PX4's and Betaflight's blind "descend")
BLIND_THRUST_FRACTION = 0.9
FORCE_MODEL_MIN_AGL_M = 1.0      # the actuator model stands in for a lost accelerometer above this
BLIND_MARGIN_S = 3.0


@dataclass
class Output:
    """What one tick produced: normalised motor commands and the armed flag."""
    controls: list[float]
    armed: bool


class FlightCore:
    def __init__(self, airframe: Airframe, base_gains: CascadeGains, params: ParamRegistry,
                 rate_hz: float, home: Home, estimator: TruthEstimator | None = None):
        self.airframe = airframe
        self.base_gains = base_gains
        self.params = params
        self.rate_hz = rate_hz
        self.period_us = int(round(1e6 / rate_hz))
        self.geo_home = home              # geodetic origin of the local frame (what GPS refers to)
        self.sched = Scheduler(rate_hz, {"navigator": NAV_HZ, "battery": BATTERY_HZ})
        self._battery_dt = 1.0 / BATTERY_HZ
        self.estimator = estimator or TruthEstimator()
        self.mission = MissionStore(params, home)
        self.offboard = OffboardStore(params, hover_fraction=airframe.hover_thrust_n / airframe.thrust_max_n)
        self.commander = Commander(params, {Mode.MISSION: self.mission, Mode.OFFBOARD: self.offboard})
        self.battery = Battery(params.get("BAT_CAPACITY"), int(params.get("BAT_N_CELLS")))
        self.motor_check = MotorCheck(airframe)
        self.stuck = StuckCheck()
        self._stuck_reported: set[str] = set()
        self._resets_seen = 0
        self._dv_since_fix = [0.0, 0.0, 0.0]     # commanded velocity change since the GPS last changed
        self._dw_since_gyro = [0.0, 0.0, 0.0]    # commanded rate change since the gyroscope last changed
        self._f_at_accel_change = 0.0            # the model's specific force when the accelerometer last changed
        self._blind_until: float | None = None
        self._height_agl_m = 0.0
        self.vibration = VibrationMonitor(1.0 / rate_hz)
        self._vib_us = -1                        # the IMU sample the vibration levels last took
        self._battery_due = False
        self._gains = cascade_gains(params, base_gains)
        self._build(cascade_kind(params))
        self._ekf_params = ekf_params(params)
        self.estimator.set_params(self._ekf_params)
        self._params_version = params.version
        self._disarmed_version = params.version   # the registry version the EKF and cascade kind were built from
        self._flight_seen = 0
        self._arms_seen = 0
        self.gps: GpsFix | None = None
        self.imu: ImuSample | None = None
        self._sensor_seen_us = {name: 0 for name in SENSOR_FIELDS}
        self.time_us = 0
        self.ticks = 0
        self.output = Output([0.0] * 4, False)
        self.reference: Reference | None = None
        self.events: list = []
        self.nonfinite_count = 0
        self.rejected_inputs = 0
        self.irregular_ticks = 0

    # -- inputs --------------------------------------------------------------------------
    def on_truth(self, s: TruthSample) -> None:
        self.estimator.on_truth(s)

    def on_imu(self, s: ImuSample) -> None:
        """The HIL_SENSOR of the coming tick: IMU, magnetometer, barometer. A sensor found stuck
        (flightstack.sensorcheck) has its fields cleared here: the estimator and the failsafes
        see it as gone."""
        s = self._drop_stuck(s)
        if s.fields_updated & 0x007 != 0x007:
            # No accelerometer: the actuator model stands in (the estimator's docstring), in
            # free air only; near the ground its reaction makes the model wrong, and zero
            # acceleration (a slow descent, then rest) is the better guess.
            st, cmd = self.estimator.state, self.commander
            free = cmd.flying and st is not None and st.pos_enu_m[2] - cmd.ground_z > FORCE_MODEL_MIN_AGL_M
            self.estimator.set_assumed_force((0.0, 0.0, self.cascade.thrust_accel) if free else None)
        self.imu = s
        fu, seen, t_us = s.fields_updated, self._sensor_seen_us, s.time_us
        for name, bits in _SENSOR_FIELDS:
            if fu & bits == bits:
                seen[name] = t_us
        self.estimator.on_imu(s)

    def on_gps(self, fix: GpsFix) -> None:
        if not all(math.isfinite(v) for v in (fix.lat_deg, fix.lon_deg, fix.alt_amsl_m)):
            self.rejected_inputs += 1
            return
        reading = (fix.fix_type, fix.lat_deg, fix.lon_deg, fix.alt_amsl_m, fix.vel_ned_m_s, fix.eph_m, fix.epv_m,
                   fix.satellites)
        # moving: the fix reports a speed, or the motors have changed the velocity since the
        # last fix that differed (the actuator model's acceleration, integrated)
        vn, ve, vd = fix.vel_ned_m_s
        dv = self._dv_since_fix
        moving = (vn * vn + ve * ve + vd * vd >= MOVING_M_S * MOVING_M_S
                  or dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2] >= MOVING_M_S * MOVING_M_S)
        if reading != self.stuck.last("gps"):
            self._dv_since_fix = [0.0, 0.0, 0.0]
        if self._stuck("gps", self.stuck.aiding("gps", reading, self.estimator.rejecting(Source.GPS_POS), moving)):
            return                               # not a fix: GPS lost (position failsafe)
        self.gps = fix
        self.estimator.on_gps(fix)

    def _drop_stuck(self, s: ImuSample) -> ImuSample:
        fu = s.fields_updated
        drop = 0
        chk, flying = self.stuck, self._airborne()
        # what the actuator model says about the IMU (in the air only: on the ground its
        # reaction holds the vehicle): its specific force, and the rate change it has
        # commanded since the gyroscope last changed (integrated in tick)
        f_model = self.cascade.thrust_accel if flying else 0.0
        if fu & 0x007 == 0x007:
            if s.accel_frd_m_s2 != chk.last("accelerometer"):
                self._f_at_accel_change = f_model
            moved = flying and abs(f_model - self._f_at_accel_change) >= ACCEL_MOVED_M_S2
            if self._stuck("accelerometer", chk.imu("accelerometer", s.accel_frd_m_s2, moved)):
                drop |= 0x007
        if fu & 0x038 == 0x038:
            dw = self._dw_since_gyro
            if s.gyro_frd_rad_s != chk.last("gyroscope"):
                dw[0] = dw[1] = dw[2] = 0.0
            moved = flying and dw[0] * dw[0] + dw[1] * dw[1] + dw[2] * dw[2] >= GYRO_MOVED_RAD_S * GYRO_MOVED_RAD_S
            if self._stuck("gyroscope", chk.imu("gyroscope", s.gyro_frd_rad_s, moved)):
                drop |= 0x038
        if fu & _MAG_BITS == _MAG_BITS and self._stuck("magnetometer", chk.aiding(
                "magnetometer", s.mag_frd_gauss, self.estimator.rejecting(Source.MAG))):
            drop |= _MAG_BITS
        if fu & _BARO_BITS == _BARO_BITS and self._stuck("barometer", chk.aiding(
                "barometer", (s.abs_pressure_hpa, s.pressure_alt_m), self.estimator.rejecting(Source.BARO))):
            drop |= _BARO_BITS
        return s._replace(fields_updated=fu & ~drop) if drop else s

    def _stuck(self, name: str, stale: bool) -> bool:
        """Report a sensor's stuck/unstuck transitions; pass `stale` through."""
        if stale == (name in self._stuck_reported):
            return stale                         # no transition (nearly every sample)
        if stale:
            self._stuck_reported.add(name)
            self.events.append(Event(Severity.CRITICAL, f"{name.capitalize() if name != 'gps' else 'GPS'} stuck "
                                     "(the same reading over and over): ignoring it"))
        else:
            self._stuck_reported.discard(name)
        return stale

    def sensors_lost(self) -> tuple[str, ...]:
        """The sensors whose data has not been updated for SENSOR_LOST_US (none before the first)."""
        if self.imu is None:
            return ()
        t = self.imu.time_us
        return tuple(n for n, seen in self._sensor_seen_us.items() if t - seen > SENSOR_LOST_US)

    def gps_ok(self) -> bool:
        """A 3D fix within GPS_LOST_US (a stuck GPS's fixes do not count: on_gps)."""
        g = self.gps
        return g is not None and g.fix_type >= 3 and self.time_us - g.time_us <= GPS_LOST_US

    @property
    def state(self) -> VehicleState | None:
        return self.estimator.state

    @property
    def t(self) -> float:
        return self.time_us * 1e-6

    def readiness(self) -> Readiness:
        est = self.estimator
        return Readiness(estimate=est.valid,
                         gps_fix=self.gps is not None and self.gps.fix_type >= 3,
                         battery_ok=self.battery.remaining > self.params.get("BAT_CRIT_THR"),
                         estimate_reason=est.reason)

    # -- requests that span several parts ------------------------------------------------
    def mission_start(self, first) -> Reply:
        """MAV_CMD_MISSION_START: from item `first`, switch to MISSION and arm (as PX4)."""
        r = self.mission.prepare_start(first)
        if not r.ok:
            return r
        cmd = self.commander
        r = cmd.set_mode(self.t, self.state, Mode.MISSION)
        if not r.ok:
            return r
        return cmd.arm(self.t, self.state, self.readiness())

    def mission_set_current(self, seq) -> Reply:
        r, events = self.mission.set_current(seq)
        self.events.extend(events)
        cmd = self.commander
        if r.ok and cmd.mode == Mode.MISSION and cmd.armed and self.state is not None:
            cmd.set_mode(self.t, self.state, Mode.MISSION)
        return r

    def inject_failure(self, unit: int, kind: int, instance: int) -> Reply:
        """MAV_CMD_INJECT_FAILURE, if SYS_FAILURE_EN allows it. A sensor or motor failure is the
        plant's to apply (a PlantRequest event for the process edge to forward over the sim
        link); the battery is simulated here."""
        if self.params.get("SYS_FAILURE_EN") < 0.5:
            return Reply(Result.DENIED, "Failure injection is disabled (set SYS_FAILURE_EN to 1)")
        why = fl.check(unit, kind, instance)
        if why:
            return Reply(Result.UNSUPPORTED, f"Failure injection: {why}")
        f = fl.Failure(fl.Unit(unit), fl.Kind(kind), instance)
        if f.unit is fl.Unit.BATTERY:
            self.battery.failed = f.kind is fl.Kind.OFF
        else:
            self.events.append(PlantRequest(f))
        self.events.append(Event(Severity.WARNING, f"Failure injected: {f.unit.name.lower()}"
                                 f"{f' {instance}' if f.unit is fl.Unit.MOTOR else ''} {f.kind.name.lower()}"))
        return ACCEPTED

    def mission_commit(self, items) -> None:
        """A new mission (an upload, a clear, a mission file)."""
        self.events.extend(self.mission.commit(items))

    # -- the tick ------------------------------------------------------------------------
    def _apply_params(self) -> None:
        """Gain changes take effect on the next tick, bumplessly. A cascade change waits for the
        next arming: it is applied while disarmed. Battery settings apply at once."""
        p = self.params
        if p.version != self._params_version:
            self._params_version = p.version
            self._gains = cascade_gains(p, self.base_gains)
            self.cascade.set_gains(self._gains)
            self.battery.configure(p.get("BAT_CAPACITY"), int(p.get("BAT_N_CELLS")))
        cmd = self.commander
        just_armed, self._arms_seen = cmd.arms != self._arms_seen, cmd.arms
        # EkfParams and the cascade kind are functions of the registry only: rebuild them only
        # when it has changed since they were last built (it bumps `version` on every change)
        if (not cmd.armed or just_armed) and p.version != self._disarmed_version:
            self._disarmed_version = p.version
            ekf = ekf_params(p)
            if ekf != self._ekf_params:
                self._ekf_params = ekf
                self.estimator.set_params(ekf)
            kind = cascade_kind(p)
            if Cascade.structure(kind, self._gains) != self._structure:
                self._build(kind)

    def _build(self, kind) -> None:
        self.kind = kind
        self.cascade = Cascade(self.airframe, self._gains, kind, self.rate_hz)
        self._structure = Cascade.structure(kind, self._gains)

    def _check_period(self, time_us: int) -> None:
        """Lockstep gives one tick per control period. A tick after a gap (a lost step) or out
        of order still runs with the fixed period the controllers are tuned for: it is counted
        and reported, never silently absorbed."""
        if self.ticks and time_us - self.time_us != self.period_us:
            self.irregular_ticks += 1
            if self.irregular_ticks == 1 or self.irregular_ticks % REPORT_EVERY == 0:
                self.events.append(Event(Severity.WARNING, f"Control tick at t={time_us / 1e6:.3f} s is "
                                         f"{(time_us - self.time_us) / 1e3:g} ms after the last, not "
                                         f"{self.period_us / 1e3:g} ms ({self.irregular_ticks}x)"))

    def tick(self, time_us: int, wall: WallFacts | None = None) -> Output:
        """One control tick at simulated time `time_us`; `wall` holds the facts measured at
        the process edge in wall time."""
        if self.ticks and time_us - self.time_us != self.period_us:
            self._check_period(time_us)
        self.time_us = time_us
        t = time_us * 1e-6
        est = self.estimator
        state = est.state
        self._apply_params()
        cmd = self.commander
        if self.sched.due("navigator"):
            wall = wall or WallFacts(offboard_fresh=self.offboard.fresh)
            facts = self._facts(wall)
            cmd.update(t, state, facts, wall.wall_since_arm_s, self.reference)
            est.set_landed(not cmd.flying)
            self._report_resets()
            self.events.extend(self.mission.progress(cmd.mode == Mode.MISSION and cmd.armed))
        controls = [0.0, 0.0, 0.0, 0.0]
        self.reference = None
        if cmd.armed and state is not None:
            if cmd.flying and not est.imu_ok:
                controls = self._blind(t)
            elif cmd.flying:
                meas = Measurement(state.pos_enu_m, state.vel_enu_m_s, state.att_rad, state.rates_flu_rad_s)
                if cmd.flight_started != self._flight_seen:
                    self._flight_seen = cmd.flight_started
                    self.motor_check.reset()
                    idle = self.params.get("MOT_IDLE") * self.airframe.thrust_max_n
                    self.cascade.reset(meas, thrust_n=idle)
                if self._blind_until is not None:        # the IMU is back: fly again from here
                    self._blind_until = None
                    self.cascade.reset(meas)
                self._height_agl_m = state.pos_enu_m[2] - cmd.ground_z
                ref = cmd.reference(t)
                self.reference = ref
                out = self.cascade.update(meas, ref)
                controls = out if math.isfinite(out[0] + out[1] + out[2] + out[3]) else self._nonfinite(meas)
                c, dt = self.cascade, 1.0 / self.rate_hz
                for acc, integral in (((c.u_pos, self._dv_since_fix), (c.u_att, self._dw_since_gyro))
                                      if self._airborne() else ()):
                    integral[0] += acc[0] * dt
                    integral[1] += acc[1] * dt
                    integral[2] += acc[2] * dt
            else:
                idle = self.params.get("MOT_IDLE")
                controls = [idle, idle, idle, idle]
        if self.sched.due("battery"):
            self._battery_due = True             # after_answer integrates it
        self.output = Output(controls, cmd.armed)
        self.sched.advance()
        self.ticks += 1
        if cmd.events:
            self.events.extend(cmd.events)
            cmd.events.clear()
        return self.output

    def after_answer(self) -> None:
        """What the tick's answer does not wait for, done after it is sent (the process edge
        calls it after every tick, before any other input): the estimator's deferred work (the
        EKF's delayed horizon, `Ekf.catch_up`), the vibration levels of the tick's accelerometer
        sample, the battery at its rate. Nothing reads the last two in between, so their
        numbers are those of doing them inside the tick."""
        self.estimator.catch_up()
        s = self.imu
        if s is not None and s.fields_updated & 0x007 == 0x007 and s.time_us != self._vib_us:
            self._vib_us = s.time_us
            a = s.accel_frd_m_s2
            if finite(a):
                self.vibration.update(a)
        if self._battery_due:
            self._battery_due = False
            # slow-varying: integrated at the battery task's rate, over its period
            tmax = self.airframe.thrust_max_n
            out = self.output
            self.battery.update([c * tmax for c in out.controls], self._battery_dt, out.armed)

    def _report_resets(self) -> None:
        """A reset after the first (which starts GPS aiding) means GPS disagreed with the
        estimate for EKF2_NOAID_TOUT and won: say how far the estimate jumped. (PX4 does the
        same reset; a GPS that jumped and stays wrong moves the whole flight with it.)"""
        est = self.estimator
        n = est.reset_count
        if n != self._resets_seen:
            if 0 < self._resets_seen < n:
                self.events.append(Event(Severity.CRITICAL, f"Position estimate reset to GPS after "
                                         f"{self.params.get('EKF2_NOAID_TOUT') / 1e6:g} s of rejection: "
                                         f"jumped {est.last_reset_m:.1f} m"))
            self._resets_seen = n

    def _airborne(self) -> bool:
        """Flying and clear of the ground (by the estimate)."""
        cmd, st = self.commander, self.estimator.state
        return cmd.flying and st is not None and st.pos_enu_m[2] - cmd.ground_z >= AIRBORNE_CHECK_M

    def _blind(self, t: float) -> list[float]:
        """No IMU in flight (no gyroscope: no attitude, nothing to control on): equal motor
        thrusts a little under hover, for as long as a fall from the last known height takes,
        then disarm."""
        af = self.airframe
        if self._blind_until is None:
            a = (1.0 - BLIND_THRUST_FRACTION) * af.gravity_m_s2
            h = max(self._height_agl_m, 0.0) + 0.5
            self._blind_until = t + math.sqrt(2.0 * h / a) + BLIND_MARGIN_S
            self.events.append(Event(Severity.EMERGENCY, "No IMU: descending blind on equal motor thrusts"))
        if t >= self._blind_until:
            self._blind_until = None
            self.commander.disarm(t, force=True, why="Disarmed: blind descent over")
            return [0.0, 0.0, 0.0, 0.0]
        u = BLIND_THRUST_FRACTION * af.hover_thrust_n / af.thrust_max_n
        return [u, u, u, u]

    def _facts(self, wall: WallFacts) -> Facts:
        est = self.estimator
        st = est.validity()                              # status's flags, without the rest of it
        if st is None:                                   # truth: always valid
            pos_ok = est_ok = est.valid
        else:
            # GPS lost counts at once: the estimate stays "valid" for EKF2_NOAID_TOUT of dead
            # reckoning, and a mission would fly on through it
            pos_ok = st.position_valid and st.velocity_valid and self.gps_ok()
            est_ok = st.attitude_valid and st.height_valid and not st.imu_timeout
        return Facts(gcs_lost=wall.gcs_lost, offboard_fresh=wall.offboard_fresh,
                     battery_remaining=self.battery.remaining,
                     mission_replaced=self.mission.take_replaced(),
                     position_ok=pos_ok, estimate_ok=est_ok, sensors_lost=self.sensors_lost(),
                     thrust_ratio=self._thrust_ratio(),
                     motor_failed=self._motor_failed(est_ok and pos_ok and not self.stuck.stale))

    def _thrust_ratio(self) -> float:
        """The vertical thrust the position loop demands over the weight (not the mixer's: it
        raises the collective to keep every motor turning while the attitude loops act)."""
        return self.cascade.attref.lift_ratio

    def _motor_failed(self, trusted: bool) -> int | None:
        """The motor check, only in the air and on an estimate it can trust: on or near the
        ground (and in a landing's last LANDING_NO_CHECK_M, where the estimated height may be
        off by the barometer's drift) the ground's reaction looks like a missing motor, and with
        a sensor gone the attitude observers see the estimator's errors as disturbances."""
        cmd = self.commander
        touching = cmd.landed == LandedState.LANDING and self._height_agl_m < LANDING_NO_CHECK_M
        if not trusted or not self._airborne() or touching:
            self.motor_check.pause()
            return self.motor_check.failed
        c = self.cascade
        roll, pitch = c.att_channels[0].snapshot(), c.att_channels[1].snapshot()
        return self.motor_check.update(self.t, roll.disturbance, pitch.disturbance, c.thrust_cmd_n)

    def _nonfinite(self, meas: Measurement) -> list[float]:
        """A non-finite controller output never reaches the motors: restart the cascade at the
        measured state and hold hover thrust for this tick."""
        self.nonfinite_count += 1
        if self.nonfinite_count == 1 or self.nonfinite_count % REPORT_EVERY == 0:
            self.events.append(Event(Severity.CRITICAL,
                                     f"Controller output not finite ({self.nonfinite_count}x): controller reset"))
        self.cascade.reset(meas)
        u = self.airframe.hover_thrust_n / self.airframe.thrust_max_n
        return [u, u, u, u]

    def take_events(self) -> list:
        """Everything reported since the last call, in order: Event (operator messages),
        ItemReached and MissionProgress."""
        ev, self.events = self.events, []
        return ev


def ekf_params(reg: ParamRegistry) -> EkfParams:
    """The EKF2_* parameters in force, typed."""
    values = reg.values(EKF_NAMES)
    return EkfParams(**{k: (int(v) if isinstance(getattr(EkfParams, k), int) else v) for k, v in values.items()})
