"""Attitude and thrust references from the position loops' accelerations (eqs. 9-11, corrected).

    Gz = a_z + g, clipped to [0.5 g, 4 Tmax / m]
    (a_x, a_y) scaled so that |a_h| <= Gz tan(tilt_max)
    theta_d = atan((a_x cos psi + a_y sin psi) / Gz)
    phi_d   = atan(cos theta_d (a_x sin psi - a_y cos psi) / Gz)
    F       = m Gz / max(cos phi cos theta, 0.5)
with the measured roll, pitch and yaw. Frames: world ENU accelerations, ZYX Euler angles (rad).
"""
from __future__ import annotations

import math


class AttitudeReference:
    __slots__ = ("mass_kg", "g", "gz_lo", "gz_hi", "tan_tilt", "limited", "lift_ratio")

    def __init__(self, mass_kg: float, g: float, thrust_total_max_n: float, tilt_max_deg: float):
        self.mass_kg = mass_kg
        self.g = g
        self.gz_lo = 0.5 * g
        self.gz_hi = thrust_total_max_n / mass_kg
        self.tan_tilt = math.tan(math.radians(tilt_max_deg))
        self.limited = False
        self.lift_ratio = 1.0                    # vertical thrust demanded / weight (after the clip)

    def update(self, ax: float, ay: float, az: float, tilt: float, cy: float,
               sy: float) -> tuple[float, float, float]:
        """Accelerations (ENU m/s^2) and the measured attitude as tilt = cos(roll) cos(pitch),
        cy, sy = cos, sin of yaw. Returns (roll_d rad, pitch_d rad, total thrust N); `limited`
        tells whether a clip acted."""
        gz = az + self.g
        limited = False
        if gz < self.gz_lo:
            gz, limited = self.gz_lo, True
        elif gz > self.gz_hi:
            gz, limited = self.gz_hi, True
        ah2 = ax * ax + ay * ay
        lim = gz * self.tan_tilt
        if ah2 > lim * lim:
            k = lim / math.sqrt(ah2)
            ax *= k
            ay *= k
            limited = True
        pitch_d = math.atan((ax * cy + ay * sy) / gz)
        roll_d = math.atan(math.cos(pitch_d) * (ax * sy - ay * cy) / gz)
        thrust = self.mass_kg * gz / (tilt if tilt > 0.5 else 0.5)
        self.limited = limited
        self.lift_ratio = gz / self.g
        return roll_d, pitch_d, thrust


def literal_attitude_reference(gx: float, gy: float, gz: float, cy: float,
                               sy: float) -> tuple[float, float]:
    """Eqs. 10-11 with nothing clipped, for the paper-literal mode: (roll_d, pitch_d) rad."""
    if gz == 0.0:
        gz = 1e-9
    pitch_d = math.atan((gx * cy + gy * sy) / gz)
    roll_d = math.atan(math.cos(pitch_d) * (gx * sy - gy * cy) / gz)
    return roll_d, pitch_d


class ReferenceRate:
    """Rate of a reference that is computed afresh each tick (the roll and pitch references):
    backward difference through a first-order low-pass of time constant tau_s. tau_s < 0
    disables it (rate 0)."""

    __slots__ = ("tau_s", "dt", "alpha", "prev", "rate", "enabled")

    def __init__(self, tau_s: float, dt: float):
        self.prev = 0.0
        self.rate = 0.0
        self.configure(tau_s, dt)

    def configure(self, tau_s: float, dt: float) -> None:
        self.tau_s, self.dt = tau_s, dt
        self.enabled = tau_s >= 0.0
        self.alpha = dt / (tau_s + dt) if self.enabled else 0.0

    def reset(self, value: float) -> None:
        self.prev = value
        self.rate = 0.0

    def update(self, value: float) -> float:
        if not self.enabled:
            return 0.0
        self.rate += self.alpha * ((value - self.prev) / self.dt - self.rate)
        self.prev = value
        return self.rate
