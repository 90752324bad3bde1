"""Bounded adaptation of the inner PD gains (replaces the paper's eqs. 25-28).

As printed, eqs. 25-28 divide by the unknown gain error K~ and cannot be implemented. We use the
Lyapunov-gradient law of CONTROL.md with sigma-modification and projection:
    Kp' = gamma_p S d1 - sigma (Kp - Kp0),   Kd' = gamma_d S d2 - sigma (Kd - Kd0)
with Kp in [kp_lo, kp_hi] Kp0 and Kd in [kd_lo, kd_hi] Kd0, frozen on saturated samples.
"""
from __future__ import annotations

from flightstack.control.gains import AdaptiveGains


class AdaptivePd:
    """Adaptive (Kp, Kd) of one channel around nominal (kp0, kd0)."""

    __slots__ = ("kp0", "kd0", "gp", "gd", "sigma", "kp_lo", "kp_hi", "kd_lo", "kd_hi",
                 "enabled", "kp", "kd")

    def __init__(self, kp0: float, kd0: float, cfg: AdaptiveGains):
        self.kp = kp0
        self.kd = kd0
        self.configure(kp0, kd0, cfg)

    def configure(self, kp0: float, kd0: float, cfg: AdaptiveGains) -> None:
        """New nominal gains or settings; the current estimates are kept, re-projected."""
        self.kp0, self.kd0 = kp0, kd0
        self.gp = cfg.gamma_scale * kp0
        self.gd = cfg.gamma_scale * kd0
        self.sigma = cfg.sigma
        self.kp_lo, self.kp_hi = cfg.kp_lo * kp0, cfg.kp_hi * kp0
        self.kd_lo, self.kd_hi = cfg.kd_lo * kd0, cfg.kd_hi * kd0
        self.enabled = cfg.enabled
        if not cfg.enabled:
            self.kp, self.kd = kp0, kd0
        self.kp = min(max(self.kp, self.kp_lo), self.kp_hi)
        self.kd = min(max(self.kd, self.kd_lo), self.kd_hi)

    def reset(self) -> None:
        self.kp, self.kd = self.kp0, self.kd0

    def update(self, s: float, d1: float, d2: float, dt: float, frozen: bool) -> tuple[float, float]:
        """Advance by dt with surface value s and errors d1 = z1 - r, d2 = z2 - r'."""
        if self.enabled and not frozen:
            kp = self.kp + dt * (self.gp * s * d1 - self.sigma * (self.kp - self.kp0))
            kd = self.kd + dt * (self.gd * s * d2 - self.sigma * (self.kd - self.kd0))
            self.kp = self.kp_lo if kp < self.kp_lo else (self.kp_hi if kp > self.kp_hi else kp)
            self.kd = self.kd_lo if kd < self.kd_lo else (self.kd_hi if kd > self.kd_hi else kd)
        return self.kp, self.kd
