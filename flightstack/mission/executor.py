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

import bisect
import math
from dataclasses import dataclass, field
from enum import Enum

from quadcommon.frames import ned_to_enu, yaw_ned_to_enu
from quadcommon.geodesy import Home
from quadcommon import mission as mi
from flightstack.control.cascade import Reference
from flightstack.inputs import VehicleState
from flightstack.mission.spline import TimedSpline
from flightstack.navigator import (Behaviour, LandBehaviour, RtlBehaviour, SpeedKind, Speeds, Status,
                                   TakeoffBehaviour)
from flightstack.params import ParamRegistry
from flightstack.trajectory import Hold, Leg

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
    speed: float | None = None  # DO_CHANGE_SPEED: m/s (param2) ...
    speed_kind: SpeedKind = SpeedKind.GROUNDSPEED   # ... of this kind (param1)


def to_targets(items, geo_home: Home, home_enu: Vec3) -> list[Target]:
    """Local ENU targets of the mission items (frames converted once, at mission start)."""
    out = []
    home_amsl = geo_home.alt_m + home_enu[2]
    for seq, it in enumerate(items):
        yaw = None if math.isnan(it.param4) else yaw_ned_to_enu(math.radians(it.param4))
        if it.command == mi.DO_CHANGE_SPEED:
            kind = SpeedKind(int(it.param1)) if it.param1 in (0.0, 1.0, 2.0, 3.0) else SpeedKind.GROUNDSPEED
            out.append(Target(seq, it.command, None, 0.0, 0.0, None, speed=it.param2, speed_kind=kind))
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


class Phase(Enum):
    """Where the executor is within the current item."""
    TAKEOFF = "takeoff"            # a NAV_TAKEOFF item (the inner takeoff behaviour flies it)
    AUTO_TAKEOFF = "auto-takeoff"  # the takeoff PX4 inserts when a mission starts on the ground
    LEG = "leg"                    # flying to a waypoint
    HOLD = "hold"                  # at a waypoint, for its hold time
    TO_LAND = "to-land"            # flying to a land item's position
    LAND = "land"                  # landing (inner land behaviour)
    RTL = "rtl"                    # a return item (inner return behaviour)
    TO_TIMED = "to-timed"          # flying to the first item of a timed run
    TIMED = "timed"                # the timed run (steps or spline)
    DONE = "done"


_INNER = (Phase.TAKEOFF, Phase.AUTO_TAKEOFF, Phase.LAND, Phase.RTL)


@dataclass
class TimedRun:
    """The timed stretch of a mission: its item indices and, once started, their start times."""
    items: list[int]                 # indices of the timed position items, in order
    times: list[float] = field(default_factory=list)   # simulated start time of each
    t0: float = 0.0
    t_end: float = 0.0
    next_index: int = 0              # the next item whose start has not been reported yet
    spline: TimedSpline | None = None


