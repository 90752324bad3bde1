"""Motor failure detection from the attitude observers (pure).

The flight controller is not told a motor stopped: it finds out. Every LESO is fed the torque the
motors should be delivering (the commanded thrusts through the actuator model), so when motor i
delivers nothing its missing torque shows up in the roll and pitch observers' disturbance
estimates z3 as exactly
    d_i = -(tau_x_i / J_x, tau_y_i / J_y),   tau_i = the allocation's column i times T_i.
A motor is declared failed when the observed disturbance matches that signature of one motor
(within half its size) and is at least half as large as it, for HOLD_S of simulated time. Wind
and manoeuvres give roll/pitch disturbances of the order of 1 rad/s^2 on the iris; a lost motor
at hover gives about 20, so the test does not confuse them.
"""
from __future__ import annotations

import math

from quadcommon.airframe import Airframe

HOLD_S = 0.2                   # the signature must persist this long
MATCH = 0.5                    # |z3 - d_i| <= MATCH |d_i|
MIN_THRUST_FRACTION = 0.2      # a motor commanded below this share of hover cannot show a signature


class MotorCheck:
    def __init__(self, airframe: Airframe):
        alloc = airframe.allocation()
        jx, jy, _ = airframe.inertia_kg_m2
        # per motor: the roll and pitch angular accelerations one newton of its thrust gives
        self._per_newton = [(alloc[1][i] / jx, alloc[2][i] / jy) for i in range(4)]
        self._min_thrust = MIN_THRUST_FRACTION * airframe.hover_thrust_n
        self._candidate: int | None = None
        self._since = 0.0
        self.failed: int | None = None        # the motor found failed (1-4), once found

    def reset(self) -> None:
        self._candidate = None
        self.failed = None

    def pause(self) -> None:
        """Not checking this tick: a signature must persist HOLD_S from the next check on."""
        self._candidate = None

    def update(self, t: float, z3_roll: float, z3_pitch: float, thrust_cmd_n) -> int | None:
        """At the navigator rate: the observers' roll and pitch disturbances (rad/s^2) and the
        commanded thrusts (N); returns the failed motor (1-4) once one is found, else None."""
        if self.failed is not None:
            return self.failed
        best, best_err = None, math.inf
        for i, (kx, ky) in enumerate(self._per_newton):
            thrust = thrust_cmd_n[i]
            if thrust < self._min_thrust:
                continue
            dx, dy = -kx * thrust, -ky * thrust
            size = math.hypot(dx, dy)
            err = math.hypot(z3_roll - dx, z3_pitch - dy)
            if err <= MATCH * size and math.hypot(z3_roll, z3_pitch) >= 0.5 * size and err < best_err:
                best, best_err = i + 1, err
        if best is None:
            self._candidate = None
            return None
        if best != self._candidate:
            self._candidate, self._since = best, t
        if t - self._since >= HOLD_S:
            self.failed = best
        return self.failed
