"""What to fly in each mode: behaviours that turn the mode and the vehicle state into the
reference the cascade tracks (position, velocity and acceleration feed-forward, yaw), as
functions of simulated time. World ENU; yaw ENU (from east, counter-clockwise), rad.

Each behaviour has
    reference(t) -> Reference     every control tick; cheap, and free of side effects
    update(t, state) -> Status    at the navigator rate; DONE when its job is finished
    wants_flight(state) -> bool   whether the motors should start from the ground for it now
    landing, taking_off -> bool   whether it is bringing the vehicle down to land, or up from it
    on_touchdown()                the commander detected a landing while it was flying
    change_speed(t, kind, v_m_s) -> str | None
                                  DO_CHANGE_SPEED: fly on with this speed (SpeedKind) at v_m_s
                                  (None: the behaviour's default); a leg in progress is re-planned
                                  from the reference now, continuous in position and velocity.
                                  None if applied, else why not
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum

from flightstack.control.cascade import Reference
from flightstack.inputs import VehicleState
from flightstack.params import ParamRegistry
from flightstack.trajectory import Hold, Leg, leg_speed

Vec3 = tuple[float, float, float]


class Status(Enum):
    RUNNING = "running"
    DONE = "done"


class SpeedKind(Enum):
    """MAV_CMD_DO_CHANGE_SPEED param1 (MAVLink SPEED_TYPE)."""
    AIRSPEED = 0          # no wind estimate here: flown as ground speed, as PX4's multicopters do
    GROUNDSPEED = 1
    CLIMB = 2
    DESCENT = 3


@dataclass(frozen=True)
class Speeds:
    """What auto-mode legs are planned with (m/s): horizontal cruise, climb and descent rates."""
    xy_m_s: float
    up_m_s: float
    down_m_s: float

    PARAMS = {SpeedKind.AIRSPEED: "MPC_XY_CRUISE", SpeedKind.GROUNDSPEED: "MPC_XY_CRUISE",
              SpeedKind.CLIMB: "MPC_Z_VEL_MAX_UP", SpeedKind.DESCENT: "MPC_Z_VEL_MAX_DN"}
    _FIELDS = {SpeedKind.AIRSPEED: "xy_m_s", SpeedKind.GROUNDSPEED: "xy_m_s", SpeedKind.CLIMB: "up_m_s",
               SpeedKind.DESCENT: "down_m_s"}

    @classmethod
    def of(cls, p: ParamRegistry) -> "Speeds":
        """The parameters' values (the vehicle's defaults)."""
        return cls(p.get("MPC_XY_CRUISE"), p.get("MPC_Z_VEL_MAX_UP"), p.get("MPC_Z_VEL_MAX_DN"))

    def changed(self, kind: SpeedKind, v_m_s: float | None, p: ParamRegistry) -> "Speeds":
        """With one speed changed (None: back to its parameter)."""
        return replace(self, **{self._FIELDS[kind]: p.get(self.PARAMS[kind]) if v_m_s is None else v_m_s})

    def along(self, p0: Vec3, p1: Vec3) -> float:
        """Cruise speed of a straight leg p0 -> p1 within these limits."""
        return leg_speed(p0, p1, self.xy_m_s, self.up_m_s, self.down_m_s)


class Behaviour:
    """The base: follow `traj` at heading `yaw` (rad, ENU) and never finish."""
    name = "idle"
    traj = None
    yaw = 0.0

    def reference(self, t: float) -> Reference:
        s = self.traj.sample(t)
        return Reference(s.pos, s.vel, s.acc, self.yaw, 0.0)

    def update(self, t: float, state: VehicleState) -> Status:
        return Status.RUNNING

    def wants_flight(self, state: VehicleState) -> bool:
        return False

    @property
    def landing(self) -> bool:
        return False

    @property
    def taking_off(self) -> bool:
        return False

    def on_touchdown(self) -> None:
        pass

    def change_speed(self, t: float, kind: SpeedKind, v_m_s: float | None) -> str | None:
        return f"{self.name} has no leg to fly at another speed"


def stopping_point(state: VehicleState, a_max: float) -> Vec3:
    """Where the vehicle stops if it brakes now at a_max (m/s^2)."""
    p, v = state.pos_enu_m, state.vel_enu_m_s
    k = 1.0 / (2.0 * a_max)
    return (p[0] + v[0] * abs(v[0]) * k, p[1] + v[1] * abs(v[1]) * k, p[2] + v[2] * abs(v[2]) * k)


class HoldBehaviour(Behaviour):
    """Hold a point: where the vehicle stops if none is given, else fly there first."""
    name = "hold"

    def __init__(self, t: float, state: VehicleState, p: ParamRegistry, target: Vec3 | None = None,
                 yaw: float | None = None, speeds: Speeds | None = None):
        self.p = p
        self.yaw = state.att_rad[2] if yaw is None else yaw
        if target is None:
            self.traj = Hold(stopping_point(state, p.get("MPC_ACC_HOR")))
        else:
            v = (speeds or Speeds.of(p)).along(state.pos_enu_m, target)
            self.traj = Leg(state.pos_enu_m, target, t, v, p.get("MPC_ACC_HOR"))
        self.speeds = speeds or Speeds.of(p)

    def change_speed(self, t: float, kind: SpeedKind, v_m_s: float | None) -> str | None:
        """A reposition's leg flies on at the new speed (a hold point has none to change)."""
        self.speeds = self.speeds.changed(kind, v_m_s, self.p)
        self.traj = self.traj.replanned(t, self.speeds.along(self.traj.sample(t).pos, self.traj.end))
        return None

    @property
    def target(self) -> Vec3:
        return self.traj.end


