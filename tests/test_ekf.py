"""The estimator (flightstack.estimation) against the pure sensor models (sitl.sensors) fed by
reference motions (closedloop.motion): no sockets, no controller.

Each flight converts the sensor samples into the flight controller's typed inputs exactly as the
sim link does (closedloop.sensing: HIL_GPS's integer units included). Bands are stated with what
was measured when they were set.
"""
import dataclasses
import math

import numpy as np
import pytest
from scipy.stats import chi2

from closedloop.motion import spiral, static, weave
from closedloop.sensing import gps_fix, imu_sample
from flightstack.estimation import PARAMS, Ekf, EkfParams, Reason, Source
from flightstack.inputs import VehicleState
from quadcommon.frames import frd_to_flu, quat_mul, quat_to_euler, wrap_pi
from quadcommon.geodesy import DEFAULT_HOME, Home
from sitl.sensor_profile import load_profile
from sitl.sensors import FailureKind, Sensors, SensorUnit

HOME = Home(*DEFAULT_HOME)
G = 9.81
T = 0.002                                     # 500 Hz control ticks


def known_state(st) -> VehicleState:
    q = st.quat_enu_flu
    return VehicleState(int(round(st.t_s * 1e6)), st.pos_enu_m, st.vel_enu_m_s, q, quat_to_euler(q),
                        st.rates_flu_rad_s)


def fly(states, profile, params, seed=0, known=False, hook=None, sensors=None):
    """Feed the estimator one flight; returns (ekf, sensors, [(truth, estimate or None)])."""
    sen = sensors or Sensors(HOME, G, profile, seed=seed, imu_period_s=T, mass_kg=1.5)
    ekf = Ekf(params, HOME, G)
    if known:
        ekf.reset(known_state(states[0]))
    out = []
    for k, st in enumerate(states):
        if hook is not None:
            hook(k, st, sen, ekf)
        for f in sen.gps_due(st):
            ekf.on_gps(gps_fix(f))
        ekf.on_imu(imu_sample(int(round(st.t_s * 1e6)), sen.inertial(st)))
        out.append((st, ekf.state))
    return ekf, sen, out


def att_err(st, e):
    return [wrap_pi(a - b) for a, b in zip(e.att_rad, quat_to_euler(st.quat_enu_flu))]


def with_(name, **kw):
    return dataclasses.replace(load_profile(name), name=f"{name}-test", **kw)


# -- parameters -----------------------------------------------------------------------------
def test_the_parameter_table_is_px4s():
    names = [p.name for p in PARAMS]
    assert len(names) == len(set(names)) and all(len(n) <= 16 and n.startswith("EKF2_") for n in names)
    d = {p.name: p.default for p in PARAMS}
    px4 = dict(EKF2_GPS_P_NOISE=0.5, EKF2_GPS_V_NOISE=0.3, EKF2_BARO_NOISE=3.5, EKF2_GYR_NOISE=0.015,
               EKF2_ACC_NOISE=0.35, EKF2_GYR_B_NOISE=0.001, EKF2_ACC_B_NOISE=0.003, EKF2_HEAD_NOISE=0.3,
               EKF2_GPS_P_GATE=5.0, EKF2_GPS_V_GATE=5.0, EKF2_BARO_GATE=5.0, EKF2_MAG_GATE=3.0,
               EKF2_GPS_DELAY=110.0, EKF2_PREDICT_US=10000, EKF2_REQ_GPS_H=10.0, EKF2_TAU_VEL=0.25)
    assert {k: d[k] for k in px4} == px4
    p = EkfParams()
    assert all(getattr(p, s.name) == s.default and s.min <= s.default <= s.max for s in PARAMS)
    with pytest.raises(ValueError, match=r"EKF2_GPS_P_NOISE must be in \[0.01, 10\] m"):
        EkfParams(EKF2_GPS_P_NOISE=0.0)
    with pytest.raises(ValueError, match="EKF2_GYR_NOISE must be a finite number"):
        EkfParams(EKF2_GYR_NOISE=math.nan)
    with pytest.raises(ValueError, match="EKF2_MAG_TYPE"):
        EkfParams(EKF2_MAG_TYPE=3)


def test_no_estimate_before_alignment_and_the_reason_says_why():
    ekf = Ekf(EkfParams(), HOME, G)
    assert ekf.state is None and not ekf.valid and ekf.status.reason is Reason.MISSING_DATA
    assert ekf.status.reason.value == "Preflight Fail: ekf2 missing data"


