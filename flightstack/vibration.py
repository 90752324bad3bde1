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
        """One accelerometer sample. Written out per axis (it runs every IMU sample); the
        arithmetic is the same per axis as a loop's."""
        lp, ms, a_lp, a_ms = self._lp, self._ms, self._a_lp, self._a_ms
        ax, ay, az = accel_frd_m_s2
        if not self._started:
            self._started = True
            lp[0], lp[1], lp[2] = ax, ay, az
        if not (-CLIP_M_S2 < ax < CLIP_M_S2 and -CLIP_M_S2 < ay < CLIP_M_S2 and -CLIP_M_S2 < az < CLIP_M_S2):
            clip = self.clipping
            for i, a in ((0, ax), (1, ay), (2, az)):
                if a >= CLIP_M_S2 or a <= -CLIP_M_S2:
                    clip[i] += 1
        l0 = lp[0] + a_lp * (ax - lp[0])
        l1 = lp[1] + a_lp * (ay - lp[1])
        l2 = lp[2] + a_lp * (az - lp[2])
        lp[0], lp[1], lp[2] = l0, l1, l2
        d0, d1, d2 = ax - l0, ay - l1, az - l2
        ms[0] += a_ms * (d0 * d0 - ms[0])
        ms[1] += a_ms * (d1 * d1 - ms[1])
        ms[2] += a_ms * (d2 * d2 - ms[2])

    @property
    def levels_m_s2(self) -> tuple[float, float, float]:
        m = self._ms
        return (math.sqrt(m[0]), math.sqrt(m[1]), math.sqrt(m[2]))
