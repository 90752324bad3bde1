"""The one parameter registry: every tunable of the flight controller, served over the MAVLink
parameter protocol (all REAL32) and persisted to YAML.

Each entry declares a name (at most 16 characters), a default, min, max, unit and description.
Controller gains take their defaults from the airframe's gain preset, so the table is built per
run (`build_registry`); its order, and hence every param_index, is fixed by the declarations.
The controllers never see this table: `cascade_gains` turns it into typed gains.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

from flightstack.control.gains import (CHANNELS, POSITION_CHANNELS, AdaptiveGains, CascadeGains,
                                       SmcGains)
from flightstack.control.cascade import CASCADES

INF = float("inf")


@dataclass(frozen=True)
class ParamDef:
    name: str
    default: float
    lo: float
    hi: float
    unit: str
    description: str
    integer: bool = False          # value must be a whole number (sent as REAL32 anyway)
    when: str = "live"             # "live": next tick; "arm": at the next arming

    def check(self, value: float) -> str | None:
        """Why `value` is refused, or None if it is acceptable."""
        if not isinstance(value, (int, float)) or math.isnan(value) or math.isinf(value):
            return f"{self.name}: must be a finite number, got {value}"
        if value < self.lo or value > self.hi:
            return f"{self.name}: must be in [{self.lo:g}, {self.hi:g}] {self.unit}, got {value:g}".rstrip()
        if self.integer and value != int(value):
            return f"{self.name}: must be a whole number, got {value:g}"
        return None


_CH = {"x": "X", "y": "Y", "z": "Z", "roll": "ROLL", "pitch": "PITCH", "yaw": "YAW"}
_ATT = ("roll", "pitch", "yaw")


def _gain_defs(g: CascadeGains) -> list[ParamDef]:
    out = []
    for ch in CHANNELS:
        c = g.channels[ch]
        p = _CH[ch]
        lin = ch in POSITION_CHANNELS
        u_in = "m" if lin else "rad"
        out += [
            ParamDef(f"ADRC_{p}_KP", c.kp, 0.001, 1e5, "1/s^2", f"{ch}: LADRC proportional gain Kp (= wc^2)"),
            ParamDef(f"ADRC_{p}_KD", c.kd, 0.001, 1e4, "1/s", f"{ch}: LADRC derivative gain Kd (= 2 wc)"),
            ParamDef(f"ADRC_{p}_W0", c.w0, 0.1, 1e4, "rad/s", f"{ch}: LESO bandwidth w0"),
            ParamDef(f"ADRC_{p}_B0", c.b0, 0.01, 1e3, "", f"{ch}: LESO input gain b0"),
            ParamDef(f"ADRC_{p}_TDR", c.td_r, 0.0, 1e4, f"{u_in}/s^2",
                     f"{ch}: tracking-differentiator acceleration bound r (0 = no pre-filter)"),
            ParamDef(f"ADRC_{p}_TDH", c.td_h, 0.0, 10.0, "s",
                     f"{ch}: tracking-differentiator filter factor h0 (0 = one control period)"),
        ]
        if not lin:
            out.append(ParamDef(f"ADRC_{p}_RMAX", 0.0 if c.rate_max == INF else c.rate_max, 0.0, 100.0,
                                "rad/s", f"{ch}: rate limit of the P part (0 = none)"))
        out += [
            ParamDef(f"PID_{p}_P", c.pid_kp, 0.0, 1e6, "1/s^2", f"{ch}: PID baseline proportional gain"),
            ParamDef(f"PID_{p}_I", c.pid_ki, 0.0, 1e7, "1/s^3", f"{ch}: PID baseline integral gain"),
            ParamDef(f"PID_{p}_D", c.pid_kd, 0.0, 1e4, "1/s", f"{ch}: PID baseline derivative gain"),
        ]
    for ax in POSITION_CHANNELS:
        s = g.smc[ax]
        p = _CH[ax]
        out += [
            ParamDef(f"SMC_{p}_C", s.c, 0.001, 1e4, "1/s", f"{ax}: sliding surface slope c (S = c d1 + d2)"),
            ParamDef(f"SMC_{p}_KS", s.k_s, 0.0, 1e4, "1/s", f"{ax}: reaching-law slope inside the boundary layer"),
            ParamDef(f"SMC_{p}_LAM", 0.0 if s.lam == INF else s.lam, 0.0, 1e4, "m/s^2",
                     f"{ax}: switching gain lambda (0 = no boundary: linear reaching law)"),
        ]
    a = g.adaptive
    out += [
        ParamDef("ADAPT_EN", 1.0 if a.enabled else 0.0, 0, 1, "", "adaptive PD gains on (1) or off (0)", integer=True),
        ParamDef("ADAPT_GAMMA", a.gamma_scale, 0.0, 1e6, "", "adaptation rate, times the nominal gain"),
        ParamDef("ADAPT_SIGMA", a.sigma, 0.0, 1e3, "1/s", "leakage towards the nominal gain"),
        ParamDef("ADAPT_KP_LO", a.kp_lo, 0.01, 1.0, "", "lower bound of adapted Kp, times nominal"),
        ParamDef("ADAPT_KP_HI", a.kp_hi, 1.0, 100.0, "", "upper bound of adapted Kp, times nominal"),
        ParamDef("ADAPT_KD_LO", a.kd_lo, 0.01, 1.0, "", "lower bound of adapted Kd, times nominal"),
        ParamDef("ADAPT_KD_HI", a.kd_hi, 1.0, 100.0, "", "upper bound of adapted Kd, times nominal"),
        ParamDef("MC_TILT_MAX", g.tilt_max_deg, 1.0, 80.0, "deg", "attitude reference tilt limit"),
        ParamDef("MC_ATT_FF_TAU", g.att_ff_tau_s, -1.0, 1.0, "s",
                 "filter of the roll/pitch reference-rate feed-forward (negative = off)"),
        ParamDef("MC_POS_GSCALE", g.pos_gain_scale, 0.1, 10.0, "", "multiplies the position PD gains"),
    ]
    return out


def _vehicle_defs(cascade: str) -> list[ParamDef]:
    return [
        ParamDef("MC_CASCADE", float(CASCADES.index(cascade)), 0, len(CASCADES) - 1, "",
                 "cascade: 0 smc-aladrc, 1 ladrc, 2 pid (applied at the next arming)", integer=True, when="arm"),
        ParamDef("MIS_TAKEOFF_ALT", 2.5, 0.5, 100.0, "m", "takeoff altitude above home"),
        ParamDef("MIS_TRAJ", 0, 0, 2, "", "mission items to reference: 0 waypoints, 1 timed-step, "
                 "2 timed-spline (applied when a mission starts)", integer=True),
        ParamDef("MIS_START_T", 0.0, 0.0, 1e6, "s", "timed missions: the timed sequence does not start before "
                 "this simulated time (0 = as soon as the vehicle is at its first item)"),
        ParamDef("RTL_RETURN_ALT", 60.0, 1.0, 500.0, "m", "return altitude above home"),
        ParamDef("MPC_XY_CRUISE", 5.0, 0.5, 20.0, "m/s", "horizontal cruise speed in auto modes"),
        ParamDef("MPC_Z_VEL_MAX_UP", 3.0, 0.3, 8.0, "m/s", "maximum climb rate in auto modes"),
        ParamDef("MPC_Z_VEL_MAX_DN", 1.5, 0.3, 4.0, "m/s", "maximum descent rate in auto modes"),
        ParamDef("MPC_TKO_SPEED", 1.5, 0.3, 5.0, "m/s", "takeoff climb rate"),
        ParamDef("MPC_LAND_SPEED", 0.7, 0.2, 2.0, "m/s", "landing descent rate below MPC_LAND_ALT1"),
        ParamDef("MPC_LAND_ALT1", 10.0, 0.0, 100.0, "m", "below this height landing slows to MPC_LAND_SPEED"),
        ParamDef("MPC_ACC_HOR", 2.0, 0.2, 10.0, "m/s^2", "acceleration of horizontal trajectory legs"),
        ParamDef("MPC_ACC_VERT", 2.0, 0.2, 10.0, "m/s^2", "acceleration of vertical trajectory legs"),
        ParamDef("NAV_ACC_RAD", 2.0, 0.05, 50.0, "m", "waypoint acceptance radius when an item gives none"),
        ParamDef("COM_DISARM_LAND", 2.0, -1.0, 20.0, "s", "disarm this long after landing (negative = never)"),
        ParamDef("COM_DISARM_PRFLT", 10.0, -1.0, 100.0, "s",
                 "disarm if no takeoff this long after arming (negative = never)"),
        ParamDef("COM_DL_LOSS_T", 10.0, 1.0, 300.0, "s", "GCS heartbeat loss timeout (wall clock)"),
        ParamDef("NAV_DLL_ACT", 1, 0, 3, "", "GCS loss action while armed: 0 none, 1 hold, 2 return, 3 land",
                 integer=True),
        ParamDef("COM_OF_LOSS_T", 0.5, 0.1, 10.0, "s", "offboard setpoint loss timeout (wall clock); then hold"),
        ParamDef("MOT_IDLE", 0.05, 0.0, 0.3, "", "motor command while armed on the ground"),
        ParamDef("BAT_CAPACITY", 5000.0, 100.0, 100000.0, "mAh", "simulated battery capacity"),
        ParamDef("BAT_N_CELLS", 4, 1, 14, "", "simulated battery cells in series", integer=True),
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
        self._listeners: list[Callable[[ParamDef, float], None]] = []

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

    def set(self, name: str, value: float) -> str | None:
        """Set a value; returns why it was refused (the old value is kept), or None."""
        if name not in self._index:
            return f"unknown parameter {name!r}"
        d = self.definition(name)
        why = d.check(value)
        if why:
            return why
        i = self._index[name]
        value = float(value)
        if self._values[i] != value:
            self._values[i] = value
            self.version += 1
            for fn in self._listeners:
                fn(d, value)
        return None

    def reset_defaults(self) -> None:
        for d in self.defs:
            self.set(d.name, d.default)

    def on_change(self, fn: Callable[[ParamDef, float], None]) -> None:
        self._listeners.append(fn)

    def non_default(self) -> dict[str, float]:
        return {d.name: v for d, v in zip(self.defs, self._values) if v != d.default}

    def to_yaml(self, only_changed: bool = True) -> str:
        """Values (by default only those that differ from their defaults, as PX4 saves them),
        one per line, with unit, range and description as comments."""
        lines = ["# flightstack parameters. A PARAM_SET or MAV_CMD_PREFLIGHT_STORAGE saves them here;",
                 "# parameters not listed keep their defaults (which follow the airframe's gain preset).",
                 "# name: value        # unit, [min, max], description"]
        for d, v in zip(self.defs, self._values):
            if only_changed and v == d.default:
                continue
            lines.append(f"{d.name}: {v!r:<14} # {d.unit or '-'}, [{d.lo:g}, {d.hi:g}], {d.description}")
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
    reg = ParamRegistry(_vehicle_defs(cascade) + _gain_defs(gains))
    for d in reg.defs:
        why = d.check(d.default)
        if why:
            raise ValueError(f"gain preset {gains.name!r} gives a default outside the parameter's range: {why}")
    return reg


def cascade_kind(reg: ParamRegistry) -> str:
    return CASCADES[int(reg.get("MC_CASCADE"))]


def cascade_gains(reg: ParamRegistry, base: CascadeGains) -> CascadeGains:
    """Typed gains from the registry's current values (`base` supplies the preset's name)."""
    chans = {}
    for ch in CHANNELS:
        p = _CH[ch]
        c = base.channels[ch]
        rmax = INF
        if ch in _ATT:
            r = reg.get(f"ADRC_{p}_RMAX")
            rmax = INF if r == 0.0 else r
        chans[ch] = replace(c, kp=reg.get(f"ADRC_{p}_KP"), kd=reg.get(f"ADRC_{p}_KD"),
                            w0=reg.get(f"ADRC_{p}_W0"), b0=reg.get(f"ADRC_{p}_B0"),
                            td_r=reg.get(f"ADRC_{p}_TDR"), td_h=reg.get(f"ADRC_{p}_TDH"),
                            rate_max=rmax, pid_kp=reg.get(f"PID_{p}_P"),
                            pid_ki=reg.get(f"PID_{p}_I"), pid_kd=reg.get(f"PID_{p}_D"))
    smc = {}
    for ax in POSITION_CHANNELS:
        p = _CH[ax]
        lam = reg.get(f"SMC_{p}_LAM")
        smc[ax] = SmcGains(c=reg.get(f"SMC_{p}_C"), k_s=reg.get(f"SMC_{p}_KS"), lam=INF if lam == 0.0 else lam)
    adaptive = AdaptiveGains(gamma_scale=reg.get("ADAPT_GAMMA"), sigma=reg.get("ADAPT_SIGMA"),
                             kp_lo=reg.get("ADAPT_KP_LO"), kp_hi=reg.get("ADAPT_KP_HI"),
                             kd_lo=reg.get("ADAPT_KD_LO"), kd_hi=reg.get("ADAPT_KD_HI"),
                             enabled=reg.get("ADAPT_EN") >= 0.5)
    return CascadeGains(name=base.name, channels=chans, smc=smc, adaptive=adaptive,
                        tilt_max_deg=reg.get("MC_TILT_MAX"), pos_gain_scale=reg.get("MC_POS_GSCALE"),
                        att_ff_tau_s=reg.get("MC_ATT_FF_TAU"))
