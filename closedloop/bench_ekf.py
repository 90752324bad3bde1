"""Cost of the estimator per control tick (for scripts/bench): `python -m closedloop.bench_ekf`.

The inputs are recorded first (the px4-gz sensors on the eq. 37 spiral at 500 Hz, converted to
the flight controller's typed samples), so only the filter is timed:
- predict only: every IMU sample, with the magnetometer and barometer fields marked not updated
  and no GPS: the nominal prediction, the output predictor and the 100 Hz covariance;
- all fusion: the same flight with every sensor: GPS at 10 Hz (position, height, velocity),
  baro and heading at their EKF2_*_RATE, amortised over all ticks.
Figures are printed, not asserted (they depend on the machine). Target: 30 us per tick.
"""
from __future__ import annotations

import statistics
import time

from flightstack.estimation import Ekf, EkfParams
from flightstack.inputs import VehicleState
from quadcommon.frames import quat_to_euler
from quadcommon.geodesy import DEFAULT_HOME, Home
from closedloop.motion import spiral
from closedloop.sensing import gps_fix, imu_sample
from sitl.sensors import Sensors

CONTROL_HZ = 500.0


def recorded_inputs(duration_s: float = 20.0, profile: str = "px4-gz", seed: int = 0):
    """[(ImuSample, [GpsFix, ...])] per control tick, and the initial VehicleState."""
    home = Home(*DEFAULT_HOME)
    sen = Sensors(home, 9.81, profile, seed=seed, imu_period_s=1.0 / CONTROL_HZ, mass_kg=1.5)
    states = spiral().states(duration_s, 1.0 / CONTROL_HZ)
    rows = []
    for st in states:
        t_us = int(round(st.t_s * 1e6))
        rows.append((imu_sample(t_us, sen.inertial(st, sen.truth(st))), [gps_fix(f) for f in sen.gps_due(st)]))
    s0 = states[0]
    known = VehicleState(0, s0.pos_enu_m, s0.vel_enu_m_s, s0.quat_enu_flu, quat_to_euler(s0.quat_enu_flu),
                         s0.rates_flu_rad_s)
    return rows, known


def us_per_tick(rows, known, fusion: bool, repeats: int = 5) -> float:
    """Median over `repeats` flights of the filter's wall time per tick (us)."""
    home = Home(*DEFAULT_HOME)
    if not fusion:
        rows = [(imu._replace(fields_updated=imu.fields_updated & 0x3F), []) for imu, _ in rows]
    samples = []
    for _ in range(repeats):
        ekf = Ekf(EkfParams(EKF2_REQ_GPS_H=0.1), home, 9.81)
        ekf.reset(known)
        on_imu, on_gps = ekf.on_imu, ekf.on_gps
        t0 = time.perf_counter()
        for imu, fixes in rows:
            for f in fixes:
                on_gps(f)
            on_imu(imu)
        samples.append((time.perf_counter() - t0) / len(rows) * 1e6)
        if fusion:
            assert ekf.valid, ekf.status.reason
    return statistics.median(samples)


def main() -> dict:
    rows, known = recorded_inputs()
    out = {"ekf_predict_us": us_per_tick(rows, known, fusion=False),
           "ekf_all_fusion_us": us_per_tick(rows, known, fusion=True)}
    print(f"EKF, per 500 Hz tick: predict only {out['ekf_predict_us']:.1f} us, "
          f"with all fusion (amortised) {out['ekf_all_fusion_us']:.1f} us (target 30 us)")
    return out


if __name__ == "__main__":
    main()
