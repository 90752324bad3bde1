"""Orbit (MAV_CMD_DO_ORBIT): circle a point at a radius and speed, PX4's Orbit mode.

The vehicle flies a straight entry leg to the nearest point of the circle (from where it stops,
at cruise speed, ending at rest), then the circle: its arc length follows a speed profile
(trajectory.Profile) that accelerates tangentially to the orbit speed, and for an orbit of a
given angle brakes to rest at its end. The reference carries the circle's position, velocity
and acceleration (tangential plus centripetal, -v^2/r towards the centre) and the yaw asked for,
with its rate fed forward; it is a pure function of time, planned when the orbit starts.

Bounds (the edge's checks, `plan_orbit`): radius RADIUS_MIN_M .. RADIUS_MAX_M (PX4's
MC_ORBIT_RAD_MAX), speed up to SPEED_MAX_M_S, the centre within CENTRE_MAX_M of home and
ALT_MIN_M .. ALT_MAX_M above it. The speed is capped so that the centripetal acceleration
v^2/r stays within CENTRIPETAL_SHARE of MPC_ACC_HOR, which leaves the tangential ramp
(TANGENTIAL_SHARE of it) room: the total stays within MPC_ACC_HOR, far inside the tilt limit.

Directions: a positive MAVLink radius is clockwise seen from above, which in ENU (z up) is a
decreasing angle. World ENU, angles from east counter-clockwise, metres, seconds.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum

from quadcommon.frames import wrap_pi
from flightstack import limits
from flightstack.control.cascade import Reference
from flightstack.inputs import VehicleState
from flightstack.navigator import Behaviour, SpeedKind, Speeds, Status, stopping_point
from flightstack.params import ParamRegistry
from flightstack.trajectory import Leg, Profile

Vec3 = tuple[float, float, float]

DEFAULT_RADIUS_M = 10.0          # a new orbit with no radius (NaN)
DEFAULT_SPEED_M_S = 1.0          # ... with no speed (NaN): PX4's default orbit speed
RADIUS_MIN_M = 1.0
RADIUS_MAX_M = 1000.0            # PX4's MC_ORBIT_RAD_MAX default
SPEED_MAX_M_S = 10.0
CENTRE_MAX_M = 10_000.0          # horizontal distance of the centre from home
ALT_MIN_M = 1.0                  # orbit altitude above home
ALT_MAX_M = 500.0
ANGLE_MAX_RAD = 1000.0 * 2.0 * math.pi
TANGENTIAL_SHARE = 0.5           # of MPC_ACC_HOR, for speeding up and braking along the circle
CENTRIPETAL_SHARE = math.sqrt(1.0 - TANGENTIAL_SHARE ** 2)
SAME_CIRCLE_M = 0.01             # a new orbit this close to the one flown continues it


class OrbitYaw(Enum):
    """MAVLink ORBIT_YAW_BEHAVIOUR."""
    FRONT_TO_CENTER = 0
    HOLD_INITIAL_HEADING = 1
    UNCONTROLLED = 2
    FRONT_TANGENT = 3
    RC_CONTROLLED = 4
    UNCHANGED = 5


_REFUSED_YAW = {OrbitYaw.UNCONTROLLED: "yaw behaviour 2 (uncontrolled) is not supported: this vehicle always "
                                       "controls its heading (1 holds the initial one)",
                OrbitYaw.RC_CONTROLLED: "yaw behaviour 4 (RC controlled) is not supported: there is no manual "
                                        "control input"}


@dataclass(frozen=True)
class OrbitRequest:
    """DO_ORBIT after the edge decoded it (world ENU). None: not given (NaN / INT32_MAX)."""
    radius_m: float | None           # signed as MAVLink's: > 0 clockwise seen from above
    speed_m_s: float | None
    yaw: int | None                  # ORBIT_YAW_BEHAVIOUR
    angle_rad: float | None          # how far to orbit; 0: forever
    centre_xy: tuple[float, float] | None
    alt_z: float | None              # ENU z of the orbit


@dataclass(frozen=True)
class Orbit:
    """A checked orbit: what the behaviour flies."""
    centre: Vec3                     # ENU, z = the orbit's altitude
    radius_m: float                  # > 0
    clockwise: bool
    speed_m_s: float                 # after the centripetal cap
    yaw: OrbitYaw
    angle_rad: float                 # math.inf: forever
    initial_yaw_rad: float           # the heading when the orbit was commanded (ENU)

    @property
    def signed_radius_m(self) -> float:
        """MAVLink's convention (ORBIT_EXECUTION_STATUS): positive clockwise."""
        return self.radius_m if self.clockwise else -self.radius_m

    def same_circle(self, other: "Orbit") -> bool:
        return (math.dist(self.centre, other.centre) < SAME_CIRCLE_M
                and abs(self.radius_m - other.radius_m) < SAME_CIRCLE_M and self.clockwise == other.clockwise)


