"""Offboard control: setpoints streamed by a companion computer or script
(SET_POSITION_TARGET_LOCAL_NED, SET_ATTITUDE_TARGET), tracked by the cascade while they keep
coming.

The store keeps the newest setpoint with the wall time it arrived (freshness is a process-edge
fact: a client streaming at 20 Hz of wall time must not look stale at --speed max) and the
simulated time it arrived at. The reference is a pure function of simulated time: the position
(if given), advanced by the velocity (if given) since the setpoint arrived, with acceleration
and yaw feed-forward. A velocity-only setpoint integrates from where the previous reference was
when it arrived, so the reference is continuous from one setpoint to the next.

An attitude setpoint (`AttitudeSetpoint`) bypasses the position loops: the cascade's attitude
loops track its attitude with its collective thrust (control.cascade.AttitudeTarget). Thrust is
normalised as PX4's: the fraction of the airframe's full collective thrust (all four motors at
thrust_max_n), so 0 is motors off and `hover_fraction` (m g / (4 thrust_max_n), 0.61 for iris)
hovers level. Body rates given without an attitude are integrated from the attitude in force
when they arrived (the previous attitude setpoint's, else the vehicle's), as Euler-angle rates
at that attitude, roll and pitch held within MC_TILT_MAX. Rates given with an attitude are fed
forward. From the ground, an attitude setpoint starts the motors when its thrust is above the
hover fraction (as PX4, which takes off when the thrust is high enough). It has no position:
its reference position (what POSITION_TARGET_LOCAL_NED shows and what the land detector reads)
is where the vehicle was when it arrived, PRESSING_BELOW_M below that while the thrust is under
the hover fraction: such a setpoint lets the vehicle down, as the land behaviour's reference
under the ground does, so a vehicle let down onto the ground is detected as landed.

Every setpoint type implements the same interface (`position`, `attitude`, `reference`,
`wants_flight`), so the store and the behaviour treat them alike: freshness, the loss failsafe
and the mode switch checks are the same for all.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from quadcommon.frames import euler_rates, wrap_pi
from flightstack.control.cascade import AttitudeTarget, Reference
from flightstack.inputs import VehicleState
from flightstack.navigator import Behaviour, Status

Vec3 = tuple[float, float, float]
ZERO: Vec3 = (0.0, 0.0, 0.0)
TAKEOFF_MARGIN_M = 0.2          # a position setpoint this far above the vehicle means "fly"
TAKEOFF_CLIMB_M_S = 0.05        # ... and so does a climb rate above this
MAX_EXTRAPOLATION_S = 1.0       # a position setpoint is advanced by its velocity for at most this
PRESSING_BELOW_M = 1.0          # an attitude setpoint under hover thrust: its reference this far down


@dataclass(frozen=True)
class _Timed:
    sp: "Setpoint | AttitudeSetpoint"
    sim_t: float                   # simulated time it arrived at
    anchor: Vec3                   # where a velocity-only setpoint integrates from, at sim_t ...
    absolute: bool                 # ... as a position, or as an offset from where offboard began
    att_anchor: Vec3 = ZERO        # the attitude body rates integrate from, at sim_t
    tilt_max_rad: float = math.pi / 2   # roll and pitch limit of integrated rates


@dataclass(frozen=True)
class Setpoint:
    """World ENU, after the edge converted it from NED. None: the field was masked out."""
    pos_enu_m: Vec3 | None
    vel_enu_m_s: Vec3 | None
    acc_enu_m_s2: Vec3 | None
    yaw_rad: float | None          # ENU
    yaw_rate_rad_s: float | None   # ENU (counter-clockwise)

    def position(self, tsp: _Timed, t: float) -> tuple[Vec3, bool]:
        """The setpoint's position at time t: (position, True), or for a velocity-only setpoint
        that follows only other velocity-only ones, (offset from where offboard began, False)."""
        v = self.vel_enu_m_s or ZERO
        if self.pos_enu_m is not None:
            dt = max(0.0, min(t - tsp.sim_t, MAX_EXTRAPOLATION_S))
            p, absolute = self.pos_enu_m, True
        else:
            dt = max(0.0, t - tsp.sim_t)
            p, absolute = tsp.anchor, tsp.absolute
        return (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt), absolute

    def attitude(self, tsp: _Timed, t: float) -> Vec3 | None:
        """The attitude it asks for at t; None: the position loops choose it."""
        return None

    def arrival_attitude(self) -> Vec3 | None:
        """The vehicle's attitude when it arrived, if the setpoint needs it (rates integrate from it)."""
        return None

    def reference(self, tsp: _Timed, t: float, b: "OffboardBehaviour") -> Reference:
        p, absolute = self.position(tsp, t)
        if not absolute:
            s, o = b.start, b.offset0
            p = (s[0] + p[0] - o[0], s[1] + p[1] - o[1], s[2] + p[2] - o[2])
        yaw = self.yaw_rad if self.yaw_rad is not None else b.yaw
        return Reference(p, self.vel_enu_m_s or ZERO, self.acc_enu_m_s2 or ZERO, yaw, self.yaw_rate_rad_s or 0.0)

    def wants_flight(self, state: VehicleState, hover_fraction: float) -> bool:
        return ((self.pos_enu_m is not None and self.pos_enu_m[2] > state.pos_enu_m[2] + TAKEOFF_MARGIN_M)
                or (self.vel_enu_m_s is not None and self.vel_enu_m_s[2] > TAKEOFF_CLIMB_M_S))


