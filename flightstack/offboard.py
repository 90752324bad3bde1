"""Offboard control: setpoints streamed by a companion computer or script
(SET_POSITION_TARGET_LOCAL_NED), tracked by the cascade while they keep coming.

The store keeps the newest setpoint with the wall time it arrived (freshness is a process-edge
fact: a client streaming at 20 Hz of wall time must not look stale at --speed max) and the
simulated time it arrived at. The reference is a pure function of simulated time: the position
(if given), advanced by the velocity (if given) since the setpoint arrived, with acceleration
and yaw feed-forward. A velocity-only setpoint integrates from where the previous reference was
when it arrived, so the reference is continuous from one setpoint to the next.
"""
from __future__ import annotations

from dataclasses import dataclass

from flightstack.control.cascade import Reference
from flightstack.inputs import VehicleState
from flightstack.navigator import Behaviour, Status

Vec3 = tuple[float, float, float]
ZERO: Vec3 = (0.0, 0.0, 0.0)
TAKEOFF_MARGIN_M = 0.2          # a position setpoint this far above the vehicle means "fly"
TAKEOFF_CLIMB_M_S = 0.05        # ... and so does a climb rate above this
MAX_EXTRAPOLATION_S = 1.0       # a position setpoint is advanced by its velocity for at most this


@dataclass(frozen=True)
class Setpoint:
    """World ENU, after the edge converted it from NED. None: the field was masked out."""
    pos_enu_m: Vec3 | None
    vel_enu_m_s: Vec3 | None
    acc_enu_m_s2: Vec3 | None
    yaw_rad: float | None          # ENU
    yaw_rate_rad_s: float | None   # ENU (counter-clockwise)


@dataclass(frozen=True)
class _Timed:
    sp: Setpoint
    sim_t: float                   # simulated time it arrived at
    anchor: Vec3                   # where a velocity-only setpoint integrates from, at sim_t ...
    absolute: bool                 # ... as a position, or as an offset from where offboard began


def _at(tsp: _Timed, t: float) -> tuple[Vec3, bool]:
    """The setpoint's position at time t: (position, True), or for a velocity-only setpoint
    that follows only other velocity-only ones, (offset from where offboard began, False)."""
    sp = tsp.sp
    v = sp.vel_enu_m_s or ZERO
    if sp.pos_enu_m is not None:
        dt = max(0.0, min(t - tsp.sim_t, MAX_EXTRAPOLATION_S))
        p, absolute = sp.pos_enu_m, True
    else:
        dt = max(0.0, t - tsp.sim_t)
        p, absolute = tsp.anchor, tsp.absolute
    return (p[0] + v[0] * dt, p[1] + v[1] * dt, p[2] + v[2] * dt), absolute


class OffboardStore:
    """The setpoint stream, and the OFFBOARD mode provider."""

    def __init__(self, params):
        self.params = params
        self._cur: _Timed | None = None
        self.wall = -1e9           # wall time of the newest setpoint
        self.count = 0
        self.fresh = False         # set at the process edge from wall time (and by accept)
        self.refusal: str | None = None   # why the newest offboard message was refused, if it was

    @property
    def setpoint(self) -> Setpoint | None:
        return self._cur.sp if self._cur is not None else None

    def accept(self, sp: Setpoint, wall_now: float, sim_t: float) -> None:
        anchor, absolute = _at(self._cur, sim_t) if self._cur is not None else (ZERO, False)
        self._cur = _Timed(sp, sim_t, anchor, absolute)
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
        return "no fresh offboard setpoints (stream SET_POSITION_TARGET_LOCAL_NED first)"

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
        self.offset0 = _at(cur, t)[0] if cur is not None else ZERO

    def reference(self, t: float) -> Reference:
        tsp = self.store._cur
        if tsp is None:
            return Reference(self.start, yaw_rad=self.yaw)
        sp = tsp.sp
        p, absolute = _at(tsp, t)
        if not absolute:
            s, o = self.start, self.offset0
            p = (s[0] + p[0] - o[0], s[1] + p[1] - o[1], s[2] + p[2] - o[2])
        yaw = sp.yaw_rad if sp.yaw_rad is not None else self.yaw
        return Reference(p, sp.vel_enu_m_s or ZERO, sp.acc_enu_m_s2 or ZERO, yaw, sp.yaw_rate_rad_s or 0.0)

    def update(self, t: float, state: VehicleState) -> Status:
        sp = self.store.setpoint
        if sp is not None and sp.yaw_rad is not None:
            self.yaw = sp.yaw_rad          # kept when a later setpoint leaves yaw out
        return Status.RUNNING

    def wants_flight(self, state: VehicleState) -> bool:
        """As PX4: the setpoints in force decide, every tick, whether the vehicle takes off."""
        sp = self.store.setpoint
        if sp is None:
            return False
        return ((sp.pos_enu_m is not None and sp.pos_enu_m[2] > state.pos_enu_m[2] + TAKEOFF_MARGIN_M)
                or (sp.vel_enu_m_s is not None and sp.vel_enu_m_s[2] > TAKEOFF_CLIMB_M_S))
