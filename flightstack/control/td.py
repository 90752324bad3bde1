"""Han's tracking differentiator as a reference pre-filter (Table 2's r and h).

Tracking-error form (CONTROL.md): the filter follows the reference r with its derivative and
second derivative fed forward, so a moving reference is tracked without lag while a step is
turned into a move of bounded acceleration r_speed:
    a  = fhan(v1 - r, v2 - r', r_speed, h0) + r''
    v1 += T v2,  v2 += T a
Initialise it at the measured state (`reset`), so that a mission starting away from the vehicle
starts smoothly.
"""
from __future__ import annotations

import math

from quadcommon.frames import wrap_pi


def fhan(x1: float, x2: float, r: float, h0: float) -> float:
    """Han's time-optimal synthesis function: the acceleration (bounded by r) that brings the
    double integrator (x1, x2) to the origin, with h0 the filter (precision) factor."""
    d = r * h0
    d0 = h0 * d
    y = x1 + h0 * x2
    if abs(y) > d0:
        a0 = math.sqrt(d * d + 8.0 * r * abs(y))
        a = x2 + 0.5 * (a0 - d) * (1.0 if y > 0.0 else -1.0)
    else:
        a = x2 + y / h0
    if abs(a) > d:
        return -r * (1.0 if a > 0.0 else -1.0)
    return -r * a / d


class TrackingDifferentiator:
    """Pre-filter for one channel. r_speed <= 0 disables it (the raw reference passes through).
    `wrap=True` for angles: the tracking error is wrapped to [-pi, pi)."""

    __slots__ = ("r_speed", "h0", "dt", "v1", "v2", "a", "wrap")

    def __init__(self, r_speed: float, h0: float, dt: float, wrap: bool = False):
        self.wrap = wrap
        self.v1 = self.v2 = self.a = 0.0
        self.configure(r_speed, h0, dt)

    def configure(self, r_speed: float, h0: float, dt: float) -> None:
        self.r_speed = r_speed
        self.dt = dt
        self.h0 = h0 if h0 > 0.0 else dt

    @property
    def enabled(self) -> bool:
        return self.r_speed > 0.0

    def reset(self, v1: float, v2: float = 0.0) -> None:
        self.v1, self.v2, self.a = v1, v2, 0.0

    def update(self, r: float, rdot: float = 0.0, rddot: float = 0.0) -> tuple[float, float, float]:
        """Filter one sample; returns (v1, v2, a), the reference, rate and acceleration to track
        now, and advances the filter by one period."""
        if self.r_speed <= 0.0:
            self.v1, self.v2, self.a = r, rdot, rddot
            return r, rdot, rddot
        v1, v2 = self.v1, self.v2
        e = v1 - r
        if self.wrap:
            e = wrap_pi(e)
        a = fhan(e, v2 - rdot, self.r_speed, self.h0) + rddot
        dt = self.dt
        nv1 = v1 + dt * v2
        if self.wrap:
            nv1 = wrap_pi(nv1)
        self.v1 = nv1
        self.v2 = v2 + dt * a
        self.a = a
        return v1, v2, a
