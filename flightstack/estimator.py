"""State estimation: the one interface the flight core flies on, and its two estimators.

    on_imu(ImuSample), on_gps(GpsFix), on_truth(TruthSample)   inputs (MAVLink frames)
    state -> VehicleState | None                              the estimate now (ENU/FLU)
    valid, reason                                             fit to fly on; why not (PX4's words)
    status -> EkfStatus | None                                health for telemetry (None: truth)
    validity() -> Validity | None                             status's validity flags alone, cheap
    set_params(EkfParams)                                     EKF2_* parameters (truth ignores them)
    set_landed(bool)                                          the land detector's verdict
    rejecting(Source) -> bool, imu_ok                         cheap health for the stuck-sensor check
    reset_count, last_reset_m                                 position resets to GPS, the last jump
    set_assumed_force(f_flu | None)                           stands in for a lost accelerometer
    catch_up()                                                work deferred past the answer (EKF defer)
    wants_truth                                               the sim link must carry ground truth

`ekf` (the default in the SITL pair) is flightstack.estimation.Ekf, on the IMU, barometer,
magnetometer and GPS. `truth` passes the plant's ground truth through (optionally with seeded
noise), for reproducing the paper: the controllers get a perfect state, so flights test the
control, not a filter.
"""
from __future__ import annotations

import random

from quadcommon.frames import ned_to_enu, quat_ned_frd_to_enu_flu, quat_to_euler, rates_frd_to_flu
from flightstack.estimation import Ekf, EkfParams
from flightstack.inputs import GpsFix, ImuSample, TruthSample, VehicleState, finite

ESTIMATORS = ("ekf", "truth")


class TruthEstimator:
    """Ground truth with optional white noise on position (m) and attitude (rad)."""
    wants_truth = True
    status = None
    imu_ok = True
    reset_count = 0
    last_reset_m = 0.0

    def __init__(self, noise_pos_m: float = 0.0, noise_att_rad: float = 0.0, seed: int = 0):
        self.noise_pos_m = noise_pos_m
        self.noise_att_rad = noise_att_rad
        self._rng = random.Random(seed)
        self.state: VehicleState | None = None

    @property
    def valid(self) -> bool:
        return self.state is not None

    @property
    def reason(self) -> str:
        return "" if self.state is not None else "Preflight Fail: no ground truth from the plant yet"

    def on_imu(self, s: ImuSample) -> None:
        pass

    def on_gps(self, fix: GpsFix) -> None:
        pass

    def set_params(self, params: EkfParams) -> None:
        pass

    def set_landed(self, landed: bool) -> None:
        pass

    def rejecting(self, src) -> bool:
        return False

    def validity(self) -> None:
        return None

    def set_assumed_force(self, f_flu) -> None:
        pass

    def catch_up(self) -> None:
        pass

    def on_truth(self, s: TruthSample) -> None:
        if finite_sample(s):
            self.update(s)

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


class EkfEstimator(Ekf):
    """The EKF behind the estimator interface."""
    wants_truth = False

    @property
    def reason(self) -> str:
        return "" if self.valid else self._reason().value     # status.reason, without the rest of status

    def on_truth(self, s: TruthSample) -> None:
        pass                    # the EKF never reads ground truth


def make_estimator(kind: str, params: EkfParams, home, gravity_m_s2: float, noise_pos_m: float = 0.0,
                   noise_att_rad: float = 0.0, seed: int = 0, defer: bool = False):
    """defer: the EKF leaves each sample's horizon work for `catch_up` (Ekf's docstring)."""
    if kind == "ekf":
        return EkfEstimator(params, home, gravity_m_s2, defer=defer)
    if kind == "truth":
        return TruthEstimator(noise_pos_m, noise_att_rad, seed)
    raise ValueError(f"unknown estimator {kind!r}; expected one of {', '.join(ESTIMATORS)}")
