"""The in-process sensing loop: fly on simulated sensors and the EKF instead of ground truth.

Each control tick `SensingLoop.measure` takes the plant's snapshot, produces the sensor samples
(`sitl.sensors.Sensors`: a profile and a seed), turns them into the flight controller's typed
inputs exactly as the MAVLink edge would (MAVLink's integer units for HIL_GPS: degE7, mm, cm/s,
cm), runs the `Ekf` and returns the cascade's `Measurement`. No sockets, no clock.

Initialisation: the paper's cases start at rest in free air (no ground, no static period before
t = 0), so `start` aligns the filter on the known initial state (`Ekf.reset(known)`), a
documented shortcut; the estimator tests and the SITL align on the ground from the sensors. The
in-process loop also lowers EKF2_REQ_GPS_H to its minimum (0.1 s), because the flight starts at
t = 0: with PX4's 10 s the first ten seconds would fly without GPS.

`measure_cases()` flies the paper cases on sensors for each controller and prints the figures
(`python -m closedloop.sensing`), the estimator's end-to-end check.
"""
from __future__ import annotations

import math
import sys

import numpy as np

from flightstack.control.cascade import Measurement
from flightstack.estimation import Ekf, EkfParams
from flightstack.inputs import GpsFix, ImuSample, VehicleState
from quadcommon.airframe import Airframe
from quadcommon.frames import quat_to_euler
from quadcommon.geodesy import DEFAULT_HOME, Home
from sitl.plant import PlantState
from sitl.sensor_profile import SensorProfile, load_profile
from sitl.sensors import GpsSample, InertialSample, Sensors

ESTIMATORS = ("truth", "ekf")
IN_PROCESS_PARAMS = EkfParams(EKF2_REQ_GPS_H=0.1)


def imu_sample(time_us: int, s: InertialSample) -> ImuSample:
    """HIL_SENSOR's content as the flight controller's edge decodes it (SI floats already)."""
    return ImuSample(time_us, s.accel_frd_m_s2, s.gyro_frd_rad_s, s.mag_frd_gauss, s.abs_pressure_hpa,
                     s.pressure_alt_m, s.temperature_degc, s.fields_updated)


def gps_fix(f: GpsSample) -> GpsFix:
    """HIL_GPS's content after the round trip through its integer units (degE7 about 1.1 cm,
    mm, cm/s, cm), as the sim link delivers it; accuracies 65535 (unknown) read as NaN."""
    if f.fix_type >= 2:
        lat, lon, alt = round(f.lat_deg * 1e7) * 1e-7, round(f.lon_deg * 1e7) * 1e-7, round(f.alt_amsl_m * 1e3) * 1e-3
    else:
        lat = lon = alt = 0.0
    vel = tuple(round(v * 100.0) * 0.01 for v in f.vel_ned_m_s)
    eph = math.nan if f.eph_m != f.eph_m else round(f.eph_m * 100.0) * 0.01
    epv = math.nan if f.epv_m != f.epv_m else round(f.epv_m * 100.0) * 0.01
    return GpsFix(f.time_us, f.fix_type, lat, lon, alt, vel, eph, epv, f.satellites)


class SensingLoop:
    """Plant snapshot -> sensors -> EKF -> Measurement, once per control tick.

    airframe: the plant's (its gravity is what the IMU feels, its mass scales vibration).
    profile: a sensor profile name, path or SensorProfile. params: the EKF's (default: PX4's with
    EKF2_REQ_GPS_H = 0.1 s, see the module docstring).
    """

    def __init__(self, airframe: Airframe, profile: str | SensorProfile = "px4-gz", seed: int = 0,
                 control_hz: float = 500.0, params: EkfParams | None = None, home: Home | None = None):
        home = home or Home(*DEFAULT_HOME)
        self.sensors = Sensors(home, airframe.gravity_m_s2, load_profile(profile), seed,
                               imu_period_s=1.0 / control_hz, mass_kg=airframe.mass_kg)
        self.ekf = Ekf(params if params is not None else IN_PROCESS_PARAMS, home, airframe.gravity_m_s2)

    def start(self, state: PlantState) -> None:
        """Align the filter on the known initial state (the documented in-process shortcut)."""
        q = state.quat_enu_flu
        self.ekf.reset(VehicleState(int(round(state.t_s * 1e6)), state.pos_enu_m, state.vel_enu_m_s, q,
                                    quat_to_euler(q), state.rates_flu_rad_s))

    def measure(self, state: PlantState) -> Measurement:
        sen, ekf = self.sensors, self.ekf
        for f in sen.gps_due(state):
            ekf.on_gps(gps_fix(f))
        ekf.on_imu(imu_sample(int(round(state.t_s * 1e6)), sen.inertial(state)))
        e = ekf.state
        if e is None:
            raise RuntimeError("the estimator has no state: start() aligns it first")
        return Measurement(e.pos_enu_m, e.vel_enu_m_s, e.att_rad, e.rates_flu_rad_s)


# -- the measurement the integrator asked for ------------------------------------------------
CASE_NAMES = ("spiral", "spiral-wind", "step")
CONTROLLERS = (("smc-aladrc", 1.0), ("ladrc", 1.0), ("ladrc", 1.3), ("pid", 1.0))


