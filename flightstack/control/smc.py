"""Outer sliding-mode loop of a position channel (eqs. 12-17, as read in CONTROL.md).

    d1 = z1 - r,  d2 = z2 - r',  S = c d1 + d2
    u_I = r'' - lam sat(S / Phi),  Phi = lam / k_s      (k_s = kappa Kd0 by default)
The reaching law's -eta S term is supplied by the inner PD, and the LESO's z3 is subtracted
once, in the inner loop: u_I enters the inner LADRC as an acceleration feed-forward. The printed
form puts u_I where a position reference goes, which is dimensionally inconsistent.
"""
from __future__ import annotations

from flightstack.control.gains import SmcGains


class SlidingSurface:
    __slots__ = ("c", "k_s", "lam", "s")

    def __init__(self, g: SmcGains):
        self.s = 0.0
        self.configure(g)

    def configure(self, g: SmcGains) -> None:
        self.c, self.k_s, self.lam = g.c, g.k_s, g.lam

    def update(self, d1: float, d2: float, rddot: float) -> float:
        """Returns u_I (m/s^2) for errors d1 = z1 - r (m), d2 = z2 - r' (m/s)."""
        s = self.c * d1 + d2
        self.s = s
        v = self.k_s * s
        lam = self.lam
        if v > lam:
            v = lam
        elif v < -lam:
            v = -lam
        return rddot - v