@dataclass(frozen=True)
class AttitudeSetpoint:
    """SET_ATTITUDE_TARGET after the edge converted it to ENU/FLU. None: masked out."""
    att_rad: Vec3 | None           # roll, pitch, yaw (ZYX, ENU/FLU); None: body rates only
    rates_flu_rad_s: tuple[float | None, float | None, float | None]   # body rates
    thrust: float                  # collective, fraction of full thrust (0..1)
    pos_enu_m: Vec3                # where the vehicle was when it arrived
    att_now_rad: Vec3              # and its attitude then

    def _rates(self) -> Vec3:
        r = self.rates_flu_rad_s
        return (r[0] or 0.0, r[1] or 0.0, r[2] or 0.0)

    def position(self, tsp: _Timed, t: float) -> tuple[Vec3, bool]:
        return self.pos_enu_m, True

    def _target(self, tsp: _Timed, t: float) -> tuple[Vec3, Vec3]:
        """(attitude, Euler-angle rates) at time t."""
        if self.att_rad is not None:
            return self.att_rad, euler_rates(self.att_rad, self._rates())
        a0 = tsp.att_anchor
        w = euler_rates(a0, self._rates())
        dt = max(0.0, t - tsp.sim_t)
        lim = tsp.tilt_max_rad
        out, rate = [], []
        for i in (0, 1):
            x = a0[i] + w[i] * dt
            held = x > lim or x < -lim
            out.append(max(-lim, min(lim, x)))
            rate.append(0.0 if held else w[i])
        return (out[0], out[1], wrap_pi(a0[2] + w[2] * dt)), (rate[0], rate[1], w[2])

    def attitude(self, tsp: _Timed, t: float) -> Vec3 | None:
        return self._target(tsp, t)[0]

    def arrival_attitude(self) -> Vec3 | None:
        return self.att_now_rad

    def reference(self, tsp: _Timed, t: float, b: "OffboardBehaviour") -> Reference:
        att, rate = self._target(tsp, t)
        x, y, z = self.pos_enu_m
        if self.thrust < b.store.hover_fraction:
            z -= PRESSING_BELOW_M
        return Reference((x, y, z), yaw_rad=att[2], yaw_rate_rad_s=rate[2],
                         attitude=AttitudeTarget(att, rate, self.thrust))

    def wants_flight(self, state: VehicleState, hover_fraction: float) -> bool:
        return self.thrust > hover_fraction


class OffboardStore:
    """The setpoint stream, and the OFFBOARD mode provider. `hover_fraction`: the normalised
    thrust that hovers (attitude setpoints above it start the motors)."""

    def __init__(self, params, hover_fraction: float = 0.5):
        self.params = params
        self.hover_fraction = hover_fraction
        self._cur: _Timed | None = None
        self.wall = -1e9           # wall time of the newest setpoint
        self.count = 0
        self.fresh = False         # set at the process edge from wall time (and by accept)
        self.refusal: str | None = None   # why the newest offboard message was refused, if it was

    @property
    def setpoint(self) -> "Setpoint | AttitudeSetpoint | None":
        return self._cur.sp if self._cur is not None else None

    def accept(self, sp: "Setpoint | AttitudeSetpoint", wall_now: float, sim_t: float) -> None:
        cur = self._cur
        anchor, absolute = cur.sp.position(cur, sim_t) if cur is not None else (ZERO, False)
        att = cur.sp.attitude(cur, sim_t) if cur is not None else None
        att = att or sp.arrival_attitude() or ZERO
        self._cur = _Timed(sp, sim_t, anchor, absolute, att, math.radians(self.params.get("MC_TILT_MAX")))
        self.wall = wall_now
        self.count += 1
        self.fresh = True
        self.refusal = None

    def refuse(self, why: str) -> None:
        """An offboard message was refused (an unsupported message or frame, a bad field):
        switching to OFFBOARD then says why, not only that no setpoints are fresh."""
        self.refusal = why

    def update_fresh(self, wall_now: float) -> bool:
        self.fresh = self._cur is not None and wall_now - self.wall <= self.params.get("COM_OF_LOSS_T")
        return self.fresh

    # -- the mode provider ---------------------------------------------------------------
    def available(self) -> str | None:
        if self.fresh:
            return None
        if self.refusal is not None:
            return f"no fresh offboard setpoints: {self.refusal}"
        return ("no fresh offboard setpoints (stream SET_POSITION_TARGET_LOCAL_NED or SET_ATTITUDE_TARGET "
                "first)")

    def behaviour(self, t: float, state: VehicleState, home_enu=None, ground_z: float = 0.0) -> "OffboardBehaviour":
        return OffboardBehaviour(self, t, state)


class OffboardBehaviour(Behaviour):
    name = "offboard"

    def __init__(self, store: OffboardStore, t: float, state: VehicleState):
        self.store = store
        self.yaw = state.att_rad[2]
        self.start = state.pos_enu_m
        cur = store._cur
        # velocity-only control integrates from here, from now on
        self.offset0 = cur.sp.position(cur, t)[0] if cur is not None else ZERO

    def reference(self, t: float) -> Reference:
        tsp = self.store._cur
        if tsp is None:
            return Reference(self.start, yaw_rad=self.yaw)
        return tsp.sp.reference(tsp, t, self)

    def update(self, t: float, state: VehicleState) -> Status:
        tsp = self.store._cur
        if tsp is not None:
            yaw = tsp.sp.reference(tsp, t, self).yaw_rad
            self.yaw = yaw                 # kept when a later setpoint leaves yaw out
        return Status.RUNNING

    def wants_flight(self, state: VehicleState) -> bool:
        """As PX4: the setpoints in force decide, every tick, whether the vehicle takes off."""
        sp = self.store.setpoint
        return sp is not None and sp.wants_flight(state, self.store.hover_fraction)

    def change_speed(self, t: float, kind, v_m_s: float | None) -> str | None:
        return "offboard setpoints set the speed"
