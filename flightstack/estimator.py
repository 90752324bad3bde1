"""State estimation. `TruthEstimator` passes the plant's ground truth through (optionally with
seeded noise): the controllers get a perfect state, so flights test the control, not a filter.

Inputs arrive as typed values from the sim link edge in MAVLink frames (NED/FRD); the estimate
is in the controller's frames (ENU/FLU) via quadcommon.frames.
"""
from __future__ import annotations

import random

from quadcommon.frames import ned_to_enu, quat_ned_frd_to_enu_flu, quat_to_euler, rates_frd_to_flu
from flightstack.inputs import TruthSample, VehicleState, finite


class TruthEstimator:
    """Ground truth with optional white noise on position (m) and attitude (rad)."""

    def __init__(self, noise_pos_m: float = 0.0, noise_att_rad: float = 0.0, seed: int = 0):
        self.noise_pos_m = noise_pos_m
        self.noise_att_rad = noise_att_rad
        self._rng = random.Random(seed)
        self.state: VehicleState | None = None

    @property
    def valid(self) -> bool:
        return self.state is not None

    def update(self, s: TruthSample) -> VehicleState:
        q = quat_ned_frd_to_enu_flu(s.quat_ned_frd)
        pos = ned_to_enu(s.pos_ned_m)
        att = quat_to_euler(q)
        if self.noise_pos_m > 0.0:
            g = self._rng.gauss
            n = self.noise_pos_m
            pos = (pos[0] + g(0.0, n), pos[1] + g(0.0, n), pos[2] + g(0.0, n))
        if self.noise_att_rad > 0.0:
            g = self._rng.gauss
            n = self.noise_att_rad
            att = (att[0] + g(0.0, n), att[1] + g(0.0, n), att[2] + g(0.0, n))
        self.state = VehicleState(s.time_us, pos, ned_to_enu(s.vel_ned_m_s), q, att,
                                  rates_frd_to_flu(s.rates_frd_rad_s))
        return self.state


def finite_sample(s: TruthSample) -> bool:
    return finite((*s.quat_ned_frd, *s.rates_frd_rad_s, *s.pos_ned_m, *s.vel_ned_m_s))
