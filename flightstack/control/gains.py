"""Typed controller gains, the per-airframe preset files that hold them, and the one declaration
of every tunable gain.

Each tunable field below is declared once, with `tunable(...)`: its default, the MAVLink
parameter that serves it (name, unit, range, description) and how a preset file spells it. The
parameter registry (flightstack/params.py) and the preset reader derive everything from these
declarations, so adding a gain means adding one field here (and, if it differs per airframe, a
key in the presets).

Preset files (`presets/*.yaml`) give each channel either a bandwidth `wc` (Kp = wc^2, Kd = 2 wc)
or `kp`/`kd` directly, plus the LESO bandwidth `w0`, `b0`, and the tracking-differentiator and
rate-limit settings. The PID baseline is derived per channel from the same bandwidth (a triple
pole at -wc/1.5) unless given.
"""
from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from quadcommon.config import Section, find_named, load_file

PRESET_DIR = Path(__file__).parent / "presets"
CHANNELS = ("x", "y", "z", "roll", "pitch", "yaw")
POSITION_CHANNELS = ("x", "y", "z")
ATTITUDE_CHANNELS = ("roll", "pitch", "yaw")
INF = float("inf")


@dataclass(frozen=True)
class Tunable:
    """How one gain field is served as a parameter. `param` may hold `{CH}` (the channel or
    axis in capitals). `zero_is_inf`: the parameter's 0 stands for an infinite value (no limit),
    since MAVLink parameters are finite floats. `only`: the channels that have it."""
    param: str
    unit: str
    lo: float
    hi: float
    description: str
    zero_is_inf: bool = False
    integer: bool = False
    only: tuple[str, ...] | None = None
    at_arming: bool = False          # changes the cascade's structure: applied at the next arming


_REQUIRED = object()


