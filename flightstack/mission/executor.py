"""The mission executor: turns mission items into the reference the controller tracks, in one
of three ways set by MIS_TRAJ (ARCHITECTURE.md, "Missions"):

  0 waypoints     fly to each item on a straight leg at cruise speed, accept within param2
                  (NAV_ACC_RAD when 0), hold param1 seconds, continue;
  1 timed-step    item k is the setpoint from t_k to t_k + hold_k (t_k = sum of the holds
                  before it): a step reference;
  2 timed-spline  a cubic spline through the items at those times, its velocity and
                  acceleration fed forward.

In the timed modes, leading NAV_TAKEOFF items fly first, the vehicle then flies to the first
timed item, and the clock starts when it is there (or at MIS_START_T, if later). The timed run
is the following stretch of NAV_WAYPOINT / NAV_LOITER_TIME items; items after it (land,
return) fly as waypoints. Pure: time and state come in as arguments. World ENU inside.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from quadcommon.frames import ned_to_enu, yaw_ned_to_enu
from quadcommon.geodesy import Home
from quadcommon import mission as mi
from flightstack.control.cascade import Reference
from flightstack.inputs import VehicleState
from flightstack.mission.spline import TimedSpline
from flightstack.navigator import Behaviour, LandBehaviour, RtlBehaviour, TakeoffBehaviour
from flightstack.params import ParamRegistry
from flightstack.trajectory import Hold, Leg, leg_speed

Vec3 = tuple[float, float, float]
SETTLE_RADIUS_M = 0.1        # the first timed item counts as reached within this


@dataclass
class Target:
    seq: int
    command: int
    pos_enu_m: Vec3 | None      # None: where the vehicle is (land here)
    hold_s: float
    accept_m: float
    yaw_rad: float | None       # ENU
    speed: float | None = None  # DO_CHANGE_SPEED


def to_targets(items, geo_home: Home, home_enu: Vec3) -> list[Target]:
    """Local ENU targets of the mission items (frames converted once, at mission start)."""
    out = []
    home_amsl = geo_home.alt_m + home_enu[2]
    for seq, it in enumerate(items):
        yaw = None if math.isnan(it.param4) else yaw_ned_to_enu(math.radians(it.param4))
        if it.command == mi.DO_CHANGE_SPEED:
            out.append(Target(seq, it.command, None, 0.0, 0.0, None, speed=it.param2))
            continue
        if it.command == mi.NAV_RETURN_TO_LAUNCH:
            out.append(Target(seq, it.command, None, 0.0, 0.0, None))
            continue
        pos: Vec3 | None
        if it.frame == mi.FRAME_LOCAL_NED:
            pos = None if math.isnan(it.x) or math.isnan(it.y) else ned_to_enu((it.x, it.y, it.z))
        elif math.isnan(it.x) or math.isnan(it.y) or (it.command == mi.NAV_LAND and it.x == 0.0 and it.y == 0.0):
            # NaN (float items) or 0, 0 (MISSION_ITEM_INT cannot carry NaN): land where you are
            pos = None
        else:
            alt = it.z + home_amsl if it.frame in mi.RELATIVE_ALT_FRAMES else it.z
            if math.isnan(alt):
                alt = home_amsl
            pos = ned_to_enu(geo_home.to_local(it.x, it.y, alt))
        hold = it.param1 if it.command in (mi.NAV_WAYPOINT, mi.NAV_LOITER_TIME) else 0.0
        accept = it.param2 if it.command == mi.NAV_WAYPOINT else 0.0
        out.append(Target(seq, it.command, pos, hold, accept, yaw))
    return out


class MissionBehaviour(Behaviour):
    """Flies a mission from item `start_seq`. The mission manager reads `current`, `reached`
    (new reached items since it last looked) and `complete`."""
    name = "mission"
    wants_flight = True

    def __init__(self, t: float, state: VehicleState, p: ParamRegistry, targets: list[Target],
                 start_seq: int, trajectory: int, ground_z: float, home: Vec3):
        self.p = p
        self.targets = targets
        self.trajectory = trajectory
        self.ground_z = ground_z
        self.home = home
        self.yaw = state.att_rad[2]
        self.cruise = p.get("MPC_XY_CRUISE")
        self.reached: list[int] = []
        self.complete = False
        self.current = start_seq
        self.inner: Behaviour | None = None    # takeoff / land / return, when one is running
        self.traj = Hold(state.pos_enu_m)
        self.phase = "next"
        self.hold_until = 0.0
        self.timed = None                      # (first index, last index) of the timed run
        self.spline: TimedSpline | None = None
        self.times: list[float] = []
        self.t0 = None
        self.on_ground = state.pos_enu_m[2] - ground_z < 0.3
        self._last_ref: Vec3 | None = None
        if trajectory in (1, 2):
            self.timed = self._timed_run(start_seq)
        self._advance(t, state, start_seq)

    # -- planning ------------------------------------------------------------------------
    def _timed_run(self, start: int):
        i = start
        while i < len(self.targets) and self.targets[i].command == mi.NAV_TAKEOFF:
            i += 1
        j = i
        while j < len(self.targets) and self.targets[j].command in (mi.NAV_WAYPOINT, mi.NAV_LOITER_TIME,
                                                                     mi.DO_CHANGE_SPEED):
            j += 1
        run = [k for k in range(i, j) if self.targets[k].command != mi.DO_CHANGE_SPEED
               and self.targets[k].pos_enu_m is not None]
        return (run[0], run[-1], run) if run else None

    def _mark(self, seq: int) -> None:
        self.reached.append(seq)

    def _advance(self, t: float, state: VehicleState, seq: int) -> None:
        """Start item `seq` (or finish)."""
        self.inner = None
        while seq < len(self.targets) and self.targets[seq].command == mi.DO_CHANGE_SPEED:
            self.cruise = self.targets[seq].speed
            self._mark(seq)
            seq += 1
        self.current = seq
        if seq >= len(self.targets):
            self.complete = True
            self.traj = Hold(self._ref_pos(t, state))
            self.phase = "done"
            return
        tg = self.targets[seq]
        if tg.yaw_rad is not None:
            self.yaw = tg.yaw_rad
        here = self._ref_pos(t, state)
        if tg.command == mi.NAV_TAKEOFF:
            alt = (tg.pos_enu_m[2] if tg.pos_enu_m is not None else self.ground_z + self.p.get("MIS_TAKEOFF_ALT")) - self.ground_z
            self.inner = TakeoffBehaviour(t, state, self.p, self.ground_z, max(alt, 0.5))
            self.phase = "takeoff"
        elif tg.command == mi.NAV_LAND:
            if tg.pos_enu_m is not None and math.hypot(tg.pos_enu_m[0] - here[0], tg.pos_enu_m[1] - here[1]) > 0.5:
                self._leg(t, here, (tg.pos_enu_m[0], tg.pos_enu_m[1], here[2]))
                self.phase = "to-land"
            else:
                self.inner = LandBehaviour(t, state, self.p, self.ground_z)
                self.phase = "land"
        elif tg.command == mi.NAV_RETURN_TO_LAUNCH:
            self.inner = RtlBehaviour(t, state, self.p, self.home)
            self.phase = "rtl"
        elif self.timed is not None and seq == self.timed[0]:
            self._fly_to_first_timed(t, state, here, tg)
        else:
            if self.on_ground and tg.pos_enu_m is not None:
                # PX4 inserts a takeoff when a mission starts on the ground without one
                alt = max(tg.pos_enu_m[2] - self.ground_z, self.p.get("MIS_TAKEOFF_ALT"))
                self.inner = TakeoffBehaviour(t, state, self.p, self.ground_z, alt)
                self.phase = "auto-takeoff"
                return
            self._leg(t, here, tg.pos_enu_m if tg.pos_enu_m is not None else here)
            self.phase = "leg"

    def _fly_to_first_timed(self, t, state, here, tg) -> None:
        if self.on_ground:
            alt = max(tg.pos_enu_m[2] - self.ground_z, self.p.get("MIS_TAKEOFF_ALT"))
            self.inner = TakeoffBehaviour(t, state, self.p, self.ground_z, alt)
            self.phase = "auto-takeoff"
            return
        self._leg(t, here, tg.pos_enu_m)
        self.phase = "to-timed"

    def _leg(self, t: float, a: Vec3, b: Vec3) -> None:
        v = leg_speed(a, b, self.cruise, self.p.get("MPC_Z_VEL_MAX_UP"), self.p.get("MPC_Z_VEL_MAX_DN"))
        self.traj = Leg(a, b, t, v, self.p.get("MPC_ACC_HOR"))

    def _ref_pos(self, t: float, state: VehicleState) -> Vec3:
        """Where the next leg starts: the reference last handed out, so the reference stays
        continuous from one item to the next (the vehicle's position before any was)."""
        return self._last_ref if self._last_ref is not None else state.pos_enu_m

    def _start_timed(self, t: float) -> None:
        first, last, run = self.timed
        t0 = max(t, self.p.get("MIS_START_T"))
        self.t0 = t0
        times, pts = [], []
        acc = t0
        for k in run:
            times.append(acc)
            pts.append(self.targets[k].pos_enu_m)
            acc += self.targets[k].hold_s
        self.times = times
        self.run = run
        self.t_end = acc
        if self.trajectory == 2 and len(run) >= 2:
            self.spline = TimedSpline(times, pts)
        self.phase = "timed"
        self.next_timed = 0

    # -- the per-tick reference and the periodic update ----------------------------------
    def reference(self, t: float) -> Reference:
        ref = self._reference(t)
        self._last_ref = ref.pos_enu_m
        return ref

    def _reference(self, t: float) -> Reference:
        if self.inner is not None:
            return self.inner.reference(t)
        if self.phase == "timed" and t >= self.t0:
            if self.spline is not None:
                p, v, a = self.spline.sample(t)
                return Reference(p, v, a, self.yaw, 0.0)
            k = self._timed_index(t)
            return Reference(self.targets[self.run[k]].pos_enu_m, yaw_rad=self.yaw)
        s = self.traj.sample(t)
        return Reference(s.pos, s.vel, s.acc, self.yaw, 0.0)

    def _timed_index(self, t: float) -> int:
        k = 0
        for i, ti in enumerate(self.times):
            if t >= ti:
                k = i
        return k

    def update(self, t: float, state: VehicleState) -> str | None:
        if self.complete:
            return "done"
        if self.inner is not None:
            status = self.inner.update(t, state)
            if status == "done":                 # a takeoff finished
                self.on_ground = False
                if self.phase == "takeoff":
                    self._mark(self.current)
                    self._advance(t, state, self.current + 1)
                else:                            # auto-takeoff before the current item
                    self._advance(t, state, self.current)
            return None
        tg = self.targets[self.current]
        if self.phase == "leg":
            radius = tg.accept_m if tg.accept_m > 0.0 else self.p.get("NAV_ACC_RAD")
            if self.traj.done(t) and _dist(state.pos_enu_m, tg.pos_enu_m) <= radius:
                self._mark(self.current)
                self.phase = "hold"
                self.hold_until = t + tg.hold_s
                self.traj = Hold(tg.pos_enu_m)
        elif self.phase == "hold":
            if t >= self.hold_until:
                self._advance(t, state, self.current + 1)
        elif self.phase == "to-land":
            if self.traj.done(t):
                self.inner = LandBehaviour(t, state, self.p, self.ground_z)
                self.phase = "land"
        elif self.phase == "to-timed":
            if self.traj.done(t) and _dist(state.pos_enu_m, tg.pos_enu_m) <= max(SETTLE_RADIUS_M, tg.accept_m):
                self.traj = Hold(tg.pos_enu_m)
                self._start_timed(t)
        elif self.phase == "timed":
            if t >= self.t0:
                while self.next_timed < len(self.times) and t >= self.times[self.next_timed]:
                    seq = self.run[self.next_timed]
                    # DO_CHANGE_SPEED items inside the run count as reached on the way
                    for s in range(self.current, seq):
                        if s not in self.reached:
                            self._mark(s)
                    self.current = seq
                    self._mark(seq)
                    self.next_timed += 1
                if t >= self.t_end:
                    last = self.run[-1]
                    self.traj = Hold(self.targets[last].pos_enu_m)
                    self._advance(t, state, last + 1)
        return None

    def on_touchdown(self) -> None:
        """The commander detected landing during a land or return item: it is reached, and the
        mission ends with it."""
        if self.current < len(self.targets) and self.targets[self.current].command in (
                mi.NAV_LAND, mi.NAV_RETURN_TO_LAUNCH):
            self._mark(self.current)
        self.complete = True


def _dist(a: Vec3, b: Vec3) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)
