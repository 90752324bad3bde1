"""The per-degree-of-freedom controllers of the cascades, behind one interface.

Every channel is a pure step object (STYLE.md):

    Channel(gains, name, dt)              name: x, y, z, roll, pitch or yaw
    update(y, ydot, u_real, r, rd, rdd, saturated) -> u
    observe(y, ydot, u_real)              a tick on which the channel's output is not used (the
                                          cascade flies an attitude target): the observer is fed
                                          as usual and the pre-filter follows the measurement
    reset(y, ydot)
    configure(gains, dt)                  new gains from the next update on, bumpless
    snapshot() -> ChannelSnapshot

with `gains` the whole CascadeGains (each channel takes its own part of it),
y the measured value (m or rad), ydot its measured rate, u_real the input realised over
the interval that just ended (after the mixer's limits and the actuator model: what the
observers are fed), the raw reference r with its rate and acceleration, and `saturated` whether
the actuators saturated on the last tick (anti-windup and the adaptation's freeze). Each channel
uses what its law needs: LADRC the realised input, PID the measured rate. u is a virtual
acceleration (m/s^2 or rad/s^2, b0 = 1).

Classical LADRC (the baseline):
    u = [Kp (r - z1) + Kd (r' - z2) + r'' - z3] / b0
Attitude channels rate-limit their P part (rate_max):
    u = [Kd (sat_wmax((Kp/Kd)(r - z1) + r') - z2) + r'' - z3] / b0
SMC&A-LADRC position channels (eqs. 12-17 and 23-24 as read in CONTROL.md):
    u = [u_I + K^p (r - z1) + K^d (r' - z2) - z3] / b0,  u_I from the sliding surface,
    K^p, K^d adapted within bounds.
PID baseline (PX4-style): the same reference pre-filter, PID on the measured state, conditional
integration as anti-windup; gains place a triple pole at -wc/1.5.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from quadcommon.frames import wrap_pi
from flightstack.control.adaptive import AdaptivePd
from flightstack.control.gains import POSITION_CHANNELS, CascadeGains
from flightstack.control.leso import Leso, ReducedLeso
from flightstack.control.smc import SlidingSurface
from flightstack.control.td import TrackingDifferentiator

_INF = math.inf


class ChannelSnapshot(NamedTuple):
    disturbance: float        # the LESO's total-disturbance estimate z3 (PID: what its integral cancels)
    kp: float                 # the PD gains in force (adapted, for SMC&A-LADRC)
    kd: float
    surface: float            # the sliding variable S (0 for channels without one)


def _observer(g, name: str):
    """The observer class of a channel: position channels take ChannelGains.observer (fixed
    when the channel is built; the flight core rebuilds the cascade for a change, at the next
    arming); attitude channels always the full-order LESO (the gyro measures body rates, not the
    Euler-angle rates the channel tracks)."""
    return ReducedLeso if name in POSITION_CHANNELS and g.observer == 1 else Leso


def _rate_limited_pd(kp: float, kd: float, rate_max: float, e: float, v2: float, ydot: float) -> float:
    if rate_max == _INF:
        return kp * e + kd * (v2 - ydot)
    wd = kp / kd * e + v2
    wd = rate_max if wd > rate_max else (-rate_max if wd < -rate_max else wd)
    return kd * (wd - ydot)


class LadrcChannel:
    """Classical LADRC: LESO + tracking differentiator + PD law."""

    __slots__ = ("name", "leso", "td", "kp", "kd", "b0", "rate_max", "wrap", "dt", "u")

    def __init__(self, gains: CascadeGains, name: str, dt: float):
        g = gains.channel(name)
        self.name = name
        self.wrap = name == "yaw"
        self.leso = _observer(g, name)(g.w0, g.b0, dt, wrap=self.wrap)
        self.td = TrackingDifferentiator(g.td_r, g.td_h, dt, wrap=self.wrap)
        self.u = 0.0
        self.configure(gains, dt)

    def configure(self, gains: CascadeGains, dt: float) -> None:
        """New gains take effect on the next update; observer and filter states are kept."""
        g = gains.channel(self.name)
        self.kp, self.kd, self.b0, self.rate_max, self.dt = g.kp, g.kd, g.b0, g.rate_max, dt
        self.leso.configure(g.w0, g.b0, dt)
        self.td.configure(g.td_r, g.td_h, dt)

    def reset(self, y: float, ydot: float = 0.0) -> None:
        """Bumpless start at the measured state (ArduPilot's reset_eso)."""
        self.leso.reset(y, ydot, 0.0)
        self.td.reset(y, ydot)
        self.u = 0.0

    def observe(self, y: float, ydot: float, u_real: float) -> None:
        self.leso.update(y, u_real, ydot)
        self.td.reset(y, ydot)
        self.u = u_real

    def update(self, y: float, ydot: float, u_real: float, r: float, rd: float, rdd: float,
               saturated: bool) -> float:
        leso = self.leso
        leso.update(y, u_real, ydot)
        v1, v2, a = self.td.update(r, rd, rdd)
        e = v1 - leso.z1
        if self.wrap:
            e = wrap_pi(e)
        u = _rate_limited_pd(self.kp, self.kd, self.rate_max, e, v2, leso.z2)
        u = (u + a - leso.z3) / self.b0
        self.u = u
        return u

    def snapshot(self) -> ChannelSnapshot:
        return ChannelSnapshot(self.leso.z3, self.kp, self.kd, 0.0)


class SmcAladrcChannel:
    """Position channel of the paper's cascade: outer SMC, inner adaptive LADRC."""

    __slots__ = ("name", "leso", "td", "surface", "adapt", "b0", "dt", "u")

    def __init__(self, gains: CascadeGains, name: str, dt: float):
        g = gains.channel(name)
        self.name = name
        self.leso = _observer(g, name)(g.w0, g.b0, dt)
        self.td = TrackingDifferentiator(g.td_r, g.td_h, dt)
        self.surface = SlidingSurface(gains.smc[name])
        self.adapt = AdaptivePd(g.kp, g.kd, gains.adaptive)
        self.u = 0.0
        self.b0, self.dt = g.b0, dt

    def configure(self, gains: CascadeGains, dt: float) -> None:
        g = gains.channel(self.name)
        self.b0, self.dt = g.b0, dt
        self.leso.configure(g.w0, g.b0, dt)
        self.td.configure(g.td_r, g.td_h, dt)
        self.surface.configure(gains.smc[self.name])
        self.adapt.configure(g.kp, g.kd, gains.adaptive)

    def reset(self, y: float, ydot: float = 0.0) -> None:
        self.leso.reset(y, ydot, 0.0)
        self.td.reset(y, ydot)
        self.adapt.reset()
        self.surface.s = 0.0
        self.u = 0.0

    def observe(self, y: float, ydot: float, u_real: float) -> None:
        self.leso.update(y, u_real, ydot)
        self.td.reset(y, ydot)
        self.surface.s = 0.0           # no tracking error while the position is not controlled
        self.u = u_real

    def update(self, y: float, ydot: float, u_real: float, r: float, rd: float, rdd: float,
               saturated: bool) -> float:
        leso = self.leso
        leso.update(y, u_real, ydot)
        v1, v2, a = self.td.update(r, rd, rdd)
        d1 = leso.z1 - v1
        d2 = leso.z2 - v2
        u_i = self.surface.update(d1, d2, a)
        kp, kd = self.adapt.update(self.surface.s, d1, d2, self.dt, saturated)
        u = (u_i - kp * d1 - kd * d2 - leso.z3) / self.b0
        self.u = u
        return u

    def snapshot(self) -> ChannelSnapshot:
        return ChannelSnapshot(self.leso.z3, self.adapt.kp, self.adapt.kd, self.surface.s)


class PidChannel:
    """PID baseline on the measured state and rate."""

    __slots__ = ("name", "td", "kp", "ki", "kd", "rate_max", "wrap", "dt", "integ", "u")

    def __init__(self, gains: CascadeGains, name: str, dt: float):
        g = gains.channel(name)
        self.name = name
        self.wrap = name == "yaw"
        self.td = TrackingDifferentiator(g.td_r, g.td_h, dt, wrap=self.wrap)
        self.integ = 0.0
        self.u = 0.0
        self.configure(gains, dt)

    def configure(self, gains: CascadeGains, dt: float) -> None:
        g = gains.channel(self.name)
        self.kp, self.ki, self.kd, self.rate_max, self.dt = g.pid_kp, g.pid_ki, g.pid_kd, g.rate_max, dt
        self.td.configure(g.td_r, g.td_h, dt)

    def reset(self, y: float, ydot: float = 0.0) -> None:
        self.td.reset(y, ydot)
        self.integ = 0.0
        self.u = 0.0

    def observe(self, y: float, ydot: float, u_real: float) -> None:
        self.td.reset(y, ydot)         # the integral keeps what it had learnt (a PID has no observer)
        self.u = u_real

    def update(self, y: float, ydot: float, u_real: float, r: float, rd: float, rdd: float,
               saturated: bool) -> float:
        v1, v2, a = self.td.update(r, rd, rdd)
        e = v1 - y
        if self.wrap:
            e = wrap_pi(e)
        u = _rate_limited_pd(self.kp, self.kd, self.rate_max, e, v2, ydot)
        # conditional integration: no integrating further into a saturation
        if not (saturated and e * self.u > 0.0):
            self.integ += e * self.dt
        u += self.ki * self.integ + a
        self.u = u
        return u

    def snapshot(self) -> ChannelSnapshot:
        return ChannelSnapshot(-self.ki * self.integ, self.kp, self.kd, 0.0)