class TakeoffBehaviour(Behaviour):
    """Climb vertically to `alt_m` above the ground (home altitude) at MPC_TKO_SPEED."""
    name = "takeoff"

    def __init__(self, t: float, state: VehicleState, p: ParamRegistry, ground_z: float, alt_m: float):
        x, y, z = state.pos_enu_m
        self.yaw = state.att_rad[2]
        self.target = (x, y, ground_z + alt_m)
        self.traj = Leg((x, y, z), self.target, t, p.get("MPC_TKO_SPEED"), p.get("MPC_ACC_VERT"))

    def update(self, t: float, state: VehicleState) -> Status:
        if self.traj.done(t) and abs(state.pos_enu_m[2] - self.target[2]) < 0.15:
            return Status.DONE
        return Status.RUNNING

    def wants_flight(self, state: VehicleState) -> bool:
        return True

    @property
    def taking_off(self) -> bool:
        return True

    def change_speed(self, t: float, kind: SpeedKind, v_m_s: float | None) -> str | None:
        return "the takeoff climbs at MPC_TKO_SPEED"


class LandBehaviour(Behaviour):
    """Descend at MPC_Z_VEL_MAX_DN, then at MPC_LAND_SPEED below MPC_LAND_ALT1, over the point
    where landing began (or `at`). The reference continues 1 m below the ground, so the vehicle
    settles on it; the commander's land detector ends the behaviour."""
    name = "land"

    def __init__(self, t: float, state: VehicleState, p: ParamRegistry, ground_z: float,
                 at: Vec3 | None = None):
        x, y, z = state.pos_enu_m if at is None else (at[0], at[1], state.pos_enu_m[2])
        self.yaw = state.att_rad[2]
        slow_z = ground_z + p.get("MPC_LAND_ALT1")
        below = ground_z - 1.0
        a = p.get("MPC_ACC_VERT")
        self.legs = []
        start = (x, y, z)
        if z > slow_z:
            self.legs.append(Leg(start, (x, y, slow_z), t, p.get("MPC_Z_VEL_MAX_DN"), a))
            start = (x, y, slow_z)
            t = t + self.legs[-1].duration
        self.legs.append(Leg(start, (x, y, below), t, p.get("MPC_LAND_SPEED"), a))
        self.traj = self.legs[0]

    @property
    def landing(self) -> bool:
        return True

    def change_speed(self, t: float, kind: SpeedKind, v_m_s: float | None) -> str | None:
        return "the landing descends at MPC_Z_VEL_MAX_DN and MPC_LAND_SPEED"

    def reference(self, t: float) -> Reference:
        traj = self.legs[0] if not self.legs[0].done(t) else self.legs[-1]
        s = traj.sample(t)
        return Reference(s.pos, s.vel, s.acc, self.yaw, 0.0)


class RtlBehaviour(Behaviour):
    """Return: climb to RTL_RETURN_ALT (if lower), fly home at cruise speed, land there."""
    name = "rtl"

    def __init__(self, t: float, state: VehicleState, p: ParamRegistry, home: Vec3,
                 speeds: Speeds | None = None):
        self.p = p
        self.home = home
        self.yaw = state.att_rad[2]
        x, y, z = state.pos_enu_m
        ret_z = max(z, home[2] + p.get("RTL_RETURN_ALT"))
        self.land: LandBehaviour | None = None      # set once over home: the last phase
        if math.hypot(x - home[0], y - home[1]) < 1.0:
            self.land = LandBehaviour(t, state, p, home[2], at=home)
            self.traj = None
            return
        speeds = self.speeds = speeds or Speeds.of(p)
        a = p.get("MPC_ACC_VERT")
        self.climb = Leg((x, y, z), (x, y, ret_z), t, speeds.up_m_s, a)
        self._plan_back(speeds.xy_m_s)
        self.traj = self.climb

    def _plan_back(self, v_xy: float) -> None:
        """The leg home, from where and when the climb ends."""
        x, y, ret_z = self.climb.end
        self.back = Leg((x, y, ret_z), (self.home[0], self.home[1], ret_z), self.climb.t0 + self.climb.duration,
                        v_xy, self.p.get("MPC_ACC_HOR"))

    def change_speed(self, t: float, kind: SpeedKind, v_m_s: float | None) -> str | None:
        if self.land is not None:
            return "the return is landing"
        speeds = self.speeds = self.speeds.changed(kind, v_m_s, self.p)
        if not self.climb.done(t):
            self.climb = self.climb.replanned(t, speeds.up_m_s)
            self._plan_back(speeds.xy_m_s)
        else:
            self.back = self.back.replanned(t, speeds.xy_m_s)
        return None

    def reference(self, t: float) -> Reference:
        if self.land is not None:
            return self.land.reference(t)
        traj = self.climb if not self.climb.done(t) else self.back
        s = traj.sample(t)
        return Reference(s.pos, s.vel, s.acc, self.yaw, 0.0)

    @property
    def landing(self) -> bool:
        return self.land is not None

    def update(self, t: float, state: VehicleState) -> Status:
        if self.land is None and self.back.done(t):
            self.land = LandBehaviour(t, state, self.p, self.home[2], at=self.home)
        return Status.RUNNING


class GroundIdle(Behaviour):
    """Armed on the ground with nothing to fly: motors at idle."""
    name = "idle"

    def __init__(self, state: VehicleState):
        self.yaw = state.att_rad[2]
        self.traj = Hold(state.pos_enu_m)
