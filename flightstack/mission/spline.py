"""A cubic spline through timed points, evaluated in scalar Python (position, velocity and
acceleration) so that sampling it every control tick costs microseconds.

It is fitted once: not-a-knot ends with four points or more, natural ends with three, a
straight line with two. The fit is scipy.interpolate.CubicSpline's, operation for operation in
scalar Python (`_fit`: its tridiagonal system for the knot slopes, solved as LAPACK's dgtsv
solves it, pivoting included, then its Hermite coefficients), so that the flight controller
need not import scipy (half a second of its start-up); tests/test_spline.py checks the
coefficients against scipy's bit for bit. The per-tick evaluation is a bisection and three
Horner steps.
"""
from __future__ import annotations

import math
from bisect import bisect_right


class TimedSpline:
    def __init__(self, times: list[float], points: list[tuple[float, float, float]]):
        if len(times) < 2:
            raise ValueError("a spline needs at least two points")
        t = [float(x) for x in times]
        if any(b - a <= 0.0 for a, b in zip(t, t[1:])):
            raise ValueError("spline times must increase")
        p = [tuple(float(v) for v in pt) for pt in points]
        if len(p) != len(t) or any(len(pt) != 3 for pt in p):
            raise ValueError("a spline needs one 3-D point per time")
        if len(t) == 2:
            dt = t[1] - t[0]
            v = [(p[1][ax] - p[0][ax]) / dt for ax in range(3)]
            self.seg = [tuple((0.0, 0.0, v[ax], p[0][ax]) for ax in range(3))]
        else:
            if not all(math.isfinite(x) for x in t) or not all(math.isfinite(v) for pt in p for v in pt):
                raise ValueError("spline times and points must be finite")
            self.seg = _fit(t, p, not_a_knot=len(t) >= 4)
        self.t = t
        # per segment: ((a, b, c, d) for x, y, z) with value a dt^3 + b dt^2 + c dt + d
        self.end = p[-1]

    def sample(self, t: float):
        """(pos, vel, acc) at time t; before the first point it holds the first point, after
        the last it holds the last (zero velocity and acceleration)."""
        ts = self.t
        if t <= ts[0]:
            s = self.seg[0]
            return (s[0][3], s[1][3], s[2][3]), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        if t >= ts[-1]:
            return self.end, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        i = bisect_right(ts, t) - 1
        dt = t - ts[i]
        pos, vel, acc = [], [], []
        for a, b, c, d in self.seg[i]:
            pos.append(((a * dt + b) * dt + c) * dt + d)
            vel.append((3.0 * a * dt + 2.0 * b) * dt + c)
            acc.append(6.0 * a * dt + 2.0 * b)
        return tuple(pos), tuple(vel), tuple(acc)


def _fit(x: list[float], y: list[tuple[float, float, float]], not_a_knot: bool):
    """The segments' coefficients ((a, b, c, d) per axis) of scipy's CubicSpline(x, y,
    bc_type="not-a-knot" or "natural", axis=0), n >= 3 (n >= 4 for not-a-knot), computed with
    the same floating-point operations in the same order."""
    n = len(x)
    dx = [x[i + 1] - x[i] for i in range(n - 1)]
    slope = [[(y[i + 1][k] - y[i][k]) / dx[i] for k in range(3)] for i in range(n - 1)]
    # the banded system for the knot slopes s: sub-diagonal dl, diagonal d, super-diagonal du
    d = [0.0] * n
    du = [0.0] * (n - 1)
    dl = [0.0] * (n - 1)
    b = [[0.0, 0.0, 0.0] for _ in range(n)]
    for i in range(1, n - 1):
        d[i] = 2.0 * (dx[i - 1] + dx[i])
        du[i] = dx[i - 1]
        dl[i - 1] = dx[i]
        b[i] = [3.0 * (dx[i] * slope[i - 1][k] + dx[i - 1] * slope[i][k]) for k in range(3)]
    if not_a_knot:
        d[0] = dx[1]
        du[0] = h = x[2] - x[0]
        b[0] = [((dx[0] + 2.0 * h) * dx[1] * slope[0][k] + dx[0] * dx[0] * slope[1][k]) / h for k in range(3)]
        d[n - 1] = dx[-2]
        dl[n - 2] = h = x[-1] - x[-3]
        b[n - 1] = [(dx[-1] * dx[-1] * slope[-2][k] + (2.0 * h + dx[-1]) * dx[-2] * slope[-1][k]) / h
                    for k in range(3)]
    else:                                   # natural: zero second derivative at both ends
        d[0] = 2.0 * dx[0]
        du[0] = dx[0]
        b[0] = [-0.0 * dx[0] * dx[0] + 3.0 * (y[1][k] - y[0][k]) for k in range(3)]
        d[n - 1] = 2.0 * dx[-1]
        dl[n - 2] = dx[-1]
        b[n - 1] = [0.0 * dx[-1] * dx[-1] + 3.0 * (y[-1][k] - y[-2][k]) for k in range(3)]
    s = _gtsv(dl, d, du, b)
    segs = []
    for i in range(n - 1):
        h, s0, s1, sl = dx[i], s[i], s[i + 1], slope[i]
        axes = []
        for k in range(3):
            t = (s0[k] + s1[k] - 2.0 * sl[k]) / h
            axes.append((t / h, (sl[k] - s0[k]) / h - t, s0[k], y[i][k]))
        segs.append(tuple(axes))
    return segs


def _gtsv(dl: list[float], d: list[float], du: list[float], b: list[list[float]]) -> list[list[float]]:
    """Solve the tridiagonal system (dl, d, du) s = b for several right-hand sides (the rows of
    b), as LAPACK's dgtsv does: Gaussian elimination with partial pivoting, then the back
    substitution. The lists are overwritten; returns b, now s."""
    n = len(d)
    nrhs = len(b[0])
    for i in range(n - 1):
        last = i == n - 2
        if abs(d[i]) >= abs(dl[i]):         # no row interchange
            if d[i] == 0.0:
                raise ValueError("singular spline system")
            fact = dl[i] / d[i]
            d[i + 1] = d[i + 1] - fact * du[i]
            bi, bn = b[i], b[i + 1]
            for j in range(nrhs):
                bn[j] = bn[j] - fact * bi[j]
            if not last:
                dl[i] = 0.0
        else:                               # interchange rows i and i + 1
            fact = d[i] / dl[i]
            d[i] = dl[i]
            temp = d[i + 1]
            d[i + 1] = du[i] - fact * temp
            if not last:
                dl[i] = du[i + 1]
                du[i + 1] = -fact * dl[i]
            du[i] = temp
            bi, bn = b[i], b[i + 1]
            for j in range(nrhs):
                temp = bi[j]
                bi[j] = bn[j]
                bn[j] = temp - fact * bn[j]
    if d[n - 1] == 0.0:
        raise ValueError("singular spline system")
    for j in range(nrhs):
        b[n - 1][j] = b[n - 1][j] / d[n - 1]
        b[n - 2][j] = (b[n - 2][j] - du[n - 2] * b[n - 1][j]) / d[n - 2]
        for i in range(n - 3, -1, -1):
            b[i][j] = (b[i][j] - du[i] * b[i + 1][j] - dl[i] * b[i + 2][j]) / d[i]
    return b