class MissionBehaviour(Behaviour):
    """Flies a mission from item `start_seq`. The mission store reads `current`, takes
    `reached` (items reached since it last looked) and `complete`."""
    name = "mission"

    def __init__(self, t: float, state: VehicleState, p: ParamRegistry, targets: list[Target],
                 start_seq: int, trajectory: int, ground_z: float, home: Vec3):
        self.p = p
        self.targets = targets
        self.trajectory = trajectory
        self.ground_z = ground_z
        self.home = home
        self.yaw = state.att_rad[2]
        self.speeds = Speeds.of(p)          # DO_CHANGE_SPEED items and commands change them
        self.reached: list[int] = []
        self.complete = False
        self.current = start_seq
        self.inner: Behaviour | None = None    # takeoff / land / return, when one is running
        self.traj = Hold(state.pos_enu_m)
        self.phase = Phase.LEG
        self.hold_until = 0.0
        self.on_ground = state.pos_enu_m[2] - ground_z < 0.3
        self.timed = self._timed_run(start_seq) if trajectory in (1, 2) else None
        self._started = False
        self._advance(t, state, start_seq)
        self._started = True

    # -- planning ------------------------------------------------------------------------
    def _timed_run(self, start: int) -> TimedRun | None:
        i = start
        while i < len(self.targets) and self.targets[i].command == mi.NAV_TAKEOFF:
            i += 1
        j = i
        while j < len(self.targets) and self.targets[j].command in (mi.NAV_WAYPOINT, mi.NAV_LOITER_TIME,
                                                                     mi.DO_CHANGE_SPEED):
            j += 1
        run = [k for k in range(i, j) if self.targets[k].command != mi.DO_CHANGE_SPEED
               and self.targets[k].pos_enu_m is not None]
        return TimedRun(run) if run else None

    def _mark(self, seq: int) -> None:
        self.reached.append(seq)

    def take_reached(self) -> list[int]:
        out, self.reached = self.reached, []
        return out

    def _here(self, t: float, state: VehicleState) -> Vec3:
        """Where the next leg starts: the reference in force now, so the reference stays
        continuous from one item to the next (the vehicle's position before any was)."""
        return self._reference(t).pos_enu_m if self._started else state.pos_enu_m

    def _advance(self, t: float, state: VehicleState, seq: int) -> None:
        """Start item `seq` (or finish)."""
        here = self._here(t, state)
        self.inner = None
        while seq < len(self.targets) and self.targets[seq].command == mi.DO_CHANGE_SPEED:
            self.speeds = self.speeds.changed(self.targets[seq].speed_kind, self.targets[seq].speed, self.p)
            self._mark(seq)
            seq += 1
        self.current = seq
        if seq >= len(self.targets):
            self.complete = True
            self.traj = Hold(here)
            self.phase = Phase.DONE
            return
        tg = self.targets[seq]
        if tg.yaw_rad is not None:
            self.yaw = tg.yaw_rad
        if tg.command == mi.NAV_TAKEOFF:
            alt = (tg.pos_enu_m[2] if tg.pos_enu_m is not None else self.ground_z + self.p.get("MIS_TAKEOFF_ALT")) - self.ground_z
            self._inner(Phase.TAKEOFF, TakeoffBehaviour(t, state, self.p, self.ground_z, max(alt, 0.5)))
        elif tg.command == mi.NAV_LAND:
            if tg.pos_enu_m is not None and math.hypot(tg.pos_enu_m[0] - here[0], tg.pos_enu_m[1] - here[1]) > 0.5:
                self._leg(t, here, (tg.pos_enu_m[0], tg.pos_enu_m[1], here[2]))
                self.phase = Phase.TO_LAND
            else:
                self._inner(Phase.LAND, LandBehaviour(t, state, self.p, self.ground_z))
        elif tg.command == mi.NAV_RETURN_TO_LAUNCH:
            self._inner(Phase.RTL, RtlBehaviour(t, state, self.p, self.home))
        elif self.on_ground and tg.pos_enu_m is not None:
            # PX4 inserts a takeoff when a mission starts on the ground without one
            alt = max(tg.pos_enu_m[2] - self.ground_z, self.p.get("MIS_TAKEOFF_ALT"))
            self._inner(Phase.AUTO_TAKEOFF, TakeoffBehaviour(t, state, self.p, self.ground_z, alt))
        else:
            self._leg(t, here, tg.pos_enu_m if tg.pos_enu_m is not None else here)
            first_timed = self.timed is not None and seq == self.timed.items[0]
            self.phase = Phase.TO_TIMED if first_timed else Phase.LEG

    def _inner(self, phase: Phase, b: Behaviour) -> None:
        self.inner = b
        self.phase = phase

    def _leg(self, t: float, a: Vec3, b: Vec3) -> None:
        self.traj = Leg(a, b, t, self.speeds.along(a, b), self.p.get("MPC_ACC_HOR"))

    def change_speed(self, t: float, kind: SpeedKind, v_m_s: float | None) -> str | None:
        """DO_CHANGE_SPEED as a command: the leg being flown goes on at the new speed from the
        reference now (continuous in position and velocity), and so do the later legs until a
        DO_CHANGE_SPEED item changes it (PX4's mission cruise speed). During a takeoff or a
        landing the speed is kept for the legs after it."""
        if self.phase is Phase.TIMED:
            return "a timed mission flies at the times of its items"
        if self.phase is Phase.RTL:
            why = self.inner.change_speed(t, kind, v_m_s)
            if why:
                return why
        self.speeds = self.speeds.changed(kind, v_m_s, self.p)
        if self.phase in (Phase.LEG, Phase.TO_LAND, Phase.TO_TIMED):
            self.traj = self.traj.replanned(t, self.speeds.along(self.traj.sample(t).pos, self.traj.end))
        return None

    def _start_timed(self, t: float) -> None:
        run = self.timed
        run.t0 = max(t, self.p.get("MIS_START_T"))
        acc = run.t0
        times, pts = [], []
        for k in run.items:
            times.append(acc)
            pts.append(self.targets[k].pos_enu_m)
            acc += self.targets[k].hold_s
        run.times = times
        run.t_end = acc
        if self.trajectory == 2 and len(run.items) >= 2:
            run.spline = TimedSpline(times, pts)
        self.phase = Phase.TIMED

    # -- the per-tick reference and the periodic update ----------------------------------
    def reference(self, t: float) -> Reference:
        return self._reference(t)

    def _reference(self, t: float) -> Reference:
        if self.inner is not None:
            return self.inner.reference(t)
        run = self.timed
        if self.phase is Phase.TIMED and t >= run.t0:
            if run.spline is not None:
                p, v, a = run.spline.sample(t)
                return Reference(p, v, a, self.yaw, 0.0)
            k = max(0, bisect.bisect_right(run.times, t) - 1)
            return Reference(self.targets[run.items[k]].pos_enu_m, yaw_rad=self.yaw)
        s = self.traj.sample(t)
        return Reference(s.pos, s.vel, s.acc, self.yaw, 0.0)

    def wants_flight(self, state: VehicleState) -> bool:
        return not self.complete

    @property
    def landing(self) -> bool:
        return self.inner is not None and self.inner.landing

    @property
    def taking_off(self) -> bool:
        return self.inner is not None and self.inner.taking_off

    def update(self, t: float, state: VehicleState) -> Status:
        if self.complete:
            return Status.DONE
        phase = self.phase
        if phase in _INNER:
            if self.inner.update(t, state) is Status.DONE:      # a takeoff finished
                self.on_ground = False
                if phase is Phase.TAKEOFF:
                    self._mark(self.current)
                    self._advance(t, state, self.current + 1)
                else:                                            # auto-takeoff before the current item
                    self._advance(t, state, self.current)
            return Status.RUNNING
        tg = self.targets[self.current]
        if phase is Phase.LEG:
            radius = tg.accept_m if tg.accept_m > 0.0 else self.p.get("NAV_ACC_RAD")
            if self.traj.done(t) and _dist(state.pos_enu_m, tg.pos_enu_m) <= radius:
                self._mark(self.current)
                self.phase = Phase.HOLD
                self.hold_until = t + tg.hold_s
                self.traj = Hold(tg.pos_enu_m)
        elif phase is Phase.HOLD:
            if t >= self.hold_until:
                self._advance(t, state, self.current + 1)
        elif phase is Phase.TO_LAND:
            if self.traj.done(t):
                self._inner(Phase.LAND, LandBehaviour(t, state, self.p, self.ground_z))
        elif phase is Phase.TO_TIMED:
            if self.traj.done(t) and _dist(state.pos_enu_m, tg.pos_enu_m) <= max(SETTLE_RADIUS_M, tg.accept_m):
                self.traj = Hold(tg.pos_enu_m)
                self._start_timed(t)
        elif phase is Phase.TIMED:
            self._timed_progress(t, state)
        return Status.RUNNING

    def _timed_progress(self, t: float, state: VehicleState) -> None:
        run = self.timed
        if t < run.t0:
            return
        while run.next_index < len(run.times) and t >= run.times[run.next_index]:
            seq = run.items[run.next_index]
            # DO_CHANGE_SPEED items inside the run count as reached on the way
            for s in range(self.current, seq):
                if s not in self.reached:
                    self._mark(s)
            self.current = seq
            self._mark(seq)
            run.next_index += 1
        if t >= run.t_end:
            last = run.items[-1]
            self._advance(t, state, last + 1)

    def on_touchdown(self) -> None:
        """The commander detected landing during a land or return item: it is reached, and the
        mission ends with it."""
        if self.current < len(self.targets) and self.targets[self.current].command in (
                mi.NAV_LAND, mi.NAV_RETURN_TO_LAUNCH):
            self._mark(self.current)
        self.complete = True
        self.phase = Phase.DONE


def _dist(a: Vec3, b: Vec3) -> float:
    return math.sqrt((a[0] - b[0]) ** 2 + (a[1] - b[1]) ** 2 + (a[2] - b[2]) ** 2)
