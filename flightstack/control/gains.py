"""Typed controller gains and the per-airframe preset files that hold them.

Preset files (`presets/*.yaml`) give each channel either a bandwidth `wc` (Kp = wc^2, Kd = 2 wc)
or `kp`/`kd` directly, plus the LESO bandwidth `w0`, `b0`, and the tracking-differentiator and
rate-limit settings. The PID baseline is derived per channel from the same bandwidth (a triple
pole at -wc/1.5) unless given. The parameter registry maps its parameters onto these fields.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

from quadcommon.config import Section, find_named, load_file

PRESET_DIR = Path(__file__).parent / "presets"
CHANNELS = ("x", "y", "z", "roll", "pitch", "yaw")
POSITION_CHANNELS = ("x", "y", "z")
INF = float("inf")


@dataclass(frozen=True)
class ChannelGains:
    kp: float                 # 1/s^2, PD proportional gain on (r - z1)
    kd: float                 # 1/s, PD derivative gain on (r' - z2)
    w0: float                 # rad/s, LESO bandwidth
    b0: float = 1.0           # input gain of the channel model y'' = f + b0 u
    td_r: float = 0.0         # tracking differentiator acceleration bound (unit/s^2); 0 = off
    td_h: float = 0.0         # tracking differentiator filter factor h0 (s); 0 = control period
    rate_max: float = INF     # attitude channels: limit of the P part's rate demand (rad/s)
    pid_kp: float = 0.0       # PID baseline gains (1/s^2, 1/s^3, 1/s)
    pid_ki: float = 0.0
    pid_kd: float = 0.0


@dataclass(frozen=True)
class SmcGains:
    """Outer sliding-mode loop of one position channel (eqs. 12-17 as read in CONTROL.md):
    S = c d1 + d2, u_I = r'' - clamp(k_s S, -lam, lam), i.e. lam sat(S / Phi) with Phi = lam/k_s."""
    c: float      # 1/s, sliding-surface slope
    k_s: float    # 1/s, slope of the reaching law inside the boundary layer (= kappa Kd0)
    lam: float    # m/s^2, switching gain; inf = no boundary (linear reaching law)


@dataclass(frozen=True)
class AdaptiveGains:
    """Bounded Lyapunov-gradient adaptation of the inner PD gains (replaces eqs. 25-28):
    Kp' = gamma_p S d1 - sigma (Kp - Kp0),  Kd' = gamma_d S d2 - sigma (Kd - Kd0),
    gamma = gamma_scale x the nominal gain, projected onto [lo, hi] x nominal, frozen while
    the actuators saturate."""
    gamma_scale: float = 20.0
    sigma: float = 0.5
    kp_lo: float = 0.6
    kp_hi: float = 1.3
    kd_lo: float = 1.0
    kd_hi: float = 1.5
    enabled: bool = True


@dataclass(frozen=True)
class CascadeGains:
    name: str
    channels: dict[str, ChannelGains]
    smc: dict[str, SmcGains]
    adaptive: AdaptiveGains = field(default_factory=AdaptiveGains)
    tilt_max_deg: float = 30.0        # attitude reference tilt limit
    pos_gain_scale: float = 1.0       # multiplies position-channel Kp and Kd (LADRC x1.3 baseline)
    att_ff_tau_s: float = 0.1         # roll/pitch reference-rate feed-forward filter; < 0 = off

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


def load_preset(name_or_path: str) -> CascadeGains:
    """Load a gain preset by name (`iris`, `paper`, `paper-table`) or by file path."""
    return parse_preset(load_file(find_named(name_or_path, PRESET_DIR, "gain preset")))


def _channel(s: Section, name: str) -> ChannelGains:
    s.allow_only("wc", "kp", "kd", "w0", "b0", "td_r", "td_h", "rate_max", "pid_kp", "pid_ki", "pid_kd")
    if s.has("wc"):
        if s.has("kp") or s.has("kd"):
            raise s.error("wc", "give either wc or kp/kd, not both")
        wc = s.number("wc", lo=0.0, lo_open=True, hi=1000.0)
        kp, kd = wc * wc, 2.0 * wc
    else:
        kp = s.number("kp", lo=0.0, lo_open=True, hi=1e6)
        kd = s.number("kd", lo=0.0, lo_open=True, hi=1e4)
        wc = math.sqrt(kp)
    w = wc / 1.5   # PID baseline: triple pole at -wc/1.5
    g = ChannelGains(
        kp=kp, kd=kd,
        w0=s.number("w0", lo=0.0, lo_open=True, hi=1e4),
        b0=s.number("b0", 1.0, lo=0.0, lo_open=True, hi=1e4),
        td_r=s.number("td_r", 0.0, lo=0.0, hi=1e4),
        td_h=s.number("td_h", 0.0, lo=0.0, hi=10.0),
        rate_max=s.number("rate_max", INF, lo=0.0, lo_open=True, allow_inf=True),
        pid_kp=s.number("pid_kp", 3.0 * w * w, lo=0.0),
        pid_ki=s.number("pid_ki", w ** 3, lo=0.0),
        pid_kd=s.number("pid_kd", 3.0 * w, lo=0.0),
    )
    s.reject_unknown()
    return g


def parse_preset(s: Section) -> CascadeGains:
    s.allow_only("name", "channels", "smc", "adaptive", "tilt_max_deg", "att_ff_tau_s")
    ch = s.section("channels")
    ch.allow_only(*CHANNELS)
    channels = {}
    for name in CHANNELS:
        channels[name] = _channel(ch.section(name), name)
    ch.reject_unknown()
    smc_s = s.section("smc")
    smc_s.allow_only("lambda", "kappa", *POSITION_CHANNELS)
    smc = {}
    for axis in POSITION_CHANNELS:
        g = channels[axis]
        if smc_s.has(axis):
            a = smc_s.section(axis)
            a.allow_only("c", "k_s", "lambda")
            smc[axis] = SmcGains(c=a.number("c", lo=0.0, lo_open=True),
                                 k_s=a.number("k_s", lo=0.0),
                                 lam=a.number("lambda", lo=0.0, lo_open=True, allow_inf=True))
            a.reject_unknown()
    lam = smc_s.number("lambda", 0.3, lo=0.0, lo_open=True, allow_inf=True)
    kappa = smc_s.number("kappa", 0.3, lo=0.0)
    for axis in POSITION_CHANNELS:
        if axis not in smc:
            g = channels[axis]
            smc[axis] = SmcGains(c=g.kp / g.kd, k_s=kappa * g.kd, lam=lam)
    smc_s.reject_unknown()
    ad = s.section("adaptive", None)
    ad.allow_only("gamma_scale", "sigma", "kp_range", "kd_range", "enabled")
    kp_range = ad.vector("kp_range", 2, (0.6, 1.3), lo=0.0, lo_open=True, hi=100.0)
    kd_range = ad.vector("kd_range", 2, (1.0, 1.5), lo=0.0, lo_open=True, hi=100.0)
    for key, (lo, hi) in (("kp_range", kp_range), ("kd_range", kd_range)):
        if not lo <= 1.0 <= hi:
            raise ad.error(key, f"must contain 1 (the nominal gain), got [{lo:g}, {hi:g}]")
    adaptive = AdaptiveGains(gamma_scale=ad.number("gamma_scale", 20.0, lo=0.0, hi=1e6),
                             sigma=ad.number("sigma", 0.5, lo=0.0, hi=1e3),
                             kp_lo=kp_range[0], kp_hi=kp_range[1],
                             kd_lo=kd_range[0], kd_hi=kd_range[1],
                             enabled=ad.boolean("enabled", True))
    ad.reject_unknown()
    out = CascadeGains(name=s.string("name"), channels=channels, smc=smc, adaptive=adaptive,
                       tilt_max_deg=s.number("tilt_max_deg", 30.0, lo=1.0, hi=80.0),
                       att_ff_tau_s=s.number("att_ff_tau_s", 0.1, lo=-1.0, hi=1.0))
    s.reject_unknown()
    return out
