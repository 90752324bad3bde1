"""The mission spline's fit is scipy's CubicSpline, bit for bit (flightstack/mission/spline.py
computes it in scalar Python so that the flight controller does not import scipy)."""
from __future__ import annotations

import random
import struct

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from flightstack.mission.spline import TimedSpline


def _scipy_segments(times, points):
    t, p = np.asarray(times, dtype=float), np.asarray(points, dtype=float)
    if len(t) == 2:
        v = (p[1] - p[0]) / (t[1] - t[0])
        return [tuple((0.0, 0.0, float(v[ax]), float(p[0][ax])) for ax in range(3))]
    c = CubicSpline(t, p, bc_type="not-a-knot" if len(t) >= 4 else "natural", axis=0).c
    return [tuple(tuple(float(c[k, i, ax]) for k in range(4)) for ax in range(3)) for i in range(len(t) - 1)]


def _bits(segs):
    return [struct.pack("<d", v) for seg in segs for axis in seg for v in axis]


def _case(rng: random.Random):
    n = rng.choice([2, 3, 3, 4, 4, 5, 6, 8, 13, 40])
    t0 = rng.uniform(-100.0, 100.0)
    # holds from very short to long, so that the elimination pivots in some systems
    gaps = [rng.choice([rng.uniform(1e-3, 0.1), rng.uniform(0.1, 10.0), rng.uniform(10.0, 500.0)]) for _ in range(n - 1)]
    times = [t0]
    for g in gaps:
        times.append(times[-1] + g)
    scale = rng.choice([1e-3, 1.0, 50.0, 1e4])
    points = [tuple(rng.uniform(-scale, scale) for _ in range(3)) for _ in range(n)]
    return times, points


def test_fit_is_scipys_bit_for_bit():
    rng = random.Random(20261215)
    for _ in range(3000):
        times, points = _case(rng)
        assert _bits(TimedSpline(times, points).seg) == _bits(_scipy_segments(times, points)), (times, points)


def test_mission_like_splines_bit_for_bit():
    """Integer and half-second times with holds, as a mission's timed items give them."""
    rng = random.Random(7)
    for _ in range(500):
        n = rng.randint(2, 30)
        times, acc = [], 1.0
        for _ in range(n):
            times.append(acc)
            acc += rng.choice([0.5, 1.0, 2.0, 3.0, 5.0])
        points = [(rng.randint(-50, 50) * 0.5, rng.randint(-50, 50) * 0.5, rng.randint(1, 40) * 0.25) for _ in range(n)]
        assert _bits(TimedSpline(times, points).seg) == _bits(_scipy_segments(times, points))


def test_rejects_what_scipy_rejected():
    with pytest.raises(ValueError):
        TimedSpline([0.0], [(0.0, 0.0, 0.0)])
    with pytest.raises(ValueError):
        TimedSpline([0.0, 1.0, 1.0], [(0.0, 0.0, 0.0)] * 3)
    with pytest.raises(ValueError):
        TimedSpline([0.0, 1.0, 2.0], [(0.0, 0.0, 0.0), (float("nan"), 0.0, 0.0), (1.0, 1.0, 1.0)])