def speed_cap(radius_m: float, acc_hor: float) -> float:
    """The fastest orbit of this radius whose centripetal acceleration fits (m/s)."""
    return math.sqrt(CENTRIPETAL_SHARE * acc_hor * radius_m)


def plan_orbit(req: OrbitRequest, current: Orbit | None, state: VehicleState, home: Vec3,
               p: ParamRegistry) -> tuple[Orbit | None, str]:
    """(orbit, note) for a request, filling what it leaves out from the orbit being flown
    (`current`) or the defaults; (None, why) when it is refused. `note` says what was
    bounded (the speed capped for the radius), or is empty."""
    def finite(v):
        return v is not None and math.isfinite(v)

    # radius and direction
    if req.radius_m is None:
        r, cw = (current.radius_m, current.clockwise) if current else (DEFAULT_RADIUS_M, True)
    elif not finite(req.radius_m) or not RADIUS_MIN_M <= abs(req.radius_m) <= RADIUS_MAX_M:
        return None, f"radius {req.radius_m:g} m is out of range (|radius| in [{RADIUS_MIN_M:g}, {RADIUS_MAX_M:g}] m)"
    else:
        r, cw = abs(req.radius_m), req.radius_m > 0.0
    # speed
    if req.speed_m_s is None:
        v = current.speed_m_s if current else DEFAULT_SPEED_M_S
    elif not (finite(req.speed_m_s) and 0.0 < req.speed_m_s <= SPEED_MAX_M_S):
        return None, f"speed {req.speed_m_s:g} m/s is out of range (0, {SPEED_MAX_M_S:g}] m/s"
    else:
        v = req.speed_m_s
    # yaw behaviour
    if req.yaw is None or req.yaw == OrbitYaw.UNCHANGED.value:
        yaw = current.yaw if current else OrbitYaw.FRONT_TO_CENTER
    else:
        try:
            yaw = OrbitYaw(req.yaw)
        except ValueError:
            return None, f"yaw behaviour {req.yaw} is not an ORBIT_YAW_BEHAVIOUR"
        if yaw in _REFUSED_YAW:
            return None, _REFUSED_YAW[yaw]
    # how far
    if req.angle_rad is None:
        angle = current.angle_rad if current else math.inf
    elif not (finite(req.angle_rad) and 0.0 <= req.angle_rad <= ANGLE_MAX_RAD):
        return None, f"param4 {req.angle_rad:g} rad is out of range [0, {ANGLE_MAX_RAD:g}] (0: forever)"
    else:
        angle = req.angle_rad if req.angle_rad > 0.0 else math.inf
    # centre
    here = state.pos_enu_m
    if req.centre_xy is None:
        cx, cy = (current.centre[0], current.centre[1]) if current else (here[0], here[1])
    elif not (finite(req.centre_xy[0]) and finite(req.centre_xy[1])):
        return None, "the centre is not a finite position"
    else:
        cx, cy = req.centre_xy
    if req.alt_z is None:
        cz = current.centre[2] if current else here[2]
    elif not finite(req.alt_z):
        return None, "the altitude is not finite"
    else:
        cz = req.alt_z
    if math.hypot(cx - home[0], cy - home[1]) > CENTRE_MAX_M:
        return None, f"the centre is more than {CENTRE_MAX_M / 1000:g} km from home"
    ra = abs(r)
    if limits.local((cx, cy, cz)) or limits.local((abs(cx) + ra, abs(cy) + ra, cz)):
        return None, (f"the circle leaves the {limits.MAX_LOCAL_M / 1000:g} km box around the origin "
                      "(flightstack.limits)")
    if not ALT_MIN_M <= cz - home[2] <= ALT_MAX_M:
        return None, (f"altitude {cz - home[2]:.1f} m above home is out of range "
                      f"[{ALT_MIN_M:g}, {ALT_MAX_M:g}] m")
    note = ""
    cap = speed_cap(r, p.get("MPC_ACC_HOR"))
    if v > cap:
        note = f"Orbit speed limited to {cap:.2f} m/s for a {r:g} m radius (MPC_ACC_HOR)"
        v = cap
    initial = current.initial_yaw_rad if current else state.att_rad[2]
    return Orbit((cx, cy, cz), r, cw, v, yaw, angle, initial), note