# -- alignment and biases -------------------------------------------------------------------
def test_ground_alignment_levels_within_0_2_deg_in_5_s():
    """On tilted ground (roll 3, pitch -2, heading 120 deg ENU) with a gyro that has a small bias,
    PX4's defaults (GPS used after EKF2_REQ_GPS_H = 10 s): the filter aligns after its 1 s static
    window and roll and pitch stay within 0.2 deg from 5 s on, through the start of GPS fusion.
    Measured: 0.01-0.06 deg (0.2 deg is also the brief's figure)."""
    prof = with_("px4-gz", gyro_bias_rad_s=(0.003, -0.002, 0.002))
    states = static((0.0, 0.0, 0.0), math.radians(3), math.radians(-2), math.radians(120)).states(15.0, T)
    ekf, _, out = fly(states, prof, EkfParams(), seed=3)
    first = next(k for k, (_, e) in enumerate(out) if e is not None)
    assert out[first][0].t_s == pytest.approx(1.0, abs=0.01)
    errs = np.degrees([att_err(s, e) for s, e in out if s.t_s >= 5.0])
    assert np.abs(errs[:, :2]).max() < 0.2, np.abs(errs[:, :2]).max(axis=0)
    assert np.abs(errs[:, 2]).max() < 1.0
    st = ekf.status
    assert st.valid and st.reason is Reason.NONE and st.gps_pos.fused_count > 30


def test_a_constant_gyro_bias_is_learnt_within_20_percent_in_60_s():
    """0.01 rad/s on every axis, on the ground with PX4's defaults. Measured: within 0.5 %."""
    prof = with_("px4-gz", gyro_bias_rad_s=(0.01, 0.01, 0.01))
    states = static((0.0, 0.0, 0.0), 0.02, -0.01, 2.0).states(60.0, T)
    ekf, _, _ = fly(states, prof, EkfParams(), seed=1)
    truth = frd_to_flu((0.01, 0.01, 0.01))
    for est, true in zip(ekf.status.gyro_bias_flu_rad_s, truth):
        assert est == pytest.approx(true, rel=0.2)
    rates = ekf.state.rates_flu_rad_s                       # the estimate's rates are bias-corrected
    assert max(abs(r) for r in rates) < 0.002


# -- delay compensation ---------------------------------------------------------------------
def _lag(profile, delay_ms, seed):
    """Mean velocity error along the horizontal acceleration (m/s, t > 2 s) on the eq. 37 spiral."""
    states = spiral().states(20.0, T)
    _, _, out = fly(states, profile, EkfParams(EKF2_REQ_GPS_H=0.1, EKF2_GPS_DELAY=delay_ms), seed=seed, known=True)
    along = []
    for s, e in out:
        if s.t_s > 2.0:
            a = s.accel_enu_m_s2
            n = math.hypot(a[0], a[1])
            along.append(((e.vel_enu_m_s[0] - s.vel_enu_m_s[0]) * a[0] + (e.vel_enu_m_s[1] - s.vel_enu_m_s[1]) * a[1]) / n)
    return float(np.mean(along))


def test_delay_compensation_removes_the_velocity_lag():
    """The GPS delivers 110 ms late. Told so (EKF2_GPS_DELAY 110), the estimate does not lag the
    spiral's acceleration; told 0, it lags by about a * delay (0.29 m/s^2 x 0.11 s, partly pulled
    back by the IMU). Exact sensors isolate the lag (measured 0.0005 vs -0.023 m/s); px4-gz's
    noise over three seeds gives +0.001 vs -0.022 m/s."""
    exact = with_("none", gps_delay_s=0.11, mag_rate_hz=100.0, baro_rate_hz=50.0)
    assert abs(_lag(exact, 110.0, 0)) < 0.002
    assert _lag(exact, 0.0, 0) < -0.015
    comp = np.mean([_lag("px4-gz", 110.0, s) for s in range(3)])
    uncomp = np.mean([_lag("px4-gz", 0.0, s) for s in range(3)])
    assert uncomp < -0.015 and abs(comp) < 0.25 * abs(uncomp), (comp, uncomp)