def estimation_errors(tr, t_from: float = 2.0) -> dict:
    """RMS estimation errors of a trace flown on an estimator (t > t_from): roll/pitch and yaw
    (deg), velocity (m/s, 3-D), horizontal position and height (m); and the amplitude spectral
    density of the position error in the 2-5 Hz band (m/sqrt(Hz), the largest axis), where the
    position LESOs (omega0 = 20 rad/s, about 3 Hz) are most sensitive to it (CONTROL.md)."""
    from scipy.signal import welch
    m = tr.t > t_from
    if m.sum() < 1024:
        return {}
    da = tr.est_att[m] - tr.att[m]
    da = (da + math.pi) % (2.0 * math.pi) - math.pi
    dv = tr.est_vel[m] - tr.vel[m]
    dp = tr.est_pos[m] - tr.pos[m]
    rms = lambda x: float(np.sqrt(np.mean(x * x)))
    fs = 1.0 / float(tr.t[1] - tr.t[0])
    f, psd = welch(dp, fs=fs, nperseg=1024, axis=0)
    band = (f >= 2.0) & (f <= 5.0)
    return dict(roll_pitch_deg=math.degrees(rms(da[:, :2])), yaw_deg=math.degrees(rms(da[:, 2])),
                vel_m_s=float(np.sqrt(np.mean(np.sum(dv * dv, axis=1)))),
                pos_h_m=float(np.sqrt(np.mean(np.sum(dp[:, :2] ** 2, axis=1)))), height_m=rms(dp[:, 2]),
                pos_asd_2_5hz=float(np.sqrt(psd[band].mean(axis=0)).max()))


def measure_cases(sensors: str = "px4-gz", estimator: str = "ekf", airframe: str = "iris",
                  control_hz: float = 500.0, seed: int = 0, cases=CASE_NAMES, controllers=CONTROLLERS,
                  out=sys.stdout, **run_kw) -> list[dict]:
    """Fly each case with each controller on the sensors and the estimator, and again on the
    truth; print one markdown row per flight and return the figures. Tracking RMSE is on the
    true state; "vs truth" is the RMS distance between the two flights' true paths (t > 2 s),
    which isolates what the estimator costs (the step case's RMSE is its step transients')."""
    from closedloop.metrics import actuator_metrics, tracking
    from closedloop.runner import run
    rows = []
    print("| case | controller | diverged | RMSE t>2 s x/y/z mm | RMSE t>5 s x/y/z mm | vs truth mm | "
          "est. roll/pitch deg | yaw deg | vel m/s | pos h m | height m | pos err ASD 2-5 Hz m/rtHz | "
          "sat. frac (on truth) |", file=out)
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|", file=out)
    for case in cases:
        for ctl, scale in controllers:
            kw = dict(control_hz=control_hz, seed=seed, gain_scale=scale)
            tr = run(airframe, ctl, case, sensors=sensors, estimator=estimator, **kw, **run_kw)
            ref = run(airframe, ctl, case, **kw)
            r2, _ = tracking(tr, 2.0)
            r5, _ = tracking(tr, 5.0)
            est = estimation_errors(tr) if estimator == "ekf" else {}
            n = min(len(tr.t), len(ref.t))
            mk = tr.t[:n] > 2.0
            dev = float(np.sqrt(np.mean(np.sum((tr.pos[:n][mk] - ref.pos[:n][mk]) ** 2, axis=1)))) if mk.any() else math.nan
            act, act_ref = actuator_metrics(tr), actuator_metrics(ref)
            name = ctl if scale == 1.0 else f"{ctl} x{scale:g}"
            row = dict(case=case, controller=name, diverged=tr.diverged, status=tr.status,
                       t_end_s=float(tr.t[-1]) if len(tr.t) else 0.0, rmse_2s=r2, rmse_5s=r5, vs_truth_m=dev,
                       est=est, sat_fraction=act["sat_fraction"], sat_fraction_truth=act_ref["sat_fraction"])
            rows.append(row)
            fmt = lambda r: "/".join("-" if r[a] is None else f"{1000 * r[a]:.1f}" for a in "xyz")
            e = lambda k, f: f.format(est[k]) if k in est else "-"
            div = f"yes ({tr.status} at {row['t_end_s']:.1f} s)" if tr.diverged else "no"
            print(f"| {case} | {name} | {div} | {fmt(r2)} | {fmt(r5)} | {1000 * dev:.1f} | "
                  f"{e('roll_pitch_deg', '{:.3f}')} | {e('yaw_deg', '{:.3f}')} | {e('vel_m_s', '{:.3f}')} | "
                  f"{e('pos_h_m', '{:.3f}')} | {e('height_m', '{:.3f}')} | {e('pos_asd_2_5hz', '{:.1e}')} | "
                  f"{row['sat_fraction']:.3f} ({row['sat_fraction_truth']:.3f}) |", file=out, flush=True)
    return rows


if __name__ == "__main__":
    import argparse
    ap = argparse.ArgumentParser(prog="python -m closedloop.sensing",
                                 description="Fly the paper cases on simulated sensors and the EKF.")
    ap.add_argument("--sensors", default="px4-gz")
    ap.add_argument("--estimator", default="ekf", choices=ESTIMATORS)
    ap.add_argument("--airframe", default="iris")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--case", action="append", choices=CASE_NAMES, help="repeatable (default: all three)")
    a = ap.parse_args()
    measure_cases(a.sensors, a.estimator, a.airframe, seed=a.seed, cases=tuple(a.case or CASE_NAMES))