class OrbitBehaviour(Behaviour):
    """Flies an `Orbit`. `previous`: the orbit behaviour in force when this one was commanded;
    on the same circle it goes on from where the reference is (speed changes bumplessly),
    otherwise it enters the circle anew."""
    name = "orbit"

    def __init__(self, t: float, state: VehicleState, p: ParamRegistry, orbit: Orbit,
                 previous: "OrbitBehaviour | None" = None):
        self.orbit = orbit
        self.p = p
        self.a_t = TANGENTIAL_SHARE * p.get("MPC_ACC_HOR")
        self.dir = -1.0 if orbit.clockwise else 1.0
        self.yaw = orbit.initial_yaw_rad
        cx, cy, cz = orbit.centre
        if previous is not None and previous.orbit.same_circle(orbit) and t >= previous.t_circle:
            # on the circle already: go on from the arc position and speed of the reference now
            s, sd, _ = previous._arc(t)
            self.theta0 = previous.theta0 + previous.dir * s / previous.orbit.radius_m
            self.entry = None
            self.t_circle = t
            self.arc = Profile(orbit.angle_rad * orbit.radius_m, orbit.speed_m_s, self.a_t, v0_m_s=sd)
            return
        start = stopping_point(state, p.get("MPC_ACC_HOR"))
        dx, dy = start[0] - cx, start[1] - cy
        self.theta0 = math.atan2(dy, dx) if math.hypot(dx, dy) > 0.01 else state.att_rad[2]
        r = orbit.radius_m
        entry = (cx + r * math.cos(self.theta0), cy + r * math.sin(self.theta0), cz)
        self.entry = Leg(start, entry, t, Speeds.of(p).along(start, entry), p.get("MPC_ACC_HOR"))
        self.t_circle = t + self.entry.duration
        self.arc = Profile(orbit.angle_rad * r, orbit.speed_m_s, self.a_t)

    def _arc(self, t: float) -> tuple[float, float, float]:
        return self.arc.along(t - self.t_circle)

    def _yaw(self, theta: float, theta_rate: float) -> tuple[float, float]:
        y = self.orbit.yaw
        if y is OrbitYaw.FRONT_TO_CENTER:
            return wrap_pi(theta + math.pi), theta_rate
        if y is OrbitYaw.FRONT_TANGENT:
            return wrap_pi(theta + self.dir * 0.5 * math.pi), theta_rate
        return self.orbit.initial_yaw_rad, 0.0

    def reference(self, t: float) -> Reference:
        if self.entry is not None and t < self.t_circle:
            s = self.entry.sample(t)
            return Reference(s.pos, s.vel, s.acc, self._yaw(self.theta0, 0.0)[0], 0.0)
        o = self.orbit
        r, d = o.radius_m, self.dir
        s, sd, sdd = self._arc(t)
        theta = self.theta0 + d * s / r
        c, sn = math.cos(theta), math.sin(theta)
        cx, cy, cz = o.centre
        w = d * sd / r                              # angular rate (rad/s, ENU)
        ac = sd * sd / r                            # centripetal, towards the centre
        yaw, yaw_rate = self._yaw(theta, w)
        return Reference((cx + r * c, cy + r * sn, cz), (-d * sd * sn, d * sd * c, 0.0),
                         (-d * sdd * sn - ac * c, d * sdd * c - ac * sn, 0.0), yaw, yaw_rate)

    def update(self, t: float, state: VehicleState) -> Status:
        return Status.DONE if t - self.t_circle >= self.arc.duration else Status.RUNNING

    def change_speed(self, t: float, kind: SpeedKind, v_m_s: float | None) -> str | None:
        """A ground or air speed changes the orbit's speed (within its cap; None: the default
        orbit speed), bumplessly."""
        if kind in (SpeedKind.CLIMB, SpeedKind.DESCENT):
            return "the orbit holds its altitude"
        v = DEFAULT_SPEED_M_S if v_m_s is None else v_m_s
        v = min(v, speed_cap(self.orbit.radius_m, self.p.get("MPC_ACC_HOR")))
        if self.entry is not None and t < self.t_circle:
            self.orbit = replace(self.orbit, speed_m_s=v)
            self.arc = Profile(self.orbit.angle_rad * self.orbit.radius_m, v, self.a_t)
            return None
        s, sd, _ = self._arc(t)
        self.theta0 += self.dir * s / self.orbit.radius_m
        self.t_circle = t
        self.entry = None
        done = self.arc.length - s
        self.orbit = replace(self.orbit, speed_m_s=v)
        self.arc = Profile(done, v, self.a_t, v0_m_s=sd)
        return None
