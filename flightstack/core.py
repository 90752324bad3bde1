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
from flightstack.events import ACCEPTED, Event, PlantRequest, Reply, Result, Severity
from flightstack.failsafe import Facts
from flightstack.inputs import GpsFix, ImuSample, TruthSample, VehicleState
from flightstack.mission.store import MissionStore
from flightstack.modes import Mode
from flightstack.motorcheck import MotorCheck
from flightstack.offboard import OffboardStore
from flightstack.params import EKF_NAMES, ParamRegistry, cascade_gains, cascade_kind
from flightstack.scheduler import Scheduler

NAV_HZ = 50.0                    # commander and navigator
BATTERY_HZ = 50.0
REPORT_EVERY = 500               # repeat a recurring problem's message every this many times
AIRBORNE_CHECK_M = 0.5          # the motor check runs this high above the ground, and higher
SENSOR_LOST_US = 500_000         # a sensor whose HIL_SENSOR fields stay stale this long is lost
# HIL_SENSOR_UPDATED_FLAGS of each sensor (MAVLink common)
SENSOR_FIELDS = {"accelerometer": 0x007, "gyroscope": 0x038, "magnetometer": 0x1C0, "barometer": 0x200 | 0x800}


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
        self._gains = cascade_gains(params, base_gains)
        self._build(cascade_kind(params))
        self._ekf_params = ekf_params(params)
        self.estimator.set_params(self._ekf_params)
        self._params_version = params.version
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
        """The HIL_SENSOR of the coming tick: IMU, magnetometer, barometer."""
        self.imu = s
        for name, bits in SENSOR_FIELDS.items():
            if s.fields_updated & bits == bits:
                self._sensor_seen_us[name] = s.time_us
        self.estimator.on_imu(s)

    def on_gps(self, fix: GpsFix) -> None:
        if not all(math.isfinite(v) for v in (fix.lat_deg, fix.lon_deg, fix.alt_amsl_m)):
            self.rejected_inputs += 1
            return
        self.gps = fix
        self.estimator.on_gps(fix)

    def sensors_lost(self) -> tuple[str, ...]:
        """The sensors whose data has not been updated for SENSOR_LOST_US (none before the first)."""
        if self.imu is None:
            return ()
        t = self.imu.time_us
        return tuple(n for n, seen in self._sensor_seen_us.items() if t - seen > SENSOR_LOST_US)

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
        if not cmd.armed or just_armed:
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
        self._check_period(time_us)
        self.time_us = time_us
        t = time_us * 1e-6
        state = self.estimator.state
        self._apply_params()
        cmd = self.commander
        if self.sched.due("navigator"):
            wall = wall or WallFacts(offboard_fresh=self.offboard.fresh)
            facts = self._facts(wall)
            cmd.update(t, state, facts, wall.wall_since_arm_s, self.reference)
            self.events.extend(self.mission.progress(cmd.mode == Mode.MISSION and cmd.armed))
        controls = [0.0, 0.0, 0.0, 0.0]
        self.reference = None
        if cmd.armed and state is not None:
            if cmd.flying:
                meas = Measurement(state.pos_enu_m, state.vel_enu_m_s, state.att_rad, state.rates_flu_rad_s)
                if cmd.flight_started != self._flight_seen:
                    self._flight_seen = cmd.flight_started
                    self.motor_check.reset()
                    idle = self.params.get("MOT_IDLE") * self.airframe.thrust_max_n
                    self.cascade.reset(meas, thrust_n=idle)
                ref = cmd.reference(t)
                self.reference = ref
                out = self.cascade.update(meas, ref)
                controls = out if math.isfinite(out[0] + out[1] + out[2] + out[3]) else self._nonfinite(meas)
            else:
                idle = self.params.get("MOT_IDLE")
                controls = [idle, idle, idle, idle]
        if self.sched.due("battery"):
            # slow-varying: integrated at the battery task's rate, over its period
            tmax = self.airframe.thrust_max_n
            self.battery.update([c * tmax for c in controls], self._battery_dt, cmd.armed)
        self.output = Output(controls, cmd.armed)
        self.sched.advance()
        self.ticks += 1
        if cmd.events:
            self.events.extend(cmd.events)
            cmd.events.clear()
        return self.output

    def _facts(self, wall: WallFacts) -> Facts:
        est = self.estimator
        st = est.status
        if st is None:                                   # truth: always valid
            pos_ok = est_ok = est.valid
        else:
            pos_ok = st.position_valid and st.velocity_valid
            est_ok = st.attitude_valid and st.height_valid and not st.imu_timeout
        return Facts(gcs_lost=wall.gcs_lost, offboard_fresh=wall.offboard_fresh,
                     battery_remaining=self.battery.remaining,
                     mission_replaced=self.mission.take_replaced(),
                     position_ok=pos_ok, estimate_ok=est_ok, sensors_lost=self.sensors_lost(),
                     motor_failed=self._motor_failed())

    def _motor_failed(self) -> int | None:
        cmd, st = self.commander, self.state
        # on or near the ground the ground's reaction looks like a missing motor: only in the air
        if not cmd.flying or st is None or st.pos_enu_m[2] - cmd.ground_z < AIRBORNE_CHECK_M:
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
