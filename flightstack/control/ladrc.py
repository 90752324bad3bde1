"""LADRC channels: LESO + tracking differentiator + PD law, one per controlled degree of freedom.

Classical LADRC (the baseline):
    u = [Kp (r - z1) + Kd (r' - z2) + r'' - z3] / b0
Attitude channels rate-limit their P part (rate_max):
    u = [Kd (sat_wmax((Kp/Kd)(r - z1) + r') - z2) + r'' - z3] / b0
SMC&A-LADRC position channels (eqs. 12-17 and 23-24 as read in CONTROL.md):
    u = [u_I + K^p (r - z1) + K^d (r' - z2) - z3] / b0,  u_I from the sliding surface,
    K^p, K^d adapted within bounds.
"""
from __future__ import annotations

import math

from flightstack.control.adaptive import AdaptivePd
from flightstack.control.gains import AdaptiveGains, ChannelGains, SmcGains
from flightstack.control.leso import Leso
from flightstack.control.smc import SlidingSurface
from flightstack.control.td import TrackingDifferentiator

_TWO_PI = 2.0 * math.pi


class LadrcChannel:
    """One channel. `update` takes the measurement y, the input realised over the last interval,
    and the raw reference (r, r', r''); it returns the new command u."""

    __slots__ = ("leso", "td", "kp", "kd", "b0", "rate_max", "wrap", "dt", "u", "frozen")

    def __init__(self, g: ChannelGains, dt: float, wrap: bool = False):
        self.wrap = wrap
        self.leso = Leso(g.w0, g.b0, dt, wrap=wrap)
        self.td = TrackingDifferentiator(g.td_r, g.td_h, dt, wrap=wrap)
        self.u = 0.0
        self.frozen = False
        self.configure(g, dt)

    def configure(self, g: ChannelGains, dt: float) -> None:
        """New gains take effect on the next update; observer and filter states are kept."""
        self.kp, self.kd, self.b0, self.rate_max, self.dt = g.kp, g.kd, g.b0, g.rate_max, dt
        self.leso.configure(g.w0, g.b0, dt)
        self.td.configure(g.td_r, g.td_h, dt)

    def reset(self, y: float, ydot: float = 0.0) -> None:
        """Bumpless start at the measured state (ArduPilot's reset_eso)."""
        self.leso.reset(y, ydot, 0.0)
        self.td.reset(y, ydot)
        self.u = 0.0

    def _error(self, v1: float) -> float:
        e = v1 - self.leso.z1
        if self.wrap:
            e = (e + math.pi) % _TWO_PI - math.pi
        return e

    def update(self, y: float, u_real: float, r: float, rd: float = 0.0, rdd: float = 0.0) -> float:
        leso = self.leso
        leso.update(y, u_real)
        v1, v2, a = self.td.update(r, rd, rdd)
        e = self._error(v1)
        if self.rate_max == math.inf:
            u = self.kp * e + self.kd * (v2 - leso.z2)
        else:
            wd = self.kp / self.kd * e + v2
            wmax = self.rate_max
            wd = wmax if wd > wmax else (-wmax if wd < -wmax else wd)
            u = self.kd * (wd - leso.z2)
        u = (u + a - leso.z3) / self.b0
        self.u = u
        return u


class SmcAladrcChannel(LadrcChannel):
    """Position channel of the paper's cascade: outer SMC, inner adaptive LADRC."""

    __slots__ = ("surface", "adapt")

    def __init__(self, g: ChannelGains, smc: SmcGains, ad: AdaptiveGains, dt: float):
        self.surface = SlidingSurface(smc)
        self.adapt = AdaptivePd(g.kp, g.kd, ad)
        super().__init__(g, dt)

    def configure_all(self, g: ChannelGains, smc: SmcGains, ad: AdaptiveGains, dt: float) -> None:
        self.configure(g, dt)
        self.surface.configure(smc)
        self.adapt.configure(g.kp, g.kd, ad)

    def reset(self, y: float, ydot: float = 0.0) -> None:
        super().reset(y, ydot)
        self.adapt.reset()
        self.surface.s = 0.0

    def update(self, y: float, u_real: float, r: float, rd: float = 0.0, rdd: float = 0.0) -> float:
        leso = self.leso
        leso.update(y, u_real)
        v1, v2, a = self.td.update(r, rd, rdd)
        d1 = leso.z1 - v1
        d2 = leso.z2 - v2
        u_i = self.surface.update(d1, d2, a)
        kp, kd = self.adapt.update(self.surface.s, d1, d2, self.dt, self.frozen)
        u = (u_i - kp * d1 - kd * d2 - leso.z3) / self.b0
        self.u = u
        return u
