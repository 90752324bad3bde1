"""The flight core: estimator -> commander/navigator -> cascade -> motor commands, per tick of
simulated time. Pure: no sockets, no clock. The process shell (app.py) feeds it typed values
decoded at the MAVLink edge and sends what it returns.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from quadcommon.airframe import Airframe
from quadcommon.geodesy import Home
from flightstack.battery import Battery
from flightstack.commander import Commander, Readiness, WallFacts
from flightstack.control.cascade import Cascade, Measurement, Reference
from flightstack.control.gains import CascadeGains
from flightstack.estimator import TruthEstimator, finite_sample
from flightstack.inputs import GpsFix, TruthSample, VehicleState
from flightstack.events import Event, Severity
from flightstack.params import ParamRegistry, cascade_gains, cascade_kind
from flightstack.scheduler import Scheduler

NAV_HZ = 50.0                    # commander and navigator
BATTERY_HZ = 50.0
BATTERY_LOW = 0.25
BATTERY_CRITICAL = 0.10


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
        self.dt = 1.0 / rate_hz
        self.geo_home = home              # geodetic origin of the local frame (what GPS refers to)
        self.sched = Scheduler(rate_hz, {"navigator": NAV_HZ, "battery": BATTERY_HZ})
        self._battery_dt = 1.0 / BATTERY_HZ
        self.estimator = estimator or TruthEstimator()
        self.commander = Commander(params)
        self.commander.on_flight_start = self._flight_start
        self.battery = Battery(params.get("BAT_CAPACITY"), int(params.get("BAT_N_CELLS")))
        self.kind = cascade_kind(params)
        self.cascade = Cascade(airframe, cascade_gains(params, base_gains), self.kind, rate_hz)
        self._gains_version = params.version
        self.gps: GpsFix | None = None
        self.time_us = 0
        self.ticks = 0
        self.output = Output([0.0] * 4, False)
        self.reference: Reference | None = None
        self.events: list[Event] = []
        self.wall = WallFacts()
        self.nonfinite_count = 0
        self.rejected_inputs = 0
        self._reset_pending = False
        self._battery_warned = 0

    # -- inputs --------------------------------------------------------------------------
    def on_truth(self, s: TruthSample) -> None:
        if not finite_sample(s):
            self.rejected_inputs += 1
            return
        self.estimator.update(s)

    def on_gps(self, fix: GpsFix) -> None:
        if not all(math.isfinite(v) for v in (fix.lat_deg, fix.lon_deg, fix.alt_amsl_m)):
            self.rejected_inputs += 1
            return
        self.gps = fix

    @property
    def state(self) -> VehicleState | None:
        return self.estimator.state

    def readiness(self) -> Readiness:
        return Readiness(estimate=self.estimator.valid,
                         gps_fix=self.gps is not None and self.gps.fix_type >= 3,
                         battery_ok=self.battery.remaining > BATTERY_CRITICAL)

    # -- the tick ------------------------------------------------------------------------
    def _flight_start(self) -> None:
        self._reset_pending = True

    def _apply_params(self) -> None:
        """Gain changes take effect on the next tick, bumplessly; a cascade change waits for
        the next arming (it is applied while disarmed)."""
        if self.params.version == self._gains_version:
            return
        self._gains_version = self.params.version
        kind = cascade_kind(self.params)
        gains = cascade_gains(self.params, self.base_gains)
        if kind != self.kind and not self.commander.armed:
            self.kind = kind
            self.cascade = Cascade(self.airframe, gains, kind, self.rate_hz)
        else:
            self.cascade.set_gains(gains)

    def tick(self, time_us: int) -> Output:
        self.time_us = time_us
        t = time_us * 1e-6
        state = self.estimator.state
        self._apply_params()
        if self.sched.due("navigator"):
            self.commander.update(t, state, self.wall)
            self._battery_check()
        cmd = self.commander
        controls = [0.0, 0.0, 0.0, 0.0]
        if cmd.armed and state is not None:
            if cmd.flying:
                meas = Measurement(state.pos_enu_m, state.vel_enu_m_s, state.att_rad, state.rates_flu_rad_s)
                if self._reset_pending:
                    idle = self.params.get("MOT_IDLE") * self.airframe.thrust_max_n
                    self.cascade.reset(meas, thrust_n=idle)
                    self._reset_pending = False
                ref = cmd.reference(t)
                self.reference = ref
                out = self.cascade.update(meas, ref)
                if math.isfinite(out[0] + out[1] + out[2] + out[3]):
                    controls = out
                else:
                    controls = self._nonfinite(meas)
            else:
                idle = self.params.get("MOT_IDLE")
                controls = [idle, idle, idle, idle]
                self.reference = None
        else:
            self.reference = None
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

    def _nonfinite(self, meas: Measurement) -> list[float]:
        """A non-finite controller output never reaches the motors: restart the cascade at the
        measured state and hold hover thrust for this tick."""
        self.nonfinite_count += 1
        if self.nonfinite_count == 1 or self.nonfinite_count % 500 == 0:
            self.events.append(Event(Severity.CRITICAL,
                                     f"Controller output not finite ({self.nonfinite_count}x): controller reset"))
        self.cascade.reset(meas)
        u = self.airframe.hover_thrust_n / self.airframe.thrust_max_n
        return [u, u, u, u]

    def _battery_check(self) -> None:
        r = self.battery.remaining
        if r < BATTERY_CRITICAL and self._battery_warned < 2:
            self._battery_warned = 2
            self.events.append(Event(Severity.CRITICAL, f"Battery critical: {r * 100:.0f} % remaining, land now"))
        elif r < BATTERY_LOW and self._battery_warned < 1:
            self._battery_warned = 1
            self.events.append(Event(Severity.WARNING, f"Battery low: {r * 100:.0f} % remaining"))

    def take_events(self) -> list[Event]:
        ev, self.events = self.events, []
        return ev
