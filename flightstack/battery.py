"""A simulated battery (PX4 SITL simulates its battery on the autopilot side too).

Current follows the electrical power the motors draw: P = sum T^1.5 / (FoM sqrt(2 rho A)), the
ideal induced power of a hovering rotor, over a motor+ESC efficiency; voltage follows a linear
open-circuit curve minus internal resistance. Good enough for telemetry and low-battery warnings.
"""
from __future__ import annotations

import math

RHO = 1.225          # kg/m^3
DISC_AREA_M2 = 0.05  # rotor disc area (10 inch propeller)
FIGURE_OF_MERIT = 0.6
DRIVE_EFFICIENCY = 0.8
CELL_FULL_V, CELL_EMPTY_V = 4.2, 3.5
R_INTERNAL_OHM = 0.02


class Battery:
    def __init__(self, capacity_mah: float, cells: int):
        self.configure(capacity_mah, cells)
        self.used_mah = 0.0
        self.current_a = 0.0
        self._k = 1.0 / (FIGURE_OF_MERIT * math.sqrt(2.0 * RHO * DISC_AREA_M2) * DRIVE_EFFICIENCY)

    failed = False          # an injected battery failure: it reads empty (the failsafe acts)

    def configure(self, capacity_mah: float, cells: int) -> None:
        """A new capacity or cell count (BAT_CAPACITY, BAT_N_CELLS), from now on: the charge
        used so far is kept, so the state of charge follows the new capacity."""
        self.capacity_mah = capacity_mah
        self.cells = cells

    @property
    def remaining(self) -> float:
        """State of charge, 0..1."""
        if self.failed:
            return 0.0
        return max(0.0, 1.0 - self.used_mah / self.capacity_mah)

    @property
    def voltage_v(self) -> float:
        ocv = self.cells * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * self.remaining)
        return max(0.0, ocv - R_INTERNAL_OHM * self.current_a)

    def update(self, thrust_n, dt_s: float, armed: bool) -> None:
        """Draw the power that the motor thrusts (N) need for dt_s seconds (simulated time)."""
        power_w = sum(max(t, 0.0) ** 1.5 for t in thrust_n) * self._k if armed else 0.0
        power_w += 2.0   # avionics
        v = self.cells * (CELL_EMPTY_V + (CELL_FULL_V - CELL_EMPTY_V) * self.remaining)
        self.current_a = power_w / max(v, 1.0)
        self.used_mah += self.current_a * dt_s / 3.6