def tunable(default: Any, param: str, unit: str, lo: float, hi: float, description: str, **kw) -> Any:
    """A dataclass field that is also a parameter; `default` REQUIRED makes it a required field."""
    meta = {"tunable": Tunable(param, unit, lo, hi, description, **kw)}
    if default is _REQUIRED:
        return field(metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class ChannelGains:
    """One LADRC / PID channel (position channels in m, attitude channels in rad)."""
    kp: float = tunable(_REQUIRED, "ADRC_{CH}_KP", "1/s^2", 0.001, 1e5, "LADRC proportional gain Kp (= wc^2)")
    kd: float = tunable(_REQUIRED, "ADRC_{CH}_KD", "1/s", 0.001, 1e4, "LADRC derivative gain Kd (= 2 wc)")
    w0: float = tunable(_REQUIRED, "ADRC_{CH}_W0", "rad/s", 0.1, 1e4, "LESO bandwidth w0")
    b0: float = tunable(1.0, "ADRC_{CH}_B0", "", 0.01, 1e3, "LESO input gain b0")
    td_r: float = tunable(0.0, "ADRC_{CH}_TDR", "unit/s^2", 0.0, 1e4,
                          "tracking-differentiator acceleration bound r (0 = no pre-filter)")
    td_h: float = tunable(0.0, "ADRC_{CH}_TDH", "s", 0.0, 10.0,
                          "tracking-differentiator filter factor h0 (0 = one control period)")
    rate_max: float = tunable(INF, "ADRC_{CH}_RMAX", "rad/s", 0.0, 100.0, "rate limit of the P part (0 = none)",
                              zero_is_inf=True, only=ATTITUDE_CHANNELS)
    pid_kp: float = tunable(0.0, "PID_{CH}_P", "1/s^2", 0.0, 1e6, "PID baseline proportional gain")
    pid_ki: float = tunable(0.0, "PID_{CH}_I", "1/s^3", 0.0, 1e7, "PID baseline integral gain")
    pid_kd: float = tunable(0.0, "PID_{CH}_D", "1/s", 0.0, 1e4, "PID baseline derivative gain")
    observer: int = tunable(1, "ADRC_{CH}_OBS", "", 0, 1, "observer: 0 full-order LESO on the position "
                            "(eqs. 18-22), 1 reduced-order on the estimated velocity", integer=True,
                            only=POSITION_CHANNELS, at_arming=True)


@dataclass(frozen=True)
class SmcGains:
    """Outer sliding-mode loop of one position channel (eqs. 12-17 as read in CONTROL.md):
    S = c d1 + d2, u_I = r'' - clamp(k_s S, -lam, lam), i.e. lam sat(S / Phi) with Phi = lam/k_s."""
    c: float = tunable(_REQUIRED, "SMC_{CH}_C", "1/s", 0.001, 1e4, "sliding surface slope c (S = c d1 + d2)")
    k_s: float = tunable(_REQUIRED, "SMC_{CH}_KS", "1/s", 0.0, 1e4, "reaching-law slope inside the boundary layer")
    lam: float = tunable(_REQUIRED, "SMC_{CH}_LAM", "m/s^2", 0.0, 1e4,
                         "switching gain lambda (0 = no boundary: linear reaching law)", zero_is_inf=True)


@dataclass(frozen=True)
class AdaptiveGains:
    """Bounded Lyapunov-gradient adaptation of the inner PD gains (replaces eqs. 25-28):
    Kp' = gamma_p S d1 - sigma (Kp - Kp0),  Kd' = gamma_d S d2 - sigma (Kd - Kd0),
    gamma = gamma_scale x the nominal gain, projected onto [lo, hi] x nominal, frozen while
    the actuators saturate."""
    gamma_scale: float = tunable(20.0, "ADAPT_GAMMA", "", 0.0, 1e6, "adaptation rate, times the nominal gain")
    sigma: float = tunable(0.5, "ADAPT_SIGMA", "1/s", 0.0, 1e3, "leakage towards the nominal gain")
    kp_lo: float = tunable(0.6, "ADAPT_KP_LO", "", 0.01, 1.0, "lower bound of adapted Kp, times nominal")
    kp_hi: float = tunable(1.3, "ADAPT_KP_HI", "", 1.0, 100.0, "upper bound of adapted Kp, times nominal")
    kd_lo: float = tunable(1.0, "ADAPT_KD_LO", "", 0.01, 1.0, "lower bound of adapted Kd, times nominal")
    kd_hi: float = tunable(1.5, "ADAPT_KD_HI", "", 1.0, 100.0, "upper bound of adapted Kd, times nominal")
    enabled: bool = tunable(True, "ADAPT_EN", "", 0, 1, "adaptive PD gains on (1) or off (0)", integer=True)


@dataclass(frozen=True)
class CascadeGains:
    name: str
    channels: dict[str, ChannelGains]
    smc: dict[str, SmcGains]
    adaptive: AdaptiveGains = field(default_factory=AdaptiveGains)
    tilt_max_deg: float = tunable(30.0, "MC_TILT_MAX", "deg", 1.0, 80.0, "attitude reference tilt limit")
    pos_gain_scale: float = tunable(1.0, "MC_POS_GSCALE", "", 0.1, 10.0,
                                    "multiplies the position PD gains (the LADRC x1.3 baseline)")
    att_ff_tau_s: float = tunable(0.1, "MC_ATT_FF_TAU", "s", -1.0, 1.0,
                                  "filter of the roll/pitch reference-rate feed-forward (negative = off)")

    def channel(self, name: str) -> ChannelGains:
        g = self.channels[name]
        if name in POSITION_CHANNELS and self.pos_gain_scale != 1.0:
            return replace(g, kp=g.kp * self.pos_gain_scale, kd=g.kd * self.pos_gain_scale)
        return g

    def with_channel(self, name: str, **changes) -> "CascadeGains":
        chans = dict(self.channels)
        chans[name] = replace(chans[name], **changes)
        return replace(self, channels=chans)

    def with_smc(self, axis: str, **changes) -> "CascadeGains":
        smc = dict(self.smc)
        smc[axis] = replace(smc[axis], **changes)
        return replace(self, smc=smc)


# -- the bindings: every tunable gain as (parameter, where it lives) ---------------------------
@dataclass(frozen=True)
class GainBinding:
    """One parameter and the gain field it sets: `where` is (), ("channels", ch) or ("smc", ax)
    or ("adaptive",), the container of `attr` inside CascadeGains."""
    name: str
    where: tuple[str, ...]
    attr: str
    spec: Tunable

    def get(self, g: CascadeGains) -> float:
        """The parameter value of this gain in `g` (inf -> 0 where 0 means none)."""
        v = getattr(_container(g, self.where), self.attr)
        if self.spec.zero_is_inf and v == INF:
            return 0.0
        return float(v)

    def decode(self, value: float):
        """The gain value of a parameter value."""
        if self.spec.zero_is_inf and value == 0.0:
            return INF
        if self.spec.integer:
            return value >= 0.5 if self.attr == "enabled" else int(value)
        return value


def _container(g: CascadeGains, where: tuple[str, ...]):
    obj = g
    for key in where:
        obj = obj[key] if isinstance(obj, dict) else getattr(obj, key)
    return obj


def _tunables(cls) -> list[tuple[str, Tunable]]:
    return [(f.name, f.metadata["tunable"]) for f in fields(cls) if "tunable" in f.metadata]


_CH_NAME = {"x": "X", "y": "Y", "z": "Z", "roll": "ROLL", "pitch": "PITCH", "yaw": "YAW"}


def _describe(ch: str, spec: Tunable) -> Tunable:
    return replace(spec, param=spec.param.format(CH=_CH_NAME[ch]), description=f"{ch}: {spec.description}",
                   unit=spec.unit.replace("unit", "m" if ch in POSITION_CHANNELS else "rad"))


def gain_bindings() -> tuple[GainBinding, ...]:
    """Every tunable gain, in parameter order (fixed, so param_index never moves)."""
    out = []
    for ch in CHANNELS:
        for attr, spec in _tunables(ChannelGains):
            if spec.only is None or ch in spec.only:
                s = _describe(ch, spec)
                out.append(GainBinding(s.param, ("channels", ch), attr, s))
    for ax in POSITION_CHANNELS:
        for attr, spec in _tunables(SmcGains):
            s = _describe(ax, spec)
            out.append(GainBinding(s.param, ("smc", ax), attr, s))
    for attr, spec in _tunables(AdaptiveGains):
        out.append(GainBinding(spec.param, ("adaptive",), attr, spec))
    for attr, spec in _tunables(CascadeGains):
        out.append(GainBinding(spec.param, (), attr, spec))
    return tuple(out)


BINDINGS = gain_bindings()


def apply_values(base: CascadeGains, values: dict[str, float]) -> CascadeGains:
    """`base` with the gains of the named parameter values set (unknown names are ignored)."""
    chans = dict(base.channels)
    smc = dict(base.smc)
    changes: dict[tuple[str, ...], dict] = {}
    for b in BINDINGS:
        if b.name in values:
            changes.setdefault(b.where, {})[b.attr] = b.decode(values[b.name])
    adaptive = base.adaptive
    top = {}
    for where, ch in changes.items():
        if where[:1] == ("channels",):
            chans[where[1]] = replace(chans[where[1]], **ch)
        elif where[:1] == ("smc",):
            smc[where[1]] = replace(smc[where[1]], **ch)
        elif where == ("adaptive",):
            adaptive = replace(adaptive, **ch)
        else:
            top.update(ch)
    return replace(base, channels=chans, smc=smc, adaptive=adaptive, **top)


# -- preset files ----------------------------------------------------------------------------
def load_preset(name_or_path: str) -> CascadeGains:
    """Load a gain preset by name (`iris`, `paper`, `paper-table`) or by file path."""
    return parse_preset(load_file(find_named(name_or_path, PRESET_DIR, "gain preset")))


_CHANNEL_KEYS = tuple(f.name for f in fields(ChannelGains))


def _number(s: Section, key: str, spec: Tunable, default: Any = _REQUIRED) -> float:
    """A gain from a preset, within its parameter's range (.inf allowed where 0 means none)."""
    args = () if default is _REQUIRED else (default,)
    v = s.number(key, *args, lo=spec.lo, allow_inf=spec.zero_is_inf)
    if v > spec.hi and not (spec.zero_is_inf and v == INF):
        raise s.error(key, f"must be <= {spec.hi:g}{' or .inf' if spec.zero_is_inf else ''}, got {v:g}")
    return v


def _channel(s: Section, name: str) -> ChannelGains:
    s.allow_only("wc", *_CHANNEL_KEYS)
    specs = dict(_tunables(ChannelGains))
    if s.has("wc"):
        if s.has("kp") or s.has("kd"):
            raise s.error("wc", "give either wc or kp/kd, not both")
        wc = s.number("wc", lo=0.0, lo_open=True, hi=1000.0)
        values = {"kp": wc * wc, "kd": 2.0 * wc}
    else:
        values = {"kp": _number(s, "kp", specs["kp"]), "kd": _number(s, "kd", specs["kd"])}
        wc = math.sqrt(values["kp"])
    w = wc / 1.5   # PID baseline: triple pole at -wc/1.5
    defaults = {"pid_kp": 3.0 * w * w, "pid_ki": w ** 3, "pid_kd": 3.0 * w}
    for f in fields(ChannelGains):
        key, spec = f.name, specs[f.name]
        if key in values:
            continue
        if spec.only is not None and name not in spec.only:
            if s.has(key):
                raise s.error(key, f"only the {', '.join(spec.only)} channels have {key}")
            continue
        default = defaults.get(key, f.default)
        if spec.integer:
            values[key] = s.integer(key, default, lo=int(spec.lo), hi=int(spec.hi))
            continue
        values[key] = _number(s, key, spec, _REQUIRED if default is MISSING else default)
    s.reject_unknown()
    return ChannelGains(**values)


def parse_preset(s: Section) -> CascadeGains:
    s.allow_only("name", "channels", "smc", "adaptive", "tilt_max_deg", "att_ff_tau_s")
    ch = s.section("channels")
    ch.allow_only(*CHANNELS)
    channels = {name: _channel(ch.section(name), name) for name in CHANNELS}
    ch.reject_unknown()
    smc_s = s.section("smc")
    smc_s.allow_only("lambda", "kappa", *POSITION_CHANNELS)
    smc_specs = dict(_tunables(SmcGains))
    lam = smc_s.number("lambda", 0.3, lo=0.0, lo_open=True, allow_inf=True)
    kappa = smc_s.number("kappa", 0.3, lo=0.0)
    smc = {}
    for axis in POSITION_CHANNELS:
        g = channels[axis]
        if smc_s.has(axis):
            a = smc_s.section(axis)
            a.allow_only("c", "k_s", "lambda")
            smc[axis] = SmcGains(c=_number(a, "c", smc_specs["c"]), k_s=_number(a, "k_s", smc_specs["k_s"]),
                                 lam=_number(a, "lambda", smc_specs["lam"]))
            a.reject_unknown()
        else:
            smc[axis] = SmcGains(c=g.kp / g.kd, k_s=kappa * g.kd, lam=lam)
    smc_s.reject_unknown()
    ad = s.section("adaptive", None)
    ad.allow_only("gamma_scale", "sigma", "kp_range", "kd_range", "enabled")
    spec = dict(_tunables(AdaptiveGains))
    dflt = AdaptiveGains()
    kp_range = ad.vector("kp_range", 2, (dflt.kp_lo, dflt.kp_hi), lo=spec["kp_lo"].lo, hi=spec["kp_hi"].hi)
    kd_range = ad.vector("kd_range", 2, (dflt.kd_lo, dflt.kd_hi), lo=spec["kd_lo"].lo, hi=spec["kd_hi"].hi)
    for key, (lo, hi) in (("kp_range", kp_range), ("kd_range", kd_range)):
        if not lo <= 1.0 <= hi:
            raise ad.error(key, f"must contain 1 (the nominal gain), got [{lo:g}, {hi:g}]")
    adaptive = AdaptiveGains(gamma_scale=_number(ad, "gamma_scale", spec["gamma_scale"], dflt.gamma_scale),
                             sigma=_number(ad, "sigma", spec["sigma"], dflt.sigma),
                             kp_lo=kp_range[0], kp_hi=kp_range[1], kd_lo=kd_range[0], kd_hi=kd_range[1],
                             enabled=ad.boolean("enabled", True))
    ad.reject_unknown()
    top = dict(_tunables(CascadeGains))
    out = CascadeGains(name=s.string("name"), channels=channels, smc=smc, adaptive=adaptive,
                       tilt_max_deg=_number(s, "tilt_max_deg", top["tilt_max_deg"], 30.0),
                       att_ff_tau_s=_number(s, "att_ff_tau_s", top["att_ff_tau_s"], 0.1))
    s.reject_unknown()
    return out
