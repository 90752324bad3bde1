"""Vibration levels from the accelerometer, as PX4 reports them in VIBRATION (pure).

Per body axis, the RMS over about one second of the specific force minus its own low-pass (a
first-order filter of ~2 Hz): what the vehicle's manoeuvres leave out is vibration and noise.
Clipping counts the samples at or beyond the accelerometer's range (16 g). m/s^2, body FRD.
"""
from __future__ import annotations

import math

LOWPASS_HZ = 2.0
RMS_TAU_S = 1.0
CLIP_M_S2 = 16.0 * 9.80665 * 0.999


class VibrationMonitor:
    __slots__ = ("_lp", "_ms", "_a_lp", "_a_ms", "clipping", "_started")

    def __init__(self, period_s: float):
        self._a_lp = 1.0 - math.exp(-2.0 * math.pi * LOWPASS_HZ * period_s)
        self._a_ms = 1.0 - math.exp(-period_s / RMS_TAU_S)
        self._lp = [0.0, 0.0, 0.0]
        self._ms = [0.0, 0.0, 0.0]
        self.clipping = [0, 0, 0]
        self._started = False

    def update(self, accel_frd_m_s2) -> None:
        lp, ms, a_lp, a_ms = self._lp, self._ms, self._a_lp, self._a_ms
        if not self._started:
            self._started = True
            lp[0], lp[1], lp[2] = accel_frd_m_s2
        for i in (0, 1, 2):
            a = accel_frd_m_s2[i]
            if a >= CLIP_M_S2 or a <= -CLIP_M_S2:
                self.clipping[i] += 1
            lp[i] += a_lp * (a - lp[i])
            d = a - lp[i]
            ms[i] += a_ms * (d * d - ms[i])

    @property
    def levels_m_s2(self) -> tuple[float, float, float]:
        m = self._ms
        return (math.sqrt(m[0]), math.sqrt(m[1]), math.sqrt(m[2]))
