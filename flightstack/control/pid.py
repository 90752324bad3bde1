"""PID baseline channel (PX4-style cascade): the same reference pre-filter as the LADRC
channels, PID on the measured state, conditional integration as anti-windup.

Gains place a triple pole at -w with w = wc/1.5 (Kp = 3w^2, Ki = w^3, Kd = 3w), from the same
bandwidth as the LADRC channel. Attitude channels rate-limit the P part like LADRC does.
"""
from __future__ import annotations

import math

from flightstack.control.gains import ChannelGains
from flightstack.control.td import TrackingDifferentiator

_TWO_PI = 2.0 * math.pi


class PidChannel:
    __slots__ = ("td", "kp", "ki", "kd", "rate_max", "wrap", "dt", "integ", "u", "frozen")

    def __init__(self, g: ChannelGains, dt: float, wrap: bool = False):
        self.wrap = wrap
        self.td = TrackingDifferentiator(g.td_r, g.td_h, dt, wrap=wrap)
        self.integ = 0.0
        self.u = 0.0
        self.frozen = False
        self.configure(g, dt)

    def configure(self, g: ChannelGains, dt: float) -> None:
        self.kp, self.ki, self.kd, self.rate_max, self.dt = g.pid_kp, g.pid_ki, g.pid_kd, g.rate_max, dt
        self.td.configure(g.td_r, g.td_h, dt)

    def reset(self, y: float, ydot: float = 0.0) -> None:
        self.td.reset(y, ydot)
        self.integ = 0.0
        self.u = 0.0

    def update(self, y: float, ydot: float, r: float, rd: float = 0.0, rdd: float = 0.0) -> float:
        # Same signature as the LADRC channels, with the measured rate where they take the
        # realised input: the cascade passes either.
        """y and its measured rate ydot; `frozen` (set by the cascade) stops integration that
        would push further into saturation."""
        v1, v2, a = self.td.update(r, rd, rdd)
        e = v1 - y
        if self.wrap:
            e = (e + math.pi) % _TWO_PI - math.pi
        if self.rate_max == math.inf:
            u = self.kp * e + self.kd * (v2 - ydot)
        else:
            wd = self.kp / self.kd * e + v2
            wmax = self.rate_max
            wd = wmax if wd > wmax else (-wmax if wd < -wmax else wd)
            u = self.kd * (wd - ydot)
        if not (self.frozen and e * self.u > 0.0):
            self.integ += e * self.dt
        u += self.ki * self.integ + a
        self.u = u
        return u
