"""The vehicle's mission: its items, the current item and the mission state, and the MISSION
mode provider. Pure: the MAVLink edge (flightstack/mavlink/mission.py) only moves items in and
out of it and turns the events it returns into MISSION_CURRENT and MISSION_ITEM_REACHED.

Every change returns typed events (flightstack.events): `ItemReached` for each item reached,
`MissionProgress` whenever the current item, the item count or the state changed.
"""
from __future__ import annotations

import math

from quadcommon import mission as mi
from quadcommon.geodesy import Home
from flightstack.events import ACCEPTED, ItemReached, MissionProgress, MissionState, Reply, Result
from flightstack.inputs import VehicleState
from flightstack.mission.executor import MissionBehaviour, to_targets
from flightstack.params import ParamRegistry

LIMIT = mi.MAX_ITEMS          # items the vehicle holds (uploads and mission files alike)


class MissionStore:
    def __init__(self, params: ParamRegistry, geo_home: Home):
        self.params = params
        self.geo_home = geo_home
        self.items: tuple = ()
        self.current = 0
        self.state = MissionState.NO_MISSION
        self.version = 0
        self.replaced = False         # the items changed while a mission flew (a failsafe fact)
        self.running: MissionBehaviour | None = None

    @property
    def total(self) -> int:
        return len(self.items)

    def _progress(self) -> MissionProgress:
        return MissionProgress(self.current, self.total, self.state)

    # -- changes ---------------------------------------------------------------------------
    def commit(self, items) -> list:
        """Replace the mission (an upload completed, a clear, a mission file)."""
        items = tuple(items)
        if len(items) > LIMIT:
            raise ValueError(f"a mission holds at most {LIMIT} items, got {len(items)}")
        self.replaced = self.running is not None and self.state is MissionState.ACTIVE
        self.items = items
        self.current = 0
        self.version += 1
        self.running = None
        self.state = MissionState.NOT_STARTED if items else MissionState.NO_MISSION
        return [self._progress()]

    def take_replaced(self) -> bool:
        r, self.replaced = self.replaced, False
        return r

    def prepare_start(self, first) -> Reply:
        """MAV_CMD_MISSION_START's param1 (first item; NaN or negative: the current one, or 0
        after a completed mission). The commander then switches to MISSION."""
        if not self.items:
            return Reply(Result.DENIED, "Mission start denied! No valid mission")
        given = first is not None and math.isfinite(first) and first >= 0
        if given:
            if int(first) >= len(self.items):
                return Reply(Result.DENIED, f"Mission start denied: no item {int(first)}")
            self.current = int(first)
        elif self.state is MissionState.COMPLETE:
            self.current = 0
        return ACCEPTED

    def set_current(self, seq) -> tuple[Reply, list]:
        if seq is None or not math.isfinite(seq) or not 0 <= int(seq) < len(self.items):
            return Reply(Result.DENIED, f"Set current mission item denied: no item {seq}"), []
        self.current = int(seq)
        if self.state is MissionState.COMPLETE:
            self.state = MissionState.NOT_STARTED
        return ACCEPTED, [self._progress()]

    # -- the mode provider -------------------------------------------------------------------
    def available(self) -> str | None:
        return None if self.items else "no mission"

    def behaviour(self, t: float, state: VehicleState, home_enu, ground_z: float) -> MissionBehaviour:
        """Fly the mission from the current item (MIS_TRAJ and MIS_START_T are read now)."""
        if self.current >= len(self.items):
            self.current = 0
        targets = to_targets(self.items, self.geo_home, home_enu)
        b = MissionBehaviour(t, state, self.params, targets, self.current,
                             int(self.params.get("MIS_TRAJ")), ground_z, home_enu)
        self.running = b
        self.state = MissionState.ACTIVE
        self.replaced = False
        return b

    # -- progress ----------------------------------------------------------------------------
    def progress(self, in_mission_mode: bool) -> list:
        """What the executor did since the last call: reached items, the current item, the end.
        `in_mission_mode`: whether the commander is flying it (else it is paused)."""
        b = self.running
        if b is None:
            return []
        events: list = [ItemReached(seq) for seq in b.take_reached()]
        changed = False
        if b.current != self.current and b.current < len(self.items):
            self.current = b.current
            changed = True
        if b.complete:
            state = MissionState.COMPLETE
        else:
            state = MissionState.ACTIVE if in_mission_mode else MissionState.PAUSED
        if state is not self.state:
            self.state = state
            changed = True
        if changed:
            events.append(self._progress())
        return events