# -- consistency ----------------------------------------------------------------------------
# A profile whose statistics are exactly what the filter assumes: white GPS errors (PX4 models
# them white), and the filter's parameters set from the profile (densities: sigma = N / sqrt(0.01 s)).
# The accelerometer's bias is left out: horizontal accelerometer bias and tilt are only weakly
# separable in any gentle flight, and an EKF grows overconfident along such a direction (its
# linearisation invents information there; docs/estimator.md). Gyro biases stay in.
MATCHED = dataclasses.replace(
    load_profile("none"), name="matched",
    gyro_noise_rad_s_rthz=(3e-4,) * 3, gyro_bias_walk_rad_s2_rthz=(3e-5,) * 3, gyro_turn_on_bias_rad_s=(0.002,) * 3,
    accel_noise_m_s2_rthz=(3e-3,) * 3, mag_rate_hz=100.0, mag_noise_gauss=0.003, baro_rate_hz=50.0,
    baro_noise_pa=3.0, gps_rate_hz=10.0, gps_delay_s=0.11, gps_pos_sigma_h_m=0.05, gps_pos_sigma_v_m=0.075,
    gps_vel_sigma_h_m_s=0.03, gps_vel_sigma_v_m_s=0.03)
MATCHED_PARAMS = EkfParams(
    EKF2_GYR_NOISE=0.003, EKF2_ACC_NOISE=0.03, EKF2_GYR_B_NOISE=3e-4, EKF2_ACC_B_NOISE=0.0, EKF2_GBIAS_INIT=0.002,
    EKF2_ABIAS_INIT=0.001, EKF2_ANGERR_INIT=0.002,
    EKF2_HEAD_NOISE=0.01425,        # 0.003 gauss / 0.2105 gauss of horizontal field
    EKF2_MAG_RATE=100.0, EKF2_BARO_NOISE=0.262,   # 3 Pa / (rho g = 11.46 Pa/m at 488 m)
    EKF2_BARO_RATE=50.0, EKF2_BARO_B_NSD=0.001, EKF2_GPS_P_NOISE=0.05, EKF2_GPS_V_NOISE=0.03, EKF2_REQ_GPS_H=0.5)


def _nees_run(seed, states, times_us):
    """Normalised estimation error squared of position, velocity and attitude (9 states) of the
    filter's own estimate at its horizon, at the given horizon times."""
    out = {}

    def hook(k, st, sen, ekf):
        t_h = ekf.horizon_state()[0] if ekf.state is not None else None
        if t_h in times_us and t_h not in out:
            _, p, v, q, _, _, _, P = ekf.horizon_state()
            tr = states[int(round(t_h / 2000))]
            dq = quat_mul(tr.quat_enu_flu, (q[0], -q[1], -q[2], -q[3]))   # Exp(e_theta) = q_true q^-1
            if dq[0] < 0.0:
                dq = tuple(-x for x in dq)
            s = math.sqrt(max(0.0, 1.0 - dq[0] ** 2))
            ang = 2.0 * math.atan2(s, dq[0])
            e_th = [ang * c / s for c in dq[1:]] if s > 1e-12 else [2.0 * c for c in dq[1:]]
            e = np.array([a - b for a, b in zip(tr.pos_enu_m, p)] + [a - b for a, b in zip(tr.vel_enu_m_s, v)] + e_th)
            out[t_h] = float(e @ np.linalg.solve(P[:9, :9], e))

    fly(states, MATCHED, MATCHED_PARAMS, seed=seed, hook=hook)
    return out


def test_consistency_nees_within_chi_square_bounds():
    """20 seeds of a 3-D weave (at rest in the air to 3 s, ground alignment from the sensors, then
    every state excited). The NEES of position, velocity and attitude at the filter's horizon,
    sampled every second from 8 s (after convergence) to 20 s, averaged over the seeds, must lie
    within the two-sided 99 % chi-square bounds of 20 runs x 9 states ([6.74, 11.63]) at every
    sample, and their mean within the 95 % bounds ([7.24, 10.95]). Measured: 7.8-9.9, mean 9.0."""
    states = weave(t0=3.0).states(21.0, T)
    times = [int(t * 1e6) for t in range(8, 21)]
    runs = [_nees_run(seed, states, set(times)) for seed in range(20)]
    n, dof = len(runs), 9
    lo99, hi99 = chi2.ppf(0.005, n * dof) / n, chi2.ppf(0.995, n * dof) / n
    lo95, hi95 = chi2.ppf(0.025, n * dof) / n, chi2.ppf(0.975, n * dof) / n
    avg = [float(np.mean([r[t] for r in runs])) for t in times]
    assert all(lo99 <= a <= hi99 for a in avg), [round(a, 2) for a in avg]
    assert lo95 <= np.mean(avg) <= hi95, np.mean(avg)


