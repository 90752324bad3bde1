"""Offboard control: setpoints streamed by a companion computer or script
(SET_POSITION_TARGET_LOCAL_NED), tracked by the cascade while they keep coming.

The store keeps the newest setpoint with the wall time it arrived (freshness is a process-edge
fact: a client streaming at 20 Hz of wall time must not look stale at --speed max). The
behaviour turns it into a reference in simulated time: position (if given), advanced by the
velocity (if given) since the setpoint arrived, with acceleration and yaw feed-forward.
"""
from __future__ import annotations

from dataclasses import dataclass

from flightstack.commander import ModeProvider
from flightstack.control.cascade import Reference
from flightstack.navigator import Behaviour

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Setpoint:
    """World ENU, after the edge converted it from NED. None: the field was masked out."""
    pos_enu_m: Vec3 | None
    vel_enu_m_s: Vec3 | None
    acc_enu_m_s2: Vec3 | None
    yaw_rad: float | None          # ENU
    yaw_rate_rad_s: float | None   # ENU (counter-clockwise)


class OffboardStore(ModeProvider):
    def __init__(self, params):
        self.params = params
        self.setpoint: Setpoint | None = None
        self.wall = -1e9           # wall time of the newest setpoint
        self.sim_t = 0.0           # simulated time it arrived at
        self.count = 0
        self.fresh = False         # set by the process edge from wall time

    def accept(self, sp: Setpoint, wall_now: float, sim_t: float) -> None:
        self.setpoint = sp
        self.wall = wall_now
        self.sim_t = sim_t
        self.count += 1

    def update_fresh(self, wall_now: float) -> bool:
        self.fresh = self.setpoint is not None and wall_now - self.wall <= self.params.get("COM_OF_LOSS_T")
        return self.fresh

    # -- ModeProvider --------------------------------------------------------------------
    def available(self) -> str | None:
        return None if self.fresh else "no fresh offboard setpoints (stream SET_POSITION_TARGET_LOCAL_NED first)"

    def behaviour(self, t: float, state) -> "OffboardBehaviour":
        return OffboardBehaviour(self, t, state)


class OffboardBehaviour(Behaviour):
    name = "offboard"

    def __init__(self, store: OffboardStore, t: float, state):
        self.store = store
        self.yaw = state.att_rad[2]
        self.anchor = state.pos_enu_m            # where velocity-only control integrates from
        self.anchor_t = t
        self._last = state.pos_enu_m             # the reference last handed out
        self._seen = store.count
        sp = store.setpoint
        self.wants_flight = sp is not None and (
            (sp.pos_enu_m is not None and sp.pos_enu_m[2] > state.pos_enu_m[2] + 0.2) or (sp.vel_enu_m_s is not None and sp.vel_enu_m_s[2] > 0.05))

    def reference(self, t: float) -> Reference:
        st = self.store
        sp = st.setpoint
        if sp is None:
            return Reference(self.anchor, yaw_rad=self.yaw)
        if st.count != self._seen:         # a new setpoint: velocity-only control starts here
            self._seen = st.count
            self.anchor = self._last
            self.anchor_t = t
        v = sp.vel_enu_m_s or (0.0, 0.0, 0.0)
        a = sp.acc_enu_m_s2 or (0.0, 0.0, 0.0)
        if sp.pos_enu_m is not None:
            dt = max(0.0, min(t - st.sim_t, 1.0))
            p = (sp.pos_enu_m[0] + v[0] * dt, sp.pos_enu_m[1] + v[1] * dt, sp.pos_enu_m[2] + v[2] * dt)
        else:
            dt = t - self.anchor_t
            p = (self.anchor[0] + v[0] * dt, self.anchor[1] + v[1] * dt, self.anchor[2] + v[2] * dt)
        if sp.yaw_rad is not None:
            self.yaw = sp.yaw_rad
        self._last = p
        return Reference(p, v, a, self.yaw, sp.yaw_rate_rad_s or 0.0)
