"""Reference trajectories the navigator hands to the controller, sampled at any time.

A `Leg` is a straight line from p0 to p1 flown with a trapezoidal speed profile (bounded speed
and acceleration), giving position, velocity and acceleration feed-forward. It may start
moving (`v0_m_s`, along the line), so that a leg re-planned mid-flight at a new cruise speed
(`Leg.replanned`, DO_CHANGE_SPEED) continues the reference with no jump in position or velocity.
A `Hold` is a fixed point. `Profile` is the 1-D speed profile both a leg and an orbit's arc use.
All in world ENU metres and seconds.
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

    def replanned(self, t: float, v_max: float) -> "Hold":
        """A point has no speed to change."""
        return self


class Profile:
    """Distance along a path of `length_m` (math.inf: a path that never ends), starting at speed
    v0_m_s >= 0, cruising at v_max (m/s), ending at rest; speed changes at a_max (m/s^2).

    Phases: v0 -> cruise speed at +-a_max, cruise, brake to rest. The cruise speed is v_max, or
    the peak of a triangular profile on a path too short to reach it. A start faster than the
    path allows braking from at a_max (not the case for a re-planned leg, whose remaining length
    always covers its braking distance) brakes harder, at v0^2 / (2 length)."""

    __slots__ = ("length", "v0", "v", "a1", "t1", "s1", "t2", "a3", "duration")

    def __init__(self, length_m: float, v_max: float, a_max: float, v0_m_s: float = 0.0):
        length = self.length = length_m
        v0 = self.v0 = max(0.0, v0_m_s)
        a = a_max
        self.a3 = a
        if length <= 0.0 or (v0 == 0.0 and length < 1e-12):
            self.v = self.a1 = self.t1 = self.s1 = self.t2 = self.duration = 0.0
            return
        if v0 * v0 > 2.0 * a * length:            # cannot brake at a_max: brake harder, at once
            vc = v0
            self.a3 = v0 * v0 / (2.0 * length)
        elif v0 > v_max:
            vc = v_max
        else:
            vc = min(v_max, math.sqrt(a * length + 0.5 * v0 * v0))
        self.v = vc
        self.a1 = a if vc >= v0 else -a
        self.t1 = abs(vc - v0) / a
        self.s1 = v0 * self.t1 + 0.5 * self.a1 * self.t1 * self.t1
        s3 = vc * vc / (2.0 * self.a3)
        self.t2 = max(0.0, length - self.s1 - s3) / vc if vc > 0.0 else 0.0
        self.duration = self.t1 + self.t2 + (vc / self.a3 if vc > 0.0 else 0.0)

    def along(self, tau: float) -> tuple[float, float, float]:
        """(distance m, speed m/s, acceleration m/s^2) at tau seconds after the start."""
        if tau <= 0.0:
            return 0.0, self.v0, 0.0
        if tau >= self.duration:
            return self.length, 0.0, 0.0
        t1 = self.t1
        if tau < t1:
            a1 = self.a1
            return self.v0 * tau + 0.5 * a1 * tau * tau, self.v0 + a1 * tau, a1
        if tau < t1 + self.t2:
            return self.s1 + self.v * (tau - t1), self.v, 0.0
        a3 = self.a3
        r = self.duration - tau
        return self.length - 0.5 * a3 * r * r, a3 * r, -a3


class Leg:
    """p0 -> p1 starting at t0_s, cruising at v_max (m/s) with acceleration a_max (m/s^2),
    moving at v0_m_s along p0 -> p1 at the start (default: from rest)."""

    __slots__ = ("p0", "p1", "t0", "u", "length", "a", "profile")

    def __init__(self, p0: Vec3, p1: Vec3, t0_s: float, v_max: float, a_max: float, v0_m_s: float = 0.0):
        self.p0, self.p1, self.t0 = tuple(p0), tuple(p1), t0_s
        self.a = a_max
        d = (p1[0] - p0[0], p1[1] - p0[1], p1[2] - p0[2])
        self.length = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        if self.length < 1e-9:
            self.u = ZERO
            self.profile = Profile(0.0, v_max, a_max)
            return
        self.u = (d[0] / self.length, d[1] / self.length, d[2] / self.length)
        self.profile = Profile(self.length, v_max, a_max, v0_m_s)

    @property
    def v(self) -> float:
        """The cruise speed (m/s)."""
        return self.profile.v

    @property
    def duration(self) -> float:
        return self.profile.duration

    def sample(self, t: float) -> Sample:
        s, sd, sdd = self.profile.along(t - self.t0)
        u, p0 = self.u, self.p0
        return Sample((p0[0] + s * u[0], p0[1] + s * u[1], p0[2] + s * u[2]),
                      (sd * u[0], sd * u[1], sd * u[2]), (sdd * u[0], sdd * u[1], sdd * u[2]))

    def done(self, t: float) -> bool:
        return t - self.t0 >= self.profile.duration

    @property
    def end(self) -> Vec3:
        return self.p1

    def replanned(self, t: float, v_max: float) -> "Leg":
        """The rest of this leg from time t at a new cruise speed: it starts where this one is at
        t, as fast (so position and velocity are continuous), and the acceleration stays within
        a_max. A finished leg is kept."""
        if self.done(t) or self.length < 1e-9:
            return self
        s, sd, _ = self.profile.along(t - self.t0)
        u, p0 = self.u, self.p0
        here = (p0[0] + s * u[0], p0[1] + s * u[1], p0[2] + s * u[2])
        return Leg(here, self.p1, t, v_max, self.a, v0_m_s=sd)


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