# -- faults ---------------------------------------------------------------------------------
def test_a_50_m_gps_jump_is_gated_and_flagged_and_the_estimate_does_not_jump():
    """The receiver's fixes jump 50 m north at 8 s: every fix fails the 5-sigma gate, the
    rejection is counted and named, velocity fusion goes on, and the estimate stays put. After
    EKF2_NOAID_TOUT (5 s) of rejections the filter resets to the GPS, as PX4's does."""
    states = weave(t0=3.0).states(16.0, T)

    def hook(k, st, sen, ekf):
        if k == 4000:
            sen.inject_failure(SensorUnit.GPS, FailureKind.WRONG)
    seen = {}

    def watch(k, st, sen, ekf):
        hook(k, st, sen, ekf)
        if k == 6000:                                          # 12 s: 4 s into the jump
            seen["status"] = ekf.status
    ekf, _, out = fly(states, "px4-gz", EkfParams(EKF2_REQ_GPS_H=0.5), seed=2, hook=watch)
    st = seen["status"]
    assert st.gps_pos.rejected and st.gps_pos.rejected_count >= 35 and st.reason is Reason.POSITION
    assert st.gps_pos.test_ratio[1] > 1.0 and st.gps_vel.fused and st.position_valid
    worst = max(math.dist(e.pos_enu_m, s.pos_enu_m) for s, e in out[4000:6000])
    assert worst < 0.3, worst
    assert ekf.status.resets == 2                              # the start of aiding, then the timeout
    assert math.dist(out[-1][1].pos_enu_m, out[-1][0].pos_enu_m) > 45.0


BAD = [math.nan, math.inf, -math.inf]
IMU_FIELDS = [("accel_frd_m_s2", i) for i in range(3)] + [("gyro_frd_rad_s", i) for i in range(3)]
OTHER_FIELDS = ([("mag_frd_gauss", i) for i in range(3)] + [("abs_pressure_hpa", None), ("pressure_alt_m", None),
                ("temperature_degc", None)])
GPS_FIELDS = ["lat_deg", "lon_deg", "alt_amsl_m", ("vel_ned_m_s", 0), ("vel_ned_m_s", 2), "eph_m", "epv_m"]


def _poison(sample, field, value):
    if isinstance(field, tuple):
        name, i = field
        if i is None:
            return sample._replace(**{name: value})
        v = list(getattr(sample, name))
        v[i] = value
        return sample._replace(**{name: tuple(v)})
    return sample._replace(**{field: value})


def _hover_flight(poison_imu=None, poison_gps=None):
    """3 s of hover on px4-gz from a known state; at 2 s one sample is poisoned."""
    states = static((0.0, 0.0, 5.0), on_ground=False).states(3.0, T)
    sen = Sensors(HOME, G, "px4-gz", seed=4, imu_period_s=T)
    ekf = Ekf(EkfParams(EKF2_REQ_GPS_H=0.1), HOME, G)
    ekf.reset(known_state(states[0]))
    for k, st in enumerate(states):
        for f in sen.gps_due(st):
            fix = gps_fix(f)
            if poison_gps is not None and k >= 1000:           # the first fix after 2 s
                fix = _poison(fix, *poison_gps)
                poison_gps = None
            ekf.on_gps(fix)
        imu = imu_sample(int(round(st.t_s * 1e6)), sen.inertial(st))
        if poison_imu is not None and k == 1000 + poison_imu[2]:
            imu = _poison(imu, poison_imu[0], poison_imu[1])
        ekf.on_imu(imu)
    return ekf


@pytest.fixture(scope="module")
def clean():
    return _hover_flight()


@pytest.mark.parametrize("value", BAD)
@pytest.mark.parametrize("field", IMU_FIELDS + OTHER_FIELDS, ids=lambda f: f"{f[0]}[{f[1]}]")
def test_non_finite_sensor_fields_are_rejected_and_flagged(clean, field, value):
    # mag and baro refresh every 5th and 10th tick (px4-gz): poison a tick where they are new
    ekf = _hover_flight(poison_imu=(field, value, 0))
    kind = {"accel_frd_m_s2": "imu", "gyro_frd_rad_s": "imu", "mag_frd_gauss": "mag"}.get(field[0], "baro")
    rejected = {s.value: n for s, n in ekf.status.rejected_inputs.items()}
    assert rejected[kind] == 1 and sum(rejected.values()) == 1, rejected
    e, c = ekf.state, clean.state
    assert all(math.isfinite(v) for v in (*e.pos_enu_m, *e.vel_enu_m_s, *e.quat_enu_flu, *e.rates_flu_rad_s))
    assert math.dist(e.pos_enu_m, c.pos_enu_m) < 0.01 and ekf.valid


