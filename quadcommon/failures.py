"""Failure injection: which failures exist, and the schedule a mission file may carry.

Both processes use this table (deliberately shared): the flight controller to answer
MAV_CMD_INJECT_FAILURE (ACCEPTED only for a failure with a modelled effect, UNSUPPORTED for the
rest, never ACCEPTED with no effect), the plant to apply it where a real failure happens: in the
sensors or the motors, so that the estimator and the controller must discover it. The battery is
simulated by the flight controller (as in PX4's SITL), so its failure is applied there.

The values are MAVLink's FAILURE_UNIT and FAILURE_TYPE.
"""
from __future__ import annotations

from enum import IntEnum
from typing import NamedTuple

from quadcommon.config import ConfigError, Section


class Unit(IntEnum):
    GYRO = 0
    ACCEL = 1
    MAG = 2
    BARO = 3
    GPS = 4
    BATTERY = 100
    MOTOR = 101


class Kind(IntEnum):
    OK = 0
    OFF = 1
    STUCK = 2
    WRONG = 4


# unit -> the failure kinds with an effect (OK, which restores, is allowed for every unit)
SUPPORTED = {
    Unit.GYRO: (Kind.OFF, Kind.STUCK),
    Unit.ACCEL: (Kind.OFF, Kind.STUCK),
    Unit.MAG: (Kind.OFF, Kind.STUCK),
    Unit.BARO: (Kind.OFF, Kind.STUCK),
    Unit.GPS: (Kind.OFF, Kind.STUCK, Kind.WRONG),
    Unit.MOTOR: (Kind.OFF,),
    Unit.BATTERY: (Kind.OFF,),
}
PLANT_UNITS = (Unit.GYRO, Unit.ACCEL, Unit.MAG, Unit.BARO, Unit.GPS, Unit.MOTOR)
MOTORS = 4
GPS_WRONG_OFFSET_NED_M = (50.0, 0.0, 0.0)   # a 50 m jump north


class Failure(NamedTuple):
    unit: Unit
    kind: Kind
    instance: int = 0                      # motors: 1-4; sensors: 0 (the only one)
    offset_ned_m: tuple[float, float, float] = GPS_WRONG_OFFSET_NED_M   # GPS wrong only


def check(unit: int, kind: int, instance: int = 0) -> str | None:
    """Why this failure cannot be injected (UNSUPPORTED), or None."""
    try:
        u, k = Unit(unit), Kind(kind)
    except ValueError:
        return f"failure unit {unit} type {kind} is not simulated"
    if k is not Kind.OK and k not in SUPPORTED[u]:
        return f"failure '{k.name.lower()}' is not simulated for the {u.name.lower()}"
    if u is Unit.MOTOR and not 1 <= instance <= MOTORS:
        return f"motor failure needs the motor's instance 1-{MOTORS}, got {instance}"
    return None


class Scheduled(NamedTuple):
    t_s: float                             # simulated time it happens
    failure: Failure


_UNIT_NAMES = {u.name.lower(): u for u in Unit}
_KIND_NAMES = {k.name.lower(): k for k in Kind}


def parse_schedule(sections: list[Section]) -> tuple[Scheduled, ...]:
    """A mission file's `failures:` list, e.g.
        failures:
          - {t_s: 40, unit: gps, type: off}
          - {t_s: 30, unit: gps, type: wrong, offset_m: [50, 0, 0]}   # north, east, down
          - {t_s: 25, unit: motor, type: off, instance: 2}
    Raises ConfigError naming the file, line and field."""
    out = []
    for s in sections:
        s.allow_only("t_s", "unit", "type", "instance", "offset_m")
        t = s.number("t_s", lo=0.0, hi=1e6)
        unit = _UNIT_NAMES[s.string("unit", choices=_UNIT_NAMES)]
        # YAML 1.1 reads an unquoted `off` as false: take it as the word it was
        kind = Kind.OFF if s.raw("type", None) is False else _KIND_NAMES[s.string("type", choices=_KIND_NAMES)]
        instance = s.integer("instance", 0, lo=0, hi=MOTORS)
        offset = GPS_WRONG_OFFSET_NED_M
        if s.has("offset_m"):
            if not (unit is Unit.GPS and kind is Kind.WRONG):
                raise s.error("offset_m", "only a GPS 'wrong' failure takes an offset")
            offset = s.vector("offset_m", 3, lo=-1e4, hi=1e4)
        why = check(unit, kind, instance)
        if why:
            raise s.error("type" if "failure '" in why else ("instance" if "instance" in why else "unit"), why)
        out.append(Scheduled(t, Failure(unit, kind, instance, offset)))
    return tuple(sorted(out, key=lambda x: x.t_s))


class Schedule:
    """Failures due in simulated time (pure)."""

    def __init__(self, entries: tuple[Scheduled, ...] = ()):
        self.entries = list(entries)

    def due(self, t_s: float) -> list[Failure]:
        out = []
        while self.entries and self.entries[0].t_s <= t_s:
            out.append(self.entries.pop(0).failure)
        return out


def load_schedule(root: Section) -> tuple[Scheduled, ...]:
    """The `failures:` list of a mission file's root section (empty when it has none)."""
    if not root.has("failures"):
        return ()
    try:
        return parse_schedule(root.sections("failures"))
    except KeyError as exc:                 # pragma: no cover - choices already checked
        raise ConfigError(str(exc)) from None
