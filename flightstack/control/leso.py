"""Third-order linear extended state observer, discrete current-estimator form (eqs. 18-22).

Channel model y'' = f + b0 u, states z1 ~ y, z2 ~ y', z3 ~ f (the total disturbance).
Discretised after Miklosovic, Radke & Gao (2006) with a zero-order hold and the observer poles
placed at beta = exp(-w0 T):
    predict  p1 = z1 + T z2 + T^2/2 (z3 + b0 u),  p2 = z2 + T (z3 + b0 u),  p3 = z3
    correct  e = y - p1,  z = p + L e
    L = [1 - beta^3, 3/(2T) (1 - beta)^2 (1 + beta), (1 - beta)^3 / T^2]
`u` must be the input actually realised over the last interval (after saturation and the
actuator model), not the command; CONTROL.md measured 3-6x the error otherwise.

`ReducedLeso` is the reduced-order variant for a channel whose rate is measured (the position
channels, whose velocity the EKF estimates): it does not differentiate y twice, so the noise of
a GPS-grade position estimate no longer reaches the disturbance estimate (README, "Where our
reading differs from CONTROL.md, and why": the position channels' observer, with figures).
"""
from __future__ import annotations

import math

from quadcommon.frames import wrap_pi


def leso_gains(w0: float, dt: float) -> tuple[float, float, float]:
    beta = math.exp(-w0 * dt)
    om = 1.0 - beta
    return (1.0 - beta ** 3, 1.5 / dt * om * om * (1.0 + beta), om ** 3 / (dt * dt))


class Leso:
    """LESO for one channel. `wrap=True` treats y as an angle (rad) and wraps the innovation."""

    __slots__ = ("dt", "b0", "w0", "l1", "l2", "l3", "z1", "z2", "z3", "wrap")

    def __init__(self, w0: float, b0: float, dt: float, wrap: bool = False):
        self.wrap = wrap
        self.z1 = self.z2 = self.z3 = 0.0
        self.configure(w0, b0, dt)

    def configure(self, w0: float, b0: float, dt: float) -> None:
        """Change bandwidth, b0 or period; the estimates are kept (bumpless)."""
        if not (w0 > 0.0 and dt > 0.0 and b0 > 0.0):
            raise ValueError(f"LESO needs w0 > 0, b0 > 0 and dt > 0, got {w0}, {b0}, {dt}")
        self.w0, self.b0, self.dt = w0, b0, dt
        self.l1, self.l2, self.l3 = leso_gains(w0, dt)

    def reset(self, y: float, ydot: float = 0.0, f: float = 0.0) -> None:
        self.z1, self.z2, self.z3 = y, ydot, f

    def update(self, y: float, u: float, ydot: float = 0.0) -> None:
        """One sample: `u` is the realised input over the interval that just ended, `y` the
        measurement at its end (`ydot`, the measured rate, is not used: the interface is the
        reduced observer's)."""
        dt = self.dt
        acc = self.z3 + self.b0 * u
        p1 = self.z1 + dt * (self.z2 + 0.5 * dt * acc)
        p2 = self.z2 + dt * acc
        e = y - p1
        if self.wrap:
            e = wrap_pi(e)
            p1 = y - e
        self.z1 = p1 + self.l1 * e
        self.z2 = p2 + self.l2 * e
        self.z3 = self.z3 + self.l3 * e
        if self.wrap:
            self.z1 = wrap_pi(self.z1)


class ReducedLeso:
    """Second-order (reduced) extended state observer for a channel whose rate y' is measured.

    It estimates only the rate and the total disturbance, from the rate's innovation:
        predict  p2 = z2 + T (z3 + b0 u),  p3 = z3
        correct  e = y' - p2,  z2 = p2 + l1 e,  z3 = p3 + l2 e
    with both observer poles at beta = exp(-w0 T): the error dynamics (I - L C) A have trace
    2 beta and determinant beta^2, so l1 = 1 - beta^2 and l2 = (1 - beta)^2 / T. z1 is the
    measured y itself. Same interface as Leso, with the rate as a second measurement."""

    __slots__ = ("dt", "b0", "w0", "l1", "l2", "z1", "z2", "z3", "wrap")

    def __init__(self, w0: float, b0: float, dt: float, wrap: bool = False):
        self.wrap = wrap
        self.z1 = self.z2 = self.z3 = 0.0
        self.configure(w0, b0, dt)

    def configure(self, w0: float, b0: float, dt: float) -> None:
        """Change bandwidth, b0 or period; the estimates are kept (bumpless)."""
        if not (w0 > 0.0 and dt > 0.0 and b0 > 0.0):
            raise ValueError(f"observer needs w0 > 0, b0 > 0 and dt > 0, got {w0}, {b0}, {dt}")
        self.w0, self.b0, self.dt = w0, b0, dt
        beta = math.exp(-w0 * dt)
        self.l1 = 1.0 - beta * beta
        self.l2 = (1.0 - beta) ** 2 / dt

    def reset(self, y: float, ydot: float = 0.0, f: float = 0.0) -> None:
        self.z1, self.z2, self.z3 = y, ydot, f

    def update(self, y: float, u: float, ydot: float = 0.0) -> None:
        """One sample: `u` the realised input over the interval that just ended, `y` and its
        rate `ydot` measured at its end."""
        p2 = self.z2 + self.dt * (self.z3 + self.b0 * u)
        e = ydot - p2
        self.z1 = y
        self.z2 = p2 + self.l1 * e
        self.z3 = self.z3 + self.l2 * e