@pytest.mark.parametrize("value", BAD)
@pytest.mark.parametrize("field", GPS_FIELDS, ids=str)
def test_non_finite_gps_fields_are_rejected_and_flagged(clean, field, value):
    ekf = _hover_flight(poison_gps=(field, value))
    assert ekf.status.rejected_inputs[Source.GPS_POS] == 1 and sum(ekf.status.rejected_inputs.values()) == 1
    e, c = ekf.state, clean.state
    assert all(math.isfinite(v) for v in (*e.pos_enu_m, *e.vel_enu_m_s, *e.quat_enu_flu))
    assert math.dist(e.pos_enu_m, c.pos_enu_m) < 0.02 and ekf.valid


@pytest.mark.parametrize("field,value", [(("abs_pressure_hpa", None), 5000.0), (("pressure_alt_m", None), -9000.0),
                                         (("accel_frd_m_s2", 2), -400.0), (("gyro_frd_rad_s", 0), 90.0)])
def test_absurd_readings_are_rejected_too(clean, field, value):
    ekf = _hover_flight(poison_imu=(field, value, 0))
    assert sum(ekf.status.rejected_inputs.values()) == 1
    assert math.dist(ekf.state.pos_enu_m, clean.state.pos_enu_m) < 0.01


def test_a_lost_gyro_makes_the_estimate_invalid():
    states = static((0.0, 0.0, 5.0), on_ground=False).states(2.0, T)
    hook = lambda k, st, sen, ekf: k == 500 and sen.inject_failure(SensorUnit.GYRO, FailureKind.OFF)
    ekf, _, out = fly(states, "px4-gz", EkfParams(EKF2_REQ_GPS_H=0.1), known=True, hook=hook)
    assert not ekf.valid and not ekf.imu_ok and ekf.status.imu_timeout and ekf.status.reason is Reason.MISSING_DATA
    assert out[-1][1].time_us == 998_000                        # the last usable sample's estimate


def _accel_lost_spiral(model: bool):
    """The eq. 37 spiral with the accelerometer off from t = 5 s; with `model`, the assumed
    specific force is the true one (a perfect actuator model). Max errors after t = 5.2 s."""
    states = spiral().states(30.0, T)

    def hook(k, st, sen, ekf):
        if k == 2500:
            sen.inject_failure(SensorUnit.ACCEL, FailureKind.OFF)
        if k >= 2500 and model:
            ekf.set_assumed_force(frd_to_flu(sen.specific_force_frd_m_s2(st)))
    ekf, _, out = fly(states, "px4-gz", EkfParams(EKF2_REQ_GPS_H=0.1), known=True, hook=hook)
    after = out[2600:]
    return (ekf, max(math.dist(s.pos_enu_m, e.pos_enu_m) for s, e in after),
            max(math.dist(s.vel_enu_m_s, e.vel_enu_m_s) for s, e in after),
            max(max(abs(a) for a in att_err(s, e)[:2]) for s, e in after))


def test_without_the_accelerometer_the_filter_flies_on_the_assumed_force():
    # measured: position 0.065 m, velocity 0.068 m/s, tilt 0.69 deg (0.31 before the loss);
    # without a force model (zero acceleration assumed) the velocity error is 0.16 m/s
    ekf, pos, vel, tilt = _accel_lost_spiral(model=True)
    assert ekf.valid and ekf.imu_ok and ekf.status.accel_lost
    assert pos < 0.2 and vel < 0.2 and math.degrees(tilt) < 2.0
    _, pos0, vel0, _ = _accel_lost_spiral(model=False)
    assert pos0 < 0.3 and vel < 0.6 * vel0                      # the model is worth having


def test_without_gps_the_position_is_invalid_after_the_dead_reckoning_timeout():
    states = static((0.0, 0.0, 5.0), on_ground=False).states(9.0, T)
    hook = lambda k, st, sen, ekf: k == 1000 and sen.inject_failure(SensorUnit.GPS, FailureKind.OFF)
    seen = {}

    def watch(k, st, sen, ekf):
        hook(k, st, sen, ekf)
        if k == 3000:
            seen["mid"] = (ekf.valid, ekf.status.reason)
    ekf, _, out = fly(states, "px4-gz", EkfParams(EKF2_REQ_GPS_H=0.1), known=True, hook=watch)
    assert seen["mid"] == (True, Reason.NONE)                   # 4 s without GPS: still dead-reckoning
    st = ekf.status
    assert not st.position_valid and not ekf.valid and st.reason is Reason.NOT_USING_GPS
    assert st.height_valid and st.attitude_valid                # the baro and the IMU carry on
    assert math.dist(out[-1][1].pos_enu_m, out[-1][0].pos_enu_m) < 1.0


