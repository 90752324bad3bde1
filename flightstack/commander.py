"""The commander: arming, modes, landed state, auto-disarm and failsafes, as a pure state machine.

It reads simulated time and the estimate, and two facts measured at the process edge in wall
time (GCS heartbeat loss, and how long ago arming happened in wall seconds); it never reads a
clock itself. Its behaviour (navigator.py) gives the reference the cascade tracks.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from flightstack.control.cascade import Reference
from flightstack.inputs import VehicleState
from flightstack.events import ACCEPTED, Event, LandedState, Reply, Result, Severity
from flightstack.modes import Mode
from flightstack.navigator import (Behaviour, GroundIdle, HoldBehaviour, LandBehaviour,
                                   RtlBehaviour, TakeoffBehaviour)
from flightstack.params import ParamRegistry

FORCE_MAGIC = 21196
WALL_ARM_GRACE_S = 5.0          # a freshly armed vehicle is never auto-disarmed sooner (wall time)
LANDED_ALT_M = 0.15           # touchdown: this close to the ground,
LANDED_VZ_M_S = 0.25          # this slow vertically,
PRESSING_M = -0.1             # with the reference below the ground by this much (landing pushes
                              # it 1 m below; hovering low, even at 0.2 m, does not count)
LANDED_FOR_S = 0.5
AIRBORNE_ALT_M = 0.5


@dataclass
class Readiness:
    """Pre-arm facts the core gathers from its inputs."""
    estimate: bool
    gps_fix: bool
    battery_ok: bool = True


@dataclass
class WallFacts:
    """Facts measured at the process edge in wall time."""
    gcs_lost: bool = False
    wall_since_arm_s: float = 0.0


class ModeProvider:
    """What MISSION and OFFBOARD need from their owners (mission store, offboard setpoints)."""

    def available(self) -> str | None:
        """None if the mode can be entered now, else why not."""
        return "not available"

    def behaviour(self, t: float, state: VehicleState) -> Behaviour:
        raise NotImplementedError


class Commander:
    def __init__(self, params: ParamRegistry):
        self.p = params
        self.armed = False
        self.mode = Mode.HOLD
        self.landed = LandedState.ON_GROUND
        self.flying = False             # the cascade is running
        self.behaviour: Behaviour | None = None
        self.home: tuple[float, float, float] | None = None   # ENU m
        self.home_version = 0
        self.events: list[Event] = []
        self.providers: dict[Mode, ModeProvider] = {}
        self.took_off = False
        self.arm_t = 0.0
        self.touchdown_t: float | None = None
        self._landed_timer = 0.0
        self._last_update_t: float | None = None
        self._gcs_lost_acted = False
        self._takeoff_alt: float | None = None
        self.on_flight_start: Callable[[], None] | None = None

    # -- helpers -------------------------------------------------------------------------
    def say(self, text: str, severity: Severity = Severity.INFO) -> None:
        self.events.append(Event(severity, text))

    @property
    def ground_z(self) -> float:
        return self.home[2] if self.home is not None else 0.0

    def set_home(self, pos) -> None:
        self.home = (pos[0], pos[1], pos[2])
        self.home_version += 1

    def _start_flight(self, t: float) -> None:
        if not self.flying:
            self.flying = True
            self.landed = LandedState.TAKEOFF
            self.touchdown_t = None
            if self.on_flight_start:
                self.on_flight_start()

    def _enter(self, t: float, state: VehicleState, mode: Mode) -> None:
        """Switch mode and set up its behaviour for the current situation."""
        self.mode = mode
        if not self.armed:
            self.behaviour = None
            return
        if not self.flying:
            if mode == Mode.TAKEOFF:
                alt = self._takeoff_alt if self._takeoff_alt is not None else self.p.get("MIS_TAKEOFF_ALT")
                self.behaviour = TakeoffBehaviour(t, state, self.p, self.ground_z, alt)
            elif mode in self.providers and mode in (Mode.MISSION, Mode.OFFBOARD):
                self.behaviour = self.providers[mode].behaviour(t, state)
            else:
                self.behaviour = GroundIdle(state)
            if self.behaviour.wants_flight:
                self._start_flight(t)
            return
        if mode == Mode.HOLD:
            self.behaviour = HoldBehaviour(t, state, self.p)
        elif mode == Mode.TAKEOFF:
            alt = self._takeoff_alt if self._takeoff_alt is not None else self.p.get("MIS_TAKEOFF_ALT")
            self.behaviour = TakeoffBehaviour(t, state, self.p, self.ground_z, alt)
        elif mode == Mode.LAND:
            self.behaviour = LandBehaviour(t, state, self.p, self.ground_z)
            self.landed = LandedState.LANDING
        elif mode == Mode.RTL:
            self.behaviour = RtlBehaviour(t, state, self.p, self.home or state.pos_enu_m)
        else:
            self.behaviour = self.providers[mode].behaviour(t, state)

    # -- requests ------------------------------------------------------------------------
    def arm(self, t: float, state: VehicleState | None, ready: Readiness, force: bool = False) -> Reply:
        if self.armed:
            return ACCEPTED
        reasons = []
        if state is None or not ready.estimate:
            reasons.append("no state estimate yet")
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
        self.arm_t = t
        self.took_off = False
        self.touchdown_t = None
        self.landed = LandedState.ON_GROUND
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
        self.landed = LandedState.ON_GROUND
        self._takeoff_alt = None
        self.say(why, Severity.INFO)
        if self.mode in (Mode.LAND, Mode.RTL, Mode.TAKEOFF):
            self.mode = Mode.HOLD      # so that the next arm works without a mode change
        return ACCEPTED

    def set_mode(self, t: float, state: VehicleState | None, mode: Mode) -> Reply:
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
        self.mode = Mode.HOLD
        self.behaviour = HoldBehaviour(t, state, self.p, target=target, yaw=yaw)
        return ACCEPTED

    # -- the periodic update ------------------------------------------------------------
    def update(self, t: float, state: VehicleState | None, wall: WallFacts) -> None:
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
            if self.behaviour is not None:
                status = self.behaviour.update(t, state)
                if status == "done" and self.mode == Mode.TAKEOFF:
                    self.landed = LandedState.IN_AIR
                    self.say("Takeoff complete", Severity.INFO)
                    self._enter(t, state, Mode.HOLD)
                elif status == "done" and self.mode == Mode.MISSION:
                    self.say("Mission finished, holding", Severity.INFO)
                    self._enter(t, state, Mode.HOLD)
            if alt > AIRBORNE_ALT_M:
                self.took_off = True
                if self.landed == LandedState.TAKEOFF and self.mode != Mode.TAKEOFF:
                    self.landed = LandedState.IN_AIR
            self._detect_touchdown(t, state, alt, dt)
            self._gcs_failsafe(t, state, wall)
        elif self.touchdown_t is not None or (self.took_off is False and self.mode in (Mode.LAND, Mode.RTL)):
            if self.touchdown_t is None:
                self.touchdown_t = t
            delay = self.p.get("COM_DISARM_LAND")
            if delay >= 0.0 and t - self.touchdown_t >= delay:
                self.disarm(t, why="Disarmed after landing")
        else:
            delay = self.p.get("COM_DISARM_PRFLT")
            if (delay >= 0.0 and t - self.arm_t >= delay and wall.wall_since_arm_s >= WALL_ARM_GRACE_S):
                self.disarm(t, why=f"Disarmed: no takeoff within {delay:g} s of arming")

    def _detect_touchdown(self, t: float, state: VehicleState, alt: float, dt: float) -> None:
        ref = self.behaviour.reference(t) if self.behaviour is not None else None
        pressing = ref is not None and ref.pos_enu_m[2] - self.ground_z < PRESSING_M
        if alt < LANDED_ALT_M and abs(state.vel_enu_m_s[2]) < LANDED_VZ_M_S and pressing and \
                (self.took_off or self.mode in (Mode.LAND, Mode.RTL)):
            self._landed_timer += dt
            if self._landed_timer >= LANDED_FOR_S:
                self.flying = False
                self.landed = LandedState.ON_GROUND
                self.touchdown_t = t
                if hasattr(self.behaviour, "on_touchdown"):
                    self.behaviour.on_touchdown()
                self.behaviour = GroundIdle(state)
                self._landed_timer = 0.0
                self.say("Landing detected", Severity.INFO)
        else:
            self._landed_timer = 0.0

    def _gcs_failsafe(self, t: float, state: VehicleState, wall: WallFacts) -> None:
        if not wall.gcs_lost:
            if self._gcs_lost_acted:
                self.say("GCS connection regained", Severity.INFO)
            self._gcs_lost_acted = False
            return
        if self._gcs_lost_acted:
            return
        self._gcs_lost_acted = True
        action = int(self.p.get("NAV_DLL_ACT"))
        target = {1: Mode.HOLD, 2: Mode.RTL, 3: Mode.LAND}.get(action)
        if target is None:
            self.say("GCS connection lost (no action: NAV_DLL_ACT = 0)", Severity.WARNING)
            return
        self.say(f"Failsafe: GCS connection lost, {target.label.lower()}", Severity.CRITICAL)
        if self.mode != target:
            self._enter(t, state, target)

    def reference(self, t: float) -> Reference | None:
        return self.behaviour.reference(t) if self.behaviour is not None else None
