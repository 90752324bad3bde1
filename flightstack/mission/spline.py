"""A cubic spline through timed points, evaluated in scalar Python (position, velocity and
acceleration) so that sampling it every control tick costs microseconds.

scipy fits it once (not-a-knot ends with four points or more, natural ends with three, a
straight line with two); the per-tick evaluation is a bisection and three Horner steps.
scipy.interpolate is imported by the first fit, not with this module: it costs about half a
second, and a flight controller that flies no spline never needs it.
"""
from __future__ import annotations

from bisect import bisect_right

import numpy as np


class TimedSpline:
    def __init__(self, times: list[float], points: list[tuple[float, float, float]]):
        if len(times) < 2:
            raise ValueError("a spline needs at least two points")
        t = np.asarray(times, dtype=float)
        if np.any(np.diff(t) <= 0.0):
            raise ValueError("spline times must increase")
        p = np.asarray(points, dtype=float)
        if len(t) == 2:
            v = (p[1] - p[0]) / (t[1] - t[0])
            coeffs = np.zeros((4, 1, 3))
            coeffs[2, 0] = v
            coeffs[3, 0] = p[0]
        else:
            from scipy.interpolate import CubicSpline     # (module docstring: lazily)
            bc = "not-a-knot" if len(t) >= 4 else "natural"
            coeffs = CubicSpline(t, p, bc_type=bc, axis=0).c     # shape (4, n-1, 3)
        self.t = [float(x) for x in t]
        # per segment: ((a, b, c, d) for x, y, z) with value a dt^3 + b dt^2 + c dt + d
        self.seg = [tuple(tuple(float(coeffs[k, i, ax]) for k in range(4)) for ax in range(3))
                    for i in range(len(t) - 1)]
        self.end = tuple(float(v) for v in p[-1])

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
