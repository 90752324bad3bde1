"""The one parameter registry: every tunable of the flight controller, served over the MAVLink
parameter protocol and persisted to YAML.

Each entry declares a name (at most 16 characters), a default, min, max, unit, description, and
when a change takes effect (`Apply`). Controller gains are declared once, as fields of the gain
dataclasses (flightstack/control/gains.py); their entries here are derived from those
declarations, with defaults from the airframe's gain preset, so the table is built per run
(`build_registry`). Its order, and hence every param_index, is fixed by the declarations.
The controllers never see this table: `cascade_gains` turns it into typed gains.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from enum import Enum

from flightstack.control.cascade import CASCADES, CascadeKind
from flightstack.control.gains import BINDINGS, CascadeGains, apply_values
from flightstack.estimation import PARAMS as EKF_PARAMS


class Apply(Enum):
    """When a new value takes effect (the vehicle says so in the parameter's description)."""
    LIVE = "live"                   # on the next tick (gains: bumpless)
    ARM = "arm"                     # at the next arming; the value in force is kept until then
    MISSION_START = "mission"       # when a mission (re)starts


_WHEN_TEXT = {Apply.ARM: " (applied at the next arming)", Apply.MISSION_START: " (applied when a mission starts)"}


def f32(v: float) -> float:
    """The value a REAL32 parameter carries."""
    try:
        return struct.unpack("<f", struct.pack("<f", v))[0]
    except OverflowError:
        return math.copysign(math.inf, v)


@dataclass(frozen=True)
class ParamDef:
    name: str
    default: float
    lo: float
    hi: float
    unit: str
    description: str
    integer: bool = False            # a whole number (MAV_PARAM_TYPE_INT32 on the wire)
    apply: Apply = Apply.LIVE
    choices: tuple[int, ...] | None = None   # the only values allowed, when not every integer is

    @property
    def full_description(self) -> str:
        return self.description + _WHEN_TEXT.get(self.apply, "")

    def check(self, value: float) -> str | None:
        """Why `value` is refused, or None if it is acceptable. Bounds are compared as REAL32
        too, so that every documented bound can be set over MAVLink (0.3 arrives as
        0.30000001192...)."""
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            return f"{self.name}: must be a finite number, got {value}"
        if (value < self.lo and f32(value) < f32(self.lo)) or (value > self.hi and f32(value) > f32(self.hi)):
            return f"{self.name}: must be in [{self.lo:g}, {self.hi:g}] {self.unit}, got {value:g}".rstrip()
        if self.integer and value != int(value):
            return f"{self.name}: must be a whole number, got {value:g}"
        if self.choices is not None and int(value) not in self.choices:
            return f"{self.name}: must be one of {', '.join(str(c) for c in self.choices)}, got {value:g}"
        return None

    def clamp(self, value: float) -> float:
        """An accepted value inside the declared range (float32 rounding may land a hair outside)."""
        return min(max(float(value), self.lo), self.hi)


def _ekf_defs() -> list[ParamDef]:
    """PX4's EKF2 parameters (flightstack/estimation/params.py). They apply while disarmed and at
    arming, never in flight: a changed delay restarts the filter."""
    return [ParamDef(e.name, float(e.default), e.min, e.max, e.unit, e.description, integer=e.integer,
                     apply=Apply.ARM) for e in EKF_PARAMS]


def _gain_defs(g: CascadeGains) -> list[ParamDef]:
    return [ParamDef(b.name, b.get(g), b.spec.lo, b.spec.hi, b.spec.unit, b.spec.description,
                     integer=b.spec.integer, apply=Apply.ARM if b.spec.at_arming else Apply.LIVE)
            for b in BINDINGS]


# NAV_DLL_ACT and COM_OBL_RC_ACT use PX4's values; the ones that need a manual-control input or
# a flight termination are not offered.
DLL_ACTIONS = {0: None, 1: "hold", 2: "return", 3: "land"}
OBL_ACTIONS = {0: "hold", 1: "hold", 3: "return", 4: "land", 5: "hold"}
LOW_BAT_ACTIONS = {0: None, 2: "land", 3: "return"}
ACT_FAIL_ACTIONS = {0: None, 1: "hold", 2: "land", 3: "return"}


def _vehicle_defs(cascade: str) -> list[ParamDef]:
    D = ParamDef
    return [
        D("MC_CASCADE", float(CASCADES.index(cascade)), 0, len(CASCADES) - 1, "",
          "cascade: " + ", ".join(f"{i} {c}" for i, c in enumerate(CASCADES)), integer=True, apply=Apply.ARM),
        D("MIS_TAKEOFF_ALT", 2.5, 0.5, 100.0, "m", "takeoff altitude above home"),
        D("MIS_TRAJ", 0, 0, 2, "", "mission items to reference: 0 waypoints, 1 timed-step, 2 timed-spline",
          integer=True, apply=Apply.MISSION_START),
        D("MIS_START_T", 0.0, 0.0, 1e6, "s", "timed missions: the timed sequence does not start before "
          "this simulated time (0 = as soon as the vehicle is at its first item)", apply=Apply.MISSION_START),
        D("RTL_RETURN_ALT", 60.0, 1.0, 500.0, "m", "return altitude above home"),
        D("MPC_XY_CRUISE", 5.0, 0.5, 20.0, "m/s", "horizontal cruise speed in auto modes"),
        D("MPC_Z_VEL_MAX_UP", 3.0, 0.3, 8.0, "m/s", "maximum climb rate in auto modes"),
        D("MPC_Z_VEL_MAX_DN", 1.5, 0.3, 4.0, "m/s", "maximum descent rate in auto modes"),
        D("MPC_TKO_SPEED", 1.5, 0.3, 5.0, "m/s", "takeoff climb rate"),
        D("MPC_LAND_SPEED", 0.7, 0.2, 2.0, "m/s", "landing descent rate below MPC_LAND_ALT1"),
        D("MPC_LAND_ALT1", 10.0, 0.0, 100.0, "m", "below this height landing slows to MPC_LAND_SPEED"),
        D("MPC_ACC_HOR", 2.0, 0.2, 10.0, "m/s^2", "acceleration of horizontal trajectory legs"),
        D("MPC_ACC_VERT", 2.0, 0.2, 10.0, "m/s^2", "acceleration of vertical trajectory legs"),
        D("NAV_ACC_RAD", 2.0, 0.05, 50.0, "m", "waypoint acceptance radius when an item gives none"),
        D("COM_DISARM_LAND", 2.0, -1.0, 20.0, "s", "disarm this long after landing (negative = never)"),
        D("COM_DISARM_PRFLT", 10.0, -1.0, 100.0, "s",
          "disarm if no takeoff this long after arming (negative = never)"),
        D("COM_DL_LOSS_T", 10.0, 1.0, 300.0, "s", "GCS heartbeat loss timeout (wall clock)"),
        D("NAV_DLL_ACT", 1, 0, 3, "", "GCS loss action while armed: 0 none, 1 hold, 2 return, 3 land",
          integer=True, choices=tuple(DLL_ACTIONS)),
        D("COM_OF_LOSS_T", 1.0, 0.1, 10.0, "s", "offboard setpoint loss timeout (wall clock), PX4's default"),
        D("COM_OBL_RC_ACT", 5, 0, 5, "", "offboard loss action: 0 or 1 or 5 hold, 3 return, 4 land",
          integer=True, choices=tuple(OBL_ACTIONS)),
        D("MOT_IDLE", 0.05, 0.0, 0.3, "", "motor command while armed on the ground"),
        D("BAT_CAPACITY", 5000.0, 100.0, 100000.0, "mAh", "simulated battery capacity"),
        D("BAT_N_CELLS", 4, 1, 10, "", "simulated battery cells in series", integer=True),
        D("BAT_LOW_THR", 0.15, 0.12, 0.5, "", "battery low: warn below this state of charge"),
        D("BAT_CRIT_THR", 0.07, 0.05, 0.25, "", "battery critical: COM_LOW_BAT_ACT below this state of charge"),
        D("BAT_EMERGEN_THR", 0.05, 0.03, 0.1, "", "battery emergency: land below this state of charge"),
        D("COM_LOW_BAT_ACT", 0, 0, 3, "", "battery failsafe: 0 warn only, 2 land at critical, "
          "3 return at critical and land at emergency", integer=True, choices=tuple(LOW_BAT_ACTIONS)),
        D("COM_POS_FS_DELAY", 1.0, 0.0, 100.0, "s", "position (GPS) loss in flight: land on baro height and "
          "dead reckoning after this long (PX4's failsafe action)"),
        D("COM_ACT_FAIL_ACT", 2, 0, 3, "", "motor failure detected in flight: 0 report only, 1 hold, "
          "2 land, 3 return", integer=True, choices=tuple(ACT_FAIL_ACTIONS)),
        D("SYS_FAILURE_EN", 0, 0, 1, "", "allow failure injection (MAV_CMD_INJECT_FAILURE): 0 no, 1 yes",
          integer=True),
    ]


class ParamRegistry:
    """Ordered parameters with checked writes. Not thread-safe; owned by the process edge."""

    def __init__(self, defs: list[ParamDef]):
        names = [d.name for d in defs]
        for d in defs:
            if len(d.name) > 16:
                raise ValueError(f"parameter name {d.name!r} is longer than 16 characters")
        if len(set(names)) != len(names):
            raise ValueError("duplicate parameter names")
        self.defs = defs
        self._index = {d.name: i for i, d in enumerate(defs)}
        self._values = [float(d.default) for d in defs]
        self.version = 0                # bumps on every change, so users can cache derived values

    def __len__(self) -> int:
        return len(self.defs)

    def __contains__(self, name: str) -> bool:
        return name in self._index

    def index(self, name: str) -> int:
        return self._index[name]

    def definition(self, name: str) -> ParamDef:
        return self.defs[self._index[name]]

    def get(self, name: str) -> float:
        return self._values[self._index[name]]

    def at(self, i: int) -> tuple[ParamDef, float]:
        return self.defs[i], self._values[i]

    def values(self, names) -> dict[str, float]:
        return {n: self._values[self._index[n]] for n in names}

    def set(self, name: str, value: float) -> str | None:
        """Set a value; returns why it was refused (the old value is kept), or None."""
        if name not in self._index:
            return f"unknown parameter {name!r}"
        d = self.definition(name)
        why = d.check(value)
        if why:
            return why
        i = self._index[name]
        value = d.clamp(value)
        if self._values[i] != value:
            self._values[i] = value
            self.version += 1
        return None

    def reset_defaults(self) -> None:
        for d in self.defs:
            self.set(d.name, d.default)

    def to_yaml(self) -> str:
        """The values that differ from their defaults (as PX4 saves them), one per line, with
        unit, range and description as comments. A file with none of them means all defaults."""
        lines = ["# flightstack parameters. A PARAM_SET or MAV_CMD_PREFLIGHT_STORAGE saves them here;",
                 "# parameters not listed keep their defaults (which follow the airframe's gain preset).",
                 "# name: value        # unit, [min, max], description"]
        for d, v in zip(self.defs, self._values):
            if v == d.default:
                continue
            text = repr(int(v)) if d.integer else repr(v)
            lines.append(f"{d.name}: {text:<14} # {d.unit or '-'}, [{d.lo:g}, {d.hi:g}], {d.description}")
        return "\n".join(lines) + "\n"

    def load(self, section) -> None:
        """Apply a parameter file (a quadcommon.config.Section of name: value). Raises
        ConfigError naming the file, line and parameter, before changing anything."""
        checked = {}
        for name in section.keys():
            value = section.raw(name)
            if name not in self._index:
                raise section.error(name, "unknown parameter")
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise section.error(name, f"must be a number, got {value!r}")
            why = self.definition(name).check(float(value))
            if why:
                raise section.error(name, why.split(": ", 1)[1])
            checked[name] = float(value)
        for name, value in checked.items():
            self.set(name, value)


def build_registry(gains: CascadeGains, cascade: str) -> ParamRegistry:
    reg = ParamRegistry(_vehicle_defs(CascadeKind.parse(cascade).value) + _gain_defs(gains) + _ekf_defs())
    for d in reg.defs:
        why = d.check(d.default)
        if why:
            raise ValueError(f"gain preset {gains.name!r} gives a default outside the parameter's range: {why}")
    return reg


GAIN_NAMES = tuple(b.name for b in BINDINGS)
EKF_NAMES = tuple(e.name for e in EKF_PARAMS)


def cascade_kind(reg: ParamRegistry) -> CascadeKind:
    return CascadeKind(CASCADES[int(reg.get("MC_CASCADE"))])


def cascade_gains(reg: ParamRegistry, base: CascadeGains) -> CascadeGains:
    """Typed gains from the registry's current values (`base` supplies the preset's name and
    anything not served as a parameter)."""
    return apply_values(base, reg.values(GAIN_NAMES))
