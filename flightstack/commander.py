"""The commander: arming, modes, landed state, auto-disarm, and applying the failsafes' decisions,
as a pure state machine.

It reads simulated time, the estimate and the facts the failsafes need (some measured at the
process edge in wall time: GCS heartbeat loss, offboard freshness, how long ago arming happened
in wall seconds); it never reads a clock itself. Its behaviour (navigator.py, and the mode
providers for MISSION and OFFBOARD) gives the reference the cascade tracks.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from flightstack.control.cascade import Reference
from flightstack.events import ACCEPTED, Event, LandedState, Reply, Result, Severity
from flightstack.failsafe import Facts, Failsafes, Situation
from flightstack.inputs import VehicleState
from flightstack.modes import Mode
from flightstack.navigator import (Behaviour, GroundIdle, HoldBehaviour, LandBehaviour,
                                   RtlBehaviour, SpeedKind, Speeds, Status, TakeoffBehaviour)
from flightstack.orbit import OrbitBehaviour, OrbitRequest, plan_orbit
from flightstack.params import ParamRegistry

FORCE_MAGIC = 21196
WALL_ARM_GRACE_S = 5.0          # a freshly armed vehicle is never auto-disarmed sooner (wall time)
LANDED_ALT_M = 0.15           # touchdown: this close to the ground,
LANDED_VZ_M_S = 0.25          # this slow vertically,
PRESSING_M = -0.1             # with the reference below the ground by this much (landing pushes
                              # it 1 m below; hovering low, even at 0.2 m, does not count)
LANDED_FOR_S = 0.5
LANDED_THRUST_RATIO = 0.7     # or asking for at least 0.3 g down: in the air that would not be slow
AIRBORNE_ALT_M = 0.5


@dataclass
class Readiness:
    """Pre-arm facts the core gathers from its inputs."""
    estimate: bool
    gps_fix: bool
    battery_ok: bool = True
    estimate_reason: str = ""          # why the estimate is not valid, in PX4's words


@dataclass
class WallFacts:
    """Facts measured at the process edge in wall time."""
    gcs_lost: bool = False
    wall_since_arm_s: float = 0.0
    offboard_fresh: bool = False


class ModeProvider(Protocol):
    """What MISSION and OFFBOARD need from their owners (the mission store, the offboard
    setpoint store)."""

    def available(self) -> str | None:
        """None if the mode can be entered now, else why not."""

    def behaviour(self, t: float, state: VehicleState, home_enu: tuple, ground_z: float) -> Behaviour:
        """What to fly in the mode, starting now (home and ground height in ENU m)."""


class Commander:
    def __init__(self, params: ParamRegistry, providers: dict[Mode, ModeProvider] | None = None):
        self.p = params
        self.providers = dict(providers or {})
        self.failsafes = Failsafes(params)
        self.armed = False
        self.mode = Mode.HOLD
        self.flying = False             # the cascade is running
        self.behaviour: Behaviour | None = None
        self.home: tuple[float, float, float] | None = None   # ENU m
        self.home_version = 0
        self.events: list[Event] = []
        self.took_off = False           # rose above AIRBORNE_ALT_M in this flight
        self.flight_started = 0         # counts flight starts (the core resets the cascade on each)
        self.arms = 0                   # counts armings (the core applies arm-time parameters on each)
        self.arm_t = 0.0
        self.touchdown_t: float | None = None
        self._landed_timer = 0.0
        self._last_update_t: float | None = None
        self._takeoff_alt: float | None = None
        self.speeds: Speeds | None = None   # DO_CHANGE_SPEED in force until the mode changes (None: params)

    # -- helpers -------------------------------------------------------------------------
    def say(self, text: str, severity: Severity = Severity.INFO) -> None:
        self.events.append(Event(severity, text))

    @property
    def ground_z(self) -> float:
        return self.home[2] if self.home is not None else 0.0

    @property
    def landed(self) -> LandedState:
        """MAV_LANDED_STATE, derived from the flight phase."""
        if not self.flying:
            return LandedState.ON_GROUND
        b = self.behaviour
        if b is not None and b.landing:
            return LandedState.LANDING
        if not self.took_off or (b is not None and b.taking_off):
            return LandedState.TAKEOFF
        return LandedState.IN_AIR

    def set_home(self, pos) -> None:
        self.home = (pos[0], pos[1], pos[2])
        self.home_version += 1

    def _start_flight(self) -> None:
        if not self.flying:
            self.flying = True
            self.took_off = False
            self.touchdown_t = None
            self.flight_started += 1

    def _takeoff(self, t: float, state: VehicleState) -> TakeoffBehaviour:
        alt = self._takeoff_alt if self._takeoff_alt is not None else self.p.get("MIS_TAKEOFF_ALT")
        return TakeoffBehaviour(t, state, self.p, self.ground_z, alt)

    def _enter(self, t: float, state: VehicleState, mode: Mode) -> None:
        """Switch mode and set up its behaviour for the current situation."""
        self.mode = mode
        self.speeds = None              # a speed change lasts until the mode changes (PX4, MAVLink)
        if not self.armed:
            self.behaviour = None
            return
        if mode == Mode.TAKEOFF:
            self.behaviour = self._takeoff(t, state)
        elif mode in self.providers:
            self.behaviour = self.providers[mode].behaviour(t, state, self.home or state.pos_enu_m, self.ground_z)
        elif not self.flying:
            self.behaviour = GroundIdle(state)
        elif mode == Mode.HOLD:
            self.behaviour = HoldBehaviour(t, state, self.p)
        elif mode == Mode.LAND:
            self.behaviour = LandBehaviour(t, state, self.p, self.ground_z)
        elif mode == Mode.RTL:
            self.behaviour = RtlBehaviour(t, state, self.p, self.home or state.pos_enu_m)
        if not self.flying and self.behaviour.wants_flight(state):
            self._start_flight()

    # -- requests ------------------------------------------------------------------------
    def arm(self, t: float, state: VehicleState | None, ready: Readiness, force: bool = False) -> Reply:
        if self.armed:
            return ACCEPTED
        reasons = []
        if state is None or not ready.estimate:
            reasons.append(ready.estimate_reason.removeprefix("Preflight Fail: ") or "no state estimate yet")
        elif not ready.gps_fix and not force:
            reasons.append("GPS has no 3D fix yet")
        if not ready.battery_ok and not force:
            reasons.append("battery too low")
        if self.mode in (Mode.LAND, Mode.RTL):
            reasons.append(f"cannot arm in {self.mode.label} mode")
        if self.mode in self.providers and not force:
            why = self.providers[self.mode].available()
            if why:
                reasons.append(f"{self.mode.label}: {why}")
        if reasons:
            for r in reasons:
                self.say(f"Preflight Fail: {r}", Severity.CRITICAL)
            return Reply(Result.DENIED, "Arming denied: " + "; ".join(reasons))
        self.armed = True
        self.arms += 1
        self.arm_t = t
        self.took_off = False
        self.touchdown_t = None
        self.failsafes.reset()
        self.set_home(state.pos_enu_m)
        self.say("Armed", Severity.INFO)
        self._enter(t, state, self.mode)
        return ACCEPTED

    def disarm(self, t: float, force: bool = False, why: str = "Disarmed") -> Reply:
        if not self.armed:
            return ACCEPTED
        if self.flying and not force:
            return Reply(Result.DENIED, "Disarming denied: vehicle is flying (param2 = 21196 forces it)")
        self.armed = False
        self.flying = False
        self.behaviour = None
        self._takeoff_alt = None
        self.say(why, Severity.INFO)
        if self.mode in (Mode.LAND, Mode.RTL, Mode.TAKEOFF, Mode.ORBIT):
            self.mode = Mode.HOLD      # so that the next arm works without a mode change
        return ACCEPTED

    def set_mode(self, t: float, state: VehicleState | None, mode: Mode) -> Reply:
        if mode == Mode.ORBIT:
            if self.mode == Mode.ORBIT and self.behaviour is not None:
                return ACCEPTED
            return Reply(Result.DENIED, "Orbit is started with MAV_CMD_DO_ORBIT (it needs a centre and a radius)")
        if mode in self.providers:
            why = self.providers[mode].available()
            if why:
                return Reply(Result.TEMPORARILY_REJECTED,
                             f"Switching to {mode.label} is currently not available: {why}")
        if mode == Mode.RTL and self.home is None:
            return Reply(Result.TEMPORARILY_REJECTED, "Switching to Return is currently not available: no home")
        if mode == Mode.TAKEOFF:
            self._takeoff_alt = None
        if state is None:
            if self.armed:
                return Reply(Result.TEMPORARILY_REJECTED, "no state estimate")
            self.mode = mode
            return ACCEPTED
        if mode != self.mode or self.behaviour is None or mode in (Mode.HOLD, Mode.MISSION):
            self._enter(t, state, mode)
        return ACCEPTED

    def takeoff(self, t: float, state: VehicleState | None, alt_m: float) -> Reply:
        if not (math.isfinite(alt_m) and 0.1 <= alt_m <= 500.0):
            return Reply(Result.DENIED, f"Takeoff denied: altitude {alt_m:g} m above home is out of range")
        if self.flying and self.landed == LandedState.IN_AIR and state is not None \
                and state.pos_enu_m[2] - self.ground_z >= alt_m:
            return Reply(Result.DENIED, "Takeoff denied: already above the takeoff altitude")
        self._takeoff_alt = alt_m
        if state is None:
            self.mode = Mode.TAKEOFF
            return ACCEPTED
        self._enter(t, state, Mode.TAKEOFF)
        self.say(f"Takeoff to {alt_m:.1f} m", Severity.INFO)
        return ACCEPTED

    def reposition(self, t: float, state: VehicleState | None, target, yaw: float | None) -> Reply:
        if not (self.armed and self.flying) or state is None:
            return Reply(Result.TEMPORARILY_REJECTED, "Reposition rejected: not flying")
        if self.mode != Mode.HOLD:
            self.mode = Mode.HOLD
            self.speeds = None
        self.behaviour = HoldBehaviour(t, state, self.p, target=target, yaw=yaw, speeds=self.speeds)
        return ACCEPTED

    def change_speed(self, t: float, kind: SpeedKind, v_m_s: float | None) -> Reply:
        """MAV_CMD_DO_CHANGE_SPEED: `v_m_s` for the behaviour in force (None: back to its
        default, the parameter's value for legs). It lasts until the mode changes: in Hold, the
        repositions that follow fly at it too."""
        name = Speeds.PARAMS[kind]
        d = self.p.definition(name)
        if v_m_s is not None and not (math.isfinite(v_m_s) and d.lo <= v_m_s <= d.hi):
            return Reply(Result.DENIED, f"Change speed denied: {v_m_s:g} m/s is out of range "
                                        f"[{d.lo:g}, {d.hi:g}] m/s ({name}'s range)")
        if not (self.armed and self.flying) or self.behaviour is None:
            return Reply(Result.TEMPORARILY_REJECTED, "Change speed rejected: not flying")
        why = self.behaviour.change_speed(t, kind, v_m_s)
        if why:
            return Reply(Result.DENIED, f"Change speed denied: {why}")
        self.speeds = (self.speeds or Speeds.of(self.p)).changed(kind, v_m_s, self.p)
        return ACCEPTED

    def orbit(self, t: float, state: VehicleState | None, req: OrbitRequest) -> Reply:
        """MAV_CMD_DO_ORBIT: circle a point (orbit.py). While orbiting, what the request leaves
        out is kept from the orbit being flown, and an orbit on the same circle goes on from
        where it is."""
        if not (self.armed and self.flying) or state is None:
            return Reply(Result.TEMPORARILY_REJECTED, "Orbit rejected: not flying")
        previous = self.behaviour if self.mode == Mode.ORBIT else None     # an OrbitBehaviour
        orbit, note = plan_orbit(req, previous.orbit if previous else None, state,
                                 self.home or state.pos_enu_m, self.p)
        if orbit is None:
            return Reply(Result.DENIED, f"Orbit denied: {note}")
        if self.mode != Mode.ORBIT:
            self.mode = Mode.ORBIT
            self.speeds = None
        self.behaviour = OrbitBehaviour(t, state, self.p, orbit, previous)
        return Reply(Result.ACCEPTED, note)

    # -- the periodic update ------------------------------------------------------------
    def update(self, t: float, state: VehicleState | None, facts: Facts, wall_since_arm_s: float,
               ref: Reference | None) -> None:
        """At the navigator rate. `ref` is the reference the cascade tracked on this tick."""
        dt = 0.0 if self._last_update_t is None else t - self._last_update_t
        self._last_update_t = t
        if state is None:
            return
        if self.home is None:
            self.set_home(state.pos_enu_m)
        if not self.armed:
            return
        alt = state.pos_enu_m[2] - self.ground_z
        if self.flying:
            self._fly(t, state, alt, dt, ref, facts.thrust_ratio)
        elif self.behaviour is not None and self.behaviour.wants_flight(state):
            self._start_flight()
        elif self.touchdown_t is not None or (not self.took_off and self.mode in (Mode.LAND, Mode.RTL)):
            if self.touchdown_t is None:
                self.touchdown_t = t
            delay = self.p.get("COM_DISARM_LAND")
            if delay >= 0.0 and t - self.touchdown_t >= delay:
                self.disarm(t, why="Disarmed after landing")
        else:
            delay = self.p.get("COM_DISARM_PRFLT")
            if delay >= 0.0 and t - self.arm_t >= delay and wall_since_arm_s >= WALL_ARM_GRACE_S:
                self.disarm(t, why=f"Disarmed: no takeoff within {delay:g} s of arming")
        if self.armed:
            self._failsafes(t, state, facts)

    def _fly(self, t: float, state: VehicleState, alt: float, dt: float, ref: Reference | None,
             thrust_ratio: float) -> None:
        if self.behaviour is not None and self.behaviour.update(t, state) is Status.DONE:
            if self.mode == Mode.TAKEOFF:
                self.say("Takeoff complete", Severity.INFO)
                self._enter(t, state, Mode.HOLD)
            elif self.mode == Mode.MISSION:
                self.say("Mission finished, holding", Severity.INFO)
                self._enter(t, state, Mode.HOLD)
            elif self.mode == Mode.ORBIT:
                self.say("Orbit finished, holding", Severity.INFO)
                self._enter(t, state, Mode.HOLD)
        if alt > AIRBORNE_ALT_M:
            self.took_off = True
        self._detect_touchdown(t, state, alt, dt, ref, thrust_ratio)

    def _detect_touchdown(self, t: float, state: VehicleState, alt: float, dt: float,
                          ref: Reference | None, thrust_ratio: float) -> None:
        """Touchdown: pushed into the ground (the reference below it), not moving vertically, and
        either at the take-off height or carried by the ground: the position loop asks for a
        net 0.3 g down and the vehicle does not move (PX4's land detector tests low thrust the
        same way; the estimated height drifts with the barometer)."""
        pressing = ref is not None and ref.pos_enu_m[2] - self.ground_z < PRESSING_M
        down = alt < LANDED_ALT_M or thrust_ratio < LANDED_THRUST_RATIO
        if down and abs(state.vel_enu_m_s[2]) < LANDED_VZ_M_S and pressing and \
                (self.took_off or self.mode in (Mode.LAND, Mode.RTL)):
            self._landed_timer += dt
            if self._landed_timer >= LANDED_FOR_S:
                self.flying = False
                self.touchdown_t = t
                self.behaviour.on_touchdown()
                self.behaviour = GroundIdle(state)
                self._landed_timer = 0.0
                self.say("Landing detected", Severity.INFO)
        else:
            self._landed_timer = 0.0

    def _failsafes(self, t: float, state: VehicleState, facts: Facts) -> None:
        for d in self.failsafes.update(facts, Situation(self.armed, self.flying, self.mode, t)):
            self.say(d.text, d.severity)
            if d.mode is not None and d.mode != self.mode:
                self._enter(t, state, d.mode)

    def reference(self, t: float) -> Reference | None:
        return self.behaviour.reference(t) if self.behaviour is not None else None
