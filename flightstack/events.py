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
