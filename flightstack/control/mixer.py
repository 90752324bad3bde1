"""Saturation-aware mixer: body wrench -> four motor thrusts, and the actuator model that tells
the observers what was actually realised.

Priorities when the request does not fit [0, Tmax] per motor (CONTROL.md):
  1. roll and pitch: scaled down together until their differential fits the thrust span;
  2. collective: shifted into the range that keeps every motor feasible;
  3. yaw: scaled by the largest k <= 1 that fits;
  4. clip.
"""
from __future__ import annotations

import numpy as np

from quadcommon.airframe import Airframe, lag_factors


class Mixer:
    __slots__ = ("tmax", "alloc", "inv", "_c", "saturated")

    def __init__(self, af: Airframe):
        self.tmax = af.thrust_max_n
        self.alloc = tuple(tuple(float(v) for v in row) for row in af.allocation())
        inv = np.linalg.inv(np.array(self.alloc))
        self.inv = tuple(tuple(float(v) for v in row) for row in inv)   # rows: motors
        self._c = tuple(row[0] for row in self.inv)                      # collective distribution
        if min(self._c) <= 0.0:
            raise ValueError("airframe collective thrust would need a motor to push downwards")
        self.saturated = False

    def mix(self, f_n: float, tx: float, ty: float, tz: float) -> list[float]:
        """Thrust per motor (N) for the wrench (F N, tau_x, tau_y, tau_z N m, body FLU).
        Unrolled over the four motors: this runs every tick."""
        (c0, a0, b0, y0), (c1, a1, b1, y1), (c2, a2, b2, y2), (c3, a3, b3, y3) = self.inv
        tmax = self.tmax
        sat = False
        # 1. roll and pitch differential, scaled to fit the thrust span
        r0 = a0 * tx + b0 * ty
        r1 = a1 * tx + b1 * ty
        r2 = a2 * tx + b2 * ty
        r3 = a3 * tx + b3 * ty
        span = max(r0, r1, r2, r3) - min(r0, r1, r2, r3)
        if span > tmax:
            k = tmax / span
            r0 *= k
            r1 *= k
            r2 *= k
            r3 *= k
            sat = True
        # 2. collective shifted into the range that keeps every motor in [0, tmax]
        f_lo = max(-r0 / c0, -r1 / c1, -r2 / c2, -r3 / c3)
        f_hi = min((tmax - r0) / c0, (tmax - r1) / c1, (tmax - r2) / c2, (tmax - r3) / c3)
        if f_lo > f_hi:
            f, sat = 0.5 * (f_lo + f_hi), True
        elif f_n < f_lo:
            f, sat = f_lo, True
        elif f_n > f_hi:
            f, sat = f_hi, True
        else:
            f = f_n
        t0 = c0 * f + r0
        t1 = c1 * f + r1
        t2 = c2 * f + r2
        t3 = c3 * f + r3
        # 3. yaw scaled by the largest k <= 1 that fits
        w0, w1, w2, w3 = y0 * tz, y1 * tz, y2 * tz, y3 * tz
        k = 1.0
        for t, w in ((t0, w0), (t1, w1), (t2, w2), (t3, w3)):
            if w > 0.0:
                room = (tmax - t) / w
            elif w < 0.0:
                room = -t / w
            else:
                continue
            if room < k:
                k = room
        if k < 1.0:
            sat = True
            if k < 0.0:
                k = 0.0
        # 4. clip
        t0 += k * w0
        t1 += k * w1
        t2 += k * w2
        t3 += k * w3
        self.saturated = sat
        return [0.0 if t0 < 0.0 else (tmax if t0 > tmax else t0),
                0.0 if t1 < 0.0 else (tmax if t1 > tmax else t1),
                0.0 if t2 < 0.0 else (tmax if t2 > tmax else t2),
                0.0 if t3 < 0.0 else (tmax if t3 > tmax else t3)]

    def wrench(self, thrust_n) -> tuple[float, float, float, float]:
        """(F, tau_x, tau_y, tau_z) of four motor thrusts."""
        t1, t2, t3, t4 = thrust_n
        f, rx, ry, rz = self.alloc
        return (t1 + t2 + t3 + t4,
                rx[0] * t1 + rx[1] * t2 + rx[2] * t3 + rx[3] * t4,
                ry[0] * t1 + ry[1] * t2 + ry[2] * t3 + ry[3] * t4,
                rz[0] * t1 + rz[1] * t2 + rz[2] * t3 + rz[3] * t4)


class ActuatorModel:
    """The flight controller's model of its motors (the airframe's lag), to compute the wrench
    actually realised over each control interval. The LESOs are fed that, not the command."""

    __slots__ = ("thrust_n", "up_end", "up_mean", "down_end", "down_mean")

    def __init__(self, af: Airframe, dt: float):
        self.thrust_n = [0.0, 0.0, 0.0, 0.0]
        self.up_end, self.up_mean = lag_factors(af.motor_tau_up_s, dt)
        self.down_end, self.down_mean = lag_factors(af.motor_tau_down_s, dt)

    def reset(self, thrust_n) -> None:
        self.thrust_n = list(thrust_n)

    def apply(self, cmd_n) -> list[float]:
        """Commands held over the next interval: returns the mean thrusts over it and advances."""
        state = self.thrust_n
        ue, um, de, dm = self.up_end, self.up_mean, self.down_end, self.down_mean
        mean = [0.0, 0.0, 0.0, 0.0]
        for i in (0, 1, 2, 3):
            t0 = state[i]
            d = cmd_n[i] - t0
            if d >= 0.0:
                mean[i] = t0 + um * d
                state[i] = t0 + ue * d
            else:
                mean[i] = t0 + dm * d
                state[i] = t0 + de * d
        return mean
