"""Typed results and events that cross from the flight core to the MAVLink edge."""
from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple


class Result(IntEnum):
    """MAV_RESULT values."""
    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5


class Severity(IntEnum):
    """MAV_SEVERITY values."""
    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class LandedState(IntEnum):
    """MAV_LANDED_STATE values."""
    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class Event(NamedTuple):
    """A message for the operator (STATUSTEXT)."""
    severity: Severity
    text: str


class Reply(NamedTuple):
    """Outcome of a command: the ACK result and, when refused, why."""
    result: Result
    reason: str = ""

    @property
    def ok(self) -> bool:
        return self.result == Result.ACCEPTED


ACCEPTED = Reply(Result.ACCEPTED)


class MissionState(IntEnum):
    """MISSION_STATE values (MISSION_CURRENT.mission_state)."""
    UNKNOWN = 0
    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


class ItemReached(NamedTuple):
    """A mission item was reached (MISSION_ITEM_REACHED)."""
    seq: int


class MissionProgress(NamedTuple):
    """The current item, the item count or the mission state changed (MISSION_CURRENT)."""
    seq: int
    total: int
    state: MissionState


class PlantRequest(NamedTuple):
    """Something only the plant can do, for the process edge to forward over the sim link: a
    failure injected into a sensor or a motor (quadcommon.failures.Failure)."""
    failure: object
