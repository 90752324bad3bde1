"""Motors: normalised commands -> thrusts (clipped, first-order lag) -> body wrench.

Thrust is linear in the command: T_cmd = clip(u, 0, 1) * thrust_max_n. The lag
dT/dt = (T_cmd - T) / tau uses tau_up while spinning up and tau_down while spinning down; it is
integrated exactly over each physics step, and the step's forces use the mean thrust over it.
"""
from __future__ import annotations

from quadcommon.airframe import Airframe, lag_factors


class MotorBank:
    """Four motors of an airframe, stepped at a fixed physics step h_s."""

    def __init__(self, af: Airframe, h_s: float):
        self.thrust_max_n = af.thrust_max_n
        self.up_end, self.up_mean = lag_factors(af.motor_tau_up_s, h_s)
        self.down_end, self.down_mean = lag_factors(af.motor_tau_down_s, h_s)
        alloc = af.allocation()
        self._rx = alloc[1]
        self._ry = alloc[2]
        self._rz = alloc[3]
        self.thrust_n = [0.0, 0.0, 0.0, 0.0]   # state: current thrust of each motor
        self.mean_n = [0.0, 0.0, 0.0, 0.0]     # mean over the last step
        self.working = [True, True, True, True]   # a failed motor spins down, whatever it is told

    def reset(self, thrust_n: float = 0.0) -> None:
        self.thrust_n = [thrust_n] * 4
        self.mean_n = [thrust_n] * 4

    def step(self, cmd) -> tuple[float, float, float, float]:
        """Advance one physics step with normalised commands `cmd` (4 finite floats); returns
        the mean wrench over the step: (F N, tau_x, tau_y, tau_z N m), body FLU."""
        tmax = self.thrust_max_n
        state = self.thrust_n
        mean = self.mean_n
        ue, um, de, dm = self.up_end, self.up_mean, self.down_end, self.down_mean
        working = self.working
        for i in (0, 1, 2, 3):
            u = cmd[i] if working[i] else 0.0
            d = tmax * (0.0 if u < 0.0 else (1.0 if u > 1.0 else u)) - state[i]
            if d >= 0.0:
                mean[i] = state[i] + um * d
                state[i] += ue * d
            else:
                mean[i] = state[i] + dm * d
                state[i] += de * d
        t1, t2, t3, t4 = mean
        rx, ry, rz = self._rx, self._ry, self._rz
        return (t1 + t2 + t3 + t4,
                rx[0] * t1 + rx[1] * t2 + rx[2] * t3 + rx[3] * t4,
                ry[0] * t1 + ry[1] * t2 + ry[2] * t3 + ry[3] * t4,
                rz[0] * t1 + rz[1] * t2 + rz[2] * t3 + rz[3] * t4)
