"""Reference trajectories the navigator hands to the controller, sampled at any time.

A `Leg` is a straight line from p0 to p1 flown with a trapezoidal speed profile (bounded speed
and acceleration), giving position, velocity and acceleration feed-forward. A `Hold` is a fixed
point. All in world ENU metres and seconds.
"""
from __future__ import annotations

import math
from typing import NamedTuple

Vec3 = tuple[float, float, float]
ZERO: Vec3 = (0.0, 0.0, 0.0)


class Sample(NamedTuple):
    pos: Vec3
    vel: Vec3
    acc: Vec3


class Hold:
    __slots__ = ("p",)

    def __init__(self, p: Vec3):
        self.p = tuple(p)

    def sample(self, t: float) -> Sample:
        return Sample(self.p, ZERO, ZERO)

    def done(self, t: float) -> bool:
        return True

    @property
    def end(self) -> Vec3:
        return self.p


class Leg:
    """p0 -> p1 starting at t0_s, cruising at v_max (m/s) with acceleration a_max (m/s^2)."""

    __slots__ = ("p0", "p1", "t0", "u", "length", "v", "a", "t_acc", "t_cruise", "duration")

    def __init__(self, p0: Vec3, p1: Vec3, t0_s: float, v_max: float, a_max: float):
        self.p0, self.p1, self.t0 = tuple(p0), tuple(p1), t0_s
        d = (p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2])
        self.length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        if self.length < 1e-9:
            self.u = ZERO
            self.v = self.a = self.t_acc = self.t_cruise = self.duration = 0.0
            return
        self.u = (d[0] / self.length, d[1] / self.length, d[2] / self.length)
        self.a = a_max
        # triangular profile if the leg is too short to reach v_max
        v = min(v_max, math.sqrt(a_max * self.length))
        self.v = v
        self.t_acc = v / a_max
        self.t_cruise = (self.length - v * self.t_acc) / v
        self.duration = 2.0 * self.t_acc + self.t_cruise

    def _along(self, t: float) -> tuple[float, float, float]:
        """(distance, speed, acceleration) along the leg at time t."""
        tau = t - self.t0
        if tau <= 0.0:
            return 0.0, 0.0, 0.0
        if tau >= self.duration:
            return self.length, 0.0, 0.0
        a, v, ta = self.a, self.v, self.t_acc
        if tau < ta:
            return 0.5 * a * tau * tau, a * tau, a
        s_acc = 0.5 * a * ta * ta
        if tau < ta + self.t_cruise:
            return s_acc + v * (tau - ta), v, 0.0
        r = self.duration - tau
        return self.length - 0.5 * a * r * r, a * r, -a

    def sample(self, t: float) -> Sample:
        s, sd, sdd = self._along(t)
        u, p0 = self.u, self.p0
        return Sample((p0[0] + s * u[0], p0[1] + s * u[1], p0[2] + s * u[2]),
                      (sd * u[0], sd * u[1], sd * u[2]), (sdd * u[0], sdd * u[1], sdd * u[2]))

    def done(self, t: float) -> bool:
        return t - self.t0 >= self.duration

    @property
    def end(self) -> Vec3:
        return self.p1


def leg_speed(p0: Vec3, p1: Vec3, v_xy: float, v_up: float, v_down: float) -> float:
    """Cruise speed along p0 -> p1 that keeps the horizontal part under v_xy and the vertical part
    under the climb or descent limit."""
    dx, dy, dz = p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2]
    length = math.sqrt(dx * dx + dy * dy + dz * dz)
    if length < 1e-9:
        return v_xy
    h = math.hypot(dx, dy) / length
    vert = abs(dz) / length
    limits = []
    if h > 1e-9:
        limits.append(v_xy / h)
    if vert > 1e-9:
        limits.append((v_up if dz > 0 else v_down) / vert)
    return min(limits)