def test_the_output_is_the_present_and_the_filter_lags_by_the_delay():
    states = spiral().states(2.0, T)
    ekf, _, out = fly(states, "px4-gz", EkfParams(EKF2_REQ_GPS_H=0.1), known=True)
    assert ekf.state.time_us == 2_000_000 and ekf.horizon_state()[0] == 2_000_000 - 110_000
    # the estimate is the present: its error is far smaller than what 110 ms of motion would be
    s, e = out[-1]
    assert math.dist(e.pos_enu_m, s.pos_enu_m) < 0.1 < 0.11 * math.hypot(*s.vel_enu_m_s)


def test_estimation_is_pure():
    import ast
    from pathlib import Path
    for path in (Path(__file__).resolve().parents[1] / "flightstack" / "estimation").glob("*.py"):
        tree = ast.parse(path.read_text())
        names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        assert not names & {"pymavlink", "socket", "select", "time", "sitl", "closedloop"}, path


# -- deferred horizon work (the flight controller answers first) ----------------------------
def _twin_flight(states, params, known, flip_landed=False):
    """The same samples into an EKF that does each sample's horizon work at once and one that
    defers it (`defer`, then `catch_up` after reading the present, as the flight controller does
    once its answer is sent); with `flip_landed` the land detector's verdict changes at every
    step, between the sample and the catch-up. Returns the largest gap (m, m/s) between the deferred present
    and the corrected one, at the samples without a reset to GPS."""
    sen_a = Sensors(HOME, G, "px4-gz", seed=4, imu_period_s=T, mass_kg=1.5)
    sen_b = Sensors(HOME, G, "px4-gz", seed=4, imu_period_s=T, mass_kg=1.5)
    now, later = Ekf(params, HOME, G), Ekf(params, HOME, G, defer=True)
    if known:
        now.reset(known_state(states[0]))
        later.reset(known_state(states[0]))
    gap_p = gap_v = 0.0
    for k, st in enumerate(states):
        resets = now.reset_count
        for ekf, sen in ((now, sen_a), (later, sen_b)):
            for f in sen.gps_due(st):
                ekf.on_gps(gps_fix(f))
            ekf.on_imu(imu_sample(int(round(st.t_s * 1e6)), sen.inertial(st)))
        early = later.state
        if flip_landed:
            now.set_landed(k % 2 == 0)
            later.set_landed(k % 2 == 0)
        later.catch_up()
        a, b = now.horizon_state(), later.horizon_state()
        assert a[:7] == b[:7] and np.array_equal(a[7], b[7]), f"step {k}: the filters differ"
        assert later.state == now.state, f"step {k}: the corrected present differs"
        if early is not None and now.reset_count == resets:     # (a reset's jump also waits a sample)
            gap_p = max(gap_p, math.dist(early.pos_enu_m, now.state.pos_enu_m))
            gap_v = max(gap_v, math.dist(early.vel_enu_m_s, now.state.vel_enu_m_s))
    return gap_p, gap_v


def test_deferred_horizon_work_keeps_the_filter_and_lags_the_present_by_one_correction():
    """The delayed-horizon work (prediction, fusion, output correction) of a sample may wait until
    after the flight controller's answer: the filter is bit for bit the same, the corrected
    present too, and the present the controller flew on lacks only that sample's output
    correction, 2 ms of a 0.25 s complementary filter. Measured on this spiral: at most 0.20 mm
    and 0.26 mm/s."""
    gap_p, gap_v = _twin_flight(spiral().states(8.0, T), EkfParams(EKF2_REQ_GPS_H=0.1), known=True)
    assert 0.0 < gap_p < 6e-4 and 0.0 < gap_v < 8e-4, (gap_p, gap_v)


def test_deferred_horizon_work_uses_the_land_verdict_it_would_have_had():
    """On the ground without GPS (alignment, then fake position and zero-velocity fusion at
    rest, which only a landed vehicle gets) with the land detector changing its verdict between
    every sample and its deferred horizon work: the verdict reaches the filter at the next
    sample's horizon, as it does without deferring."""
    states = static((0.0, 0.0, 0.0)).states(4.0, T)
    _twin_flight(states, EkfParams(EKF2_REQ_GPS_H=100.0), known=False, flip_landed=True)
