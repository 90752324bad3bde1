"""Sensor models (sitl.sensors) and their profiles (sitl.sensor_profile).

Geometry is checked against hand-built rotation matrices, the ISA's tabulated values and the
geodesy module (exact profile). Noise is checked by its statistics: each tolerance is stated next
to the sample size that sets it (about 4 standard errors of the estimate), so a model that is
wrong by more than that fails.
"""
import ast
import dataclasses
import math
import statistics
from pathlib import Path

import pytest

from quadcommon.config import ConfigError
from quadcommon.frames import euler_ned_frd_to_enu_flu, euler_to_quat, quat_to_euler
from quadcommon.geodesy import DEFAULT_HOME, Home
from sitl.plant import PlantState
from sitl.sensor_profile import EXACT, SensorProfile, load_profile, profile_names
from sitl.sensors import (FIELDS_ACCEL, FIELDS_ALL, FIELDS_BARO, FIELDS_GYRO, FIELDS_MAG, GPS_FIX_3D,
                          GPS_FIX_NONE, MAG_FIELD_NED_GAUSS, FailureKind, Sensors, SensorUnit,
                          isa_altitude_m, isa_pressure_hpa, isa_temperature_degc)

G = 9.81
HOME = Home(*DEFAULT_HOME)
T = 0.002                                  # control period of every test (500 Hz)


def state(t_s=0.0, pos_enu=(0.0, 0.0, 0.0), vel_enu=(0.0, 0.0, 0.0), accel_enu=(0.0, 0.0, 0.0),
          rpy_ned_frd=(0.0, 0.0, 0.0), rates_flu=(0.0, 0.0, 0.0), thrust=(0.0,) * 4) -> PlantState:
    """A snapshot with its attitude given as NED/FRD Euler angles (roll, pitch nose-up, heading)."""
    q = euler_to_quat(*euler_ned_frd_to_enu_flu(*rpy_ned_frd))
    return PlantState(t_s, pos_enu, vel_enu, q, rates_flu, accel_enu, thrust, (0.0,) * 6, False)


def exact(**kw) -> Sensors:
    return Sensors(HOME, G, "none", **kw)


def profile(**kw) -> SensorProfile:
    return dataclasses.replace(EXACT, name="test", **kw)


def r_ned_frd(roll, pitch, yaw):
    """Body FRD -> NED rotation matrix, ZYX, written out independently of quadcommon.frames."""
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    return ((cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
            (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
            (-sp, cp * sr, cp * cr))


def to_body(r, v):
    """R^T v: a NED vector in body FRD."""
    return tuple(sum(r[i][j] * v[i] for i in range(3)) for j in range(3))


def close(a, b, tol=1e-9):
    return all(abs(x - y) <= tol for x, y in zip(a, b))


def ticks(sen: Sensors, n: int, st: PlantState | None = None, t0: float = 0.0):
    """n control ticks at a fixed state: (inertial, fixes due) per tick."""
    st = st or state()
    out = []
    for k in range(n):
        s = st._replace(t_s=t0 + k * T)
        out.append((sen.inertial(s), sen.gps_due(s)))
    return out


def lag_corr(x, lag=1):
    m = statistics.fmean(x)
    d = [v - m for v in x]
    return sum(a * b for a, b in zip(d, d[lag:])) / sum(a * a for a in d)


# -- geometry (exact profile) ---------------------------------------------------------------
def test_imu_at_rest_reads_minus_g_on_body_z():
    s = exact().inertial(state())
    assert close(s.accel_frd_m_s2, (0.0, 0.0, -G), 1e-12)
    assert s.gyro_frd_rad_s == (0.0, 0.0, 0.0)
    assert s.fields_updated == FIELDS_ALL


def test_imu_in_free_fall_reads_zero():
    for rpy in [(0.0, 0.0, 0.0), (0.3, -0.2, 1.0), (2.0, 1.0, -2.5)]:
        s = exact().inertial(state(accel_enu=(0.0, 0.0, -G), rpy_ned_frd=rpy))
        assert close(s.accel_frd_m_s2, (0.0, 0.0, 0.0), 1e-12), rpy


@pytest.mark.parametrize("rpy", [(0.0, 0.0, 0.0), (0.0, 0.0, math.pi / 2), (math.pi / 2, 0.0, 0.0),
                                 (0.0, math.radians(30), 0.0), (0.4, -0.7, 2.2), (-2.9, 1.2, -0.6)])
def test_rotated_attitude_gives_the_body_vectors(rpy):
    """Specific force, magnetic field and attitude in the body, against R_ned_frd^T built by hand."""
    accel_ned = (0.5, -1.0, 2.0)
    accel_enu = (accel_ned[1], accel_ned[0], -accel_ned[2])
    sen = exact()
    st = state(accel_enu=accel_enu, rpy_ned_frd=rpy, rates_flu=(0.1, 0.2, 0.3))
    r = r_ned_frd(*rpy)
    f_ned = (accel_ned[0], accel_ned[1], accel_ned[2] - G)   # specific force = a - g, g down
    s = sen.inertial(st)
    assert close(s.accel_frd_m_s2, to_body(r, f_ned), 1e-9)
    assert close(s.mag_frd_gauss, to_body(r, MAG_FIELD_NED_GAUSS), 1e-12)
    assert close(s.gyro_frd_rad_s, (0.1, -0.2, -0.3), 0.0)
    truth = sen.truth(st)
    assert close(quat_to_euler(truth.quat_ned_frd), rpy, 1e-9)
    assert close(truth.accel_frd_m_s2, s.accel_frd_m_s2, 0.0)


def test_named_attitudes_read_as_expected():
    # Facing north, level: the body axes are NED, so the field reads as given.
    assert close(exact().inertial(state()).mag_frd_gauss, MAG_FIELD_NED_GAUSS, 1e-12)
    # Facing north, right wing down 90 deg: body y points down, body z points west.
    s = exact().inertial(state(rpy_ned_frd=(math.pi / 2, 0.0, 0.0)))
    assert close(s.accel_frd_m_s2, (0.0, -G, 0.0), 1e-12)
    assert close(s.mag_frd_gauss, (0.21, 0.43, -0.015), 1e-12)
    # Facing east (ENU yaw 0, the plant's start): body x east, body y south.
    q_east = euler_to_quat(0.0, 0.0, 0.0)
    st = PlantState(0.0, (0.0,) * 3, (0.0,) * 3, q_east, (0.0,) * 3, (0.0,) * 3, (0.0,) * 4, (0.0,) * 6, True)
    assert close(exact().inertial(st).mag_frd_gauss, (0.015, -0.21, 0.43), 1e-12)


def test_isa_matches_the_standard_table_and_round_trips():
    assert isa_pressure_hpa(0.0) == pytest.approx(1013.25, abs=1e-9)
    # US Standard Atmosphere 1976 (geopotential altitude): 89874.6, 54019.9 and 22632.1 Pa.
    assert isa_pressure_hpa(1000.0) == pytest.approx(898.746, abs=0.001)
    assert isa_pressure_hpa(5000.0) == pytest.approx(540.199, abs=0.001)
    assert isa_pressure_hpa(11000.0) == pytest.approx(226.321, abs=0.001)
    assert isa_temperature_degc(0.0) == pytest.approx(15.0, abs=1e-12)
    assert isa_temperature_degc(1000.0) == pytest.approx(8.5, abs=1e-12)
    for h in (-300.0, 0.0, 488.0, 1234.5, 8000.0):
        assert isa_altitude_m(isa_pressure_hpa(h)) == pytest.approx(h, abs=1e-6)


def test_baro_reads_home_altitude_plus_height():
    s = exact().inertial(state(pos_enu=(3.0, 4.0, 12.5)))
    assert s.pressure_alt_m == pytest.approx(HOME.alt_m + 12.5, abs=1e-9)
    assert isa_altitude_m(s.abs_pressure_hpa) == pytest.approx(HOME.alt_m + 12.5, abs=1e-6)
    assert s.temperature_degc == pytest.approx(15.0 - 0.0065 * (HOME.alt_m + 12.5), abs=1e-9)


def test_gps_round_trips_through_geodesy():
    home = Home(47.397742, 8.545594, 488.0)
    (g,) = Sensors(home, G, "none").gps_due(state(pos_enu=(30.0, -40.0, 5.0), vel_enu=(1.0, 2.0, -0.5)))
    assert g.fix_type == GPS_FIX_3D and g.satellites == 10 and g.time_us == g.measured_us == 0
    north, east, down = home.to_local(g.lat_deg, g.lon_deg, g.alt_amsl_m)
    assert (north, east, down) == pytest.approx((-40.0, 30.0, -5.0), abs=1e-6)
    assert g.alt_amsl_m == pytest.approx(493.0, abs=1e-9)
    assert g.vel_ned_m_s == (2.0, 1.0, 0.5)
    assert g.eph_m == g.epv_m == 0.01                  # the reported accuracy never reads as perfect


def test_truth_is_exact_and_in_ned():
    t = exact().truth(state(pos_enu=(1.0, 2.0, 3.0), vel_enu=(4.0, 5.0, 6.0)))
    assert t.pos_ned_m == (2.0, 1.0, -3.0) and t.vel_ned_m_s == (5.0, 4.0, -6.0)
    assert HOME.to_local(t.lat_deg, t.lon_deg, t.alt_amsl_m) == pytest.approx((2.0, 1.0, -3.0), abs=1e-6)


def test_gps_warmup_gives_fix_0_then_3():
    sen = Sensors(HOME, G, "px4-gz", seed=1, gps_warmup_s=2.0)
    fixes = [f for _, due in ticks(sen, 1300) for f in due]       # 2.6 s
    before = [f for f in fixes if f.measured_us < 2_000_000]
    after = [f for f in fixes if f.measured_us >= 2_000_000]
    assert before and all(f.fix_type == GPS_FIX_NONE and f.satellites == 0 and math.isnan(f.eph_m)
                          and (f.lat_deg, f.lon_deg) == (0.0, 0.0) for f in before)
    assert after and all(f.fix_type == GPS_FIX_3D for f in after)
    assert HOME.to_local(after[0].lat_deg, after[0].lon_deg, after[0].alt_amsl_m) == pytest.approx((0, 0, 0), abs=0.3)


def test_zero_noise_gives_the_exact_model_every_time():
    sen = exact(seed=123)
    st = state(pos_enu=(1.0, 2.0, 3.0), accel_enu=(0.1, 0.2, 0.3), rpy_ned_frd=(0.1, 0.2, 0.3),
               rates_flu=(0.4, 0.5, 0.6))
    first = sen.inertial(st)
    for k in range(1, 10):
        assert sen.inertial(st._replace(t_s=k * T)) == first
    truth = sen.truth(st)
    assert first.accel_frd_m_s2 == truth.accel_frd_m_s2
    assert first.pressure_alt_m == truth.alt_amsl_m


# -- profiles -------------------------------------------------------------------------------
def test_builtin_profiles_load_and_px4_gz_is_the_default():
    assert profile_names() == ["adis16448", "harsh", "none", "px4-gz"]
    for name in profile_names():
        assert load_profile(name).name == name
    assert load_profile("none").exact and not load_profile("px4-gz").exact
    assert Sensors(HOME, G).profile == load_profile("px4-gz")
    gz = load_profile("px4-gz")
    assert gz.gps_delay_s == 0.11 and gz.gps_rate_hz == 10.0 and gz.baro_noise_pa == 3.0


def test_a_bad_profile_file_names_the_file_line_and_key(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nbaro_noise_pa: 1.0\ngps_delay_s: -0.1\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml:3: gps_delay_s: must be >= 0"):
        load_profile(str(bad))
    bad.write_text("name: bad\ngyro_noise_rad_s: [1, 2, 3]\n")
    with pytest.raises(ConfigError, match=r"bad\.yaml:2: gyro_noise_rad_s: unknown key \(did you mean gyro_noise_rad_s_rthz\?\)"):
        load_profile(str(bad))
    with pytest.raises(ConfigError, match="unknown sensor profile 'nope'"):
        load_profile("nope")


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf])
def test_bad_values_are_refused(bad):
    with pytest.raises(ValueError, match="baro_noise_pa"):
        profile(baro_noise_pa=bad)
    with pytest.raises(ValueError, match="warm-up"):
        Sensors(HOME, G, gps_warmup_s=bad)


def test_vibration_needs_the_mass():
    with pytest.raises(ValueError, match="needs the vehicle's mass"):
        Sensors(HOME, G, "harsh")
    Sensors(HOME, G, "harsh", mass_kg=1.5)


# -- noise statistics -----------------------------------------------------------------------
def test_white_noise_has_the_configured_spread():
    """Per-sample sigma = density / sqrt(T). n = 4000 samples: the sample std is within ~1.1 %
    (1 standard error), so 5 % is about 4.5 standard errors."""
    p = profile(gyro_noise_rad_s_rthz=(1e-3, 2e-3, 3e-3), accel_noise_m_s2_rthz=(0.01, 0.02, 0.03),
                mag_noise_gauss=0.005, baro_noise_pa=4.0)
    sen = Sensors(HOME, G, p, seed=0)
    ref = exact().inertial(state(pos_enu=(1.0, 2.0, 3.0)))
    rows = [s for s, _ in ticks(sen, 4000, state(pos_enu=(1.0, 2.0, 3.0)))]
    for axis in range(3):
        gy = [s.gyro_frd_rad_s[axis] - ref.gyro_frd_rad_s[axis] for s in rows]
        ax = [s.accel_frd_m_s2[axis] - ref.accel_frd_m_s2[axis] for s in rows]
        assert statistics.pstdev(gy) == pytest.approx(p.gyro_noise_rad_s_rthz[axis] / math.sqrt(T), rel=0.05)
        assert statistics.pstdev(ax) == pytest.approx(p.accel_noise_m_s2_rthz[axis] / math.sqrt(T), rel=0.05)
        assert abs(statistics.fmean(ax)) < 4 * p.accel_noise_m_s2_rthz[axis] / math.sqrt(T) / math.sqrt(4000)
        mz = [s.mag_frd_gauss[axis] - ref.mag_frd_gauss[axis] for s in rows]
        assert statistics.pstdev(mz) == pytest.approx(0.005, rel=0.05)
    dp = [(s.abs_pressure_hpa - ref.abs_pressure_hpa) * 100.0 for s in rows]
    assert statistics.pstdev(dp) == pytest.approx(4.0, rel=0.05)
    # pressure_alt is the ISA altitude of the noisy pressure
    assert all(s.pressure_alt_m == pytest.approx(isa_altitude_m(s.abs_pressure_hpa), abs=1e-9) for s in rows[:50])


def test_the_same_density_means_the_same_noise_at_any_rate():
    p = profile(gyro_noise_rad_s_rthz=(1e-3, 1e-3, 1e-3))
    for period in (0.001, 0.004):
        sen = Sensors(HOME, G, p, imu_period_s=period)
        gx = [sen.inertial(state(t_s=k * period)).gyro_frd_rad_s[0] for k in range(4000)]
        assert statistics.pstdev(gx) == pytest.approx(1e-3 / math.sqrt(period), rel=0.05)


def test_bias_random_walk_grows_as_its_density_says():
    """Pure random walk (tau = inf), no white noise: reading - truth is the bias. Increments over
    L ticks have variance q^2 L T. 200 non-overlapping increments x 3 axes = 600 samples: the
    variance is within 6 % (1 s.e.), so 25 % is about 4 s.e."""
    q = 0.01
    sen = Sensors(HOME, G, profile(gyro_bias_walk_rad_s2_rthz=(q, q, q)), seed=2)
    lag = 100
    rows = [s.gyro_frd_rad_s for s, _ in ticks(sen, 200 * lag + 1)]
    assert rows[0] != (0.0, 0.0, 0.0)
    inc = [rows[k + lag][a] - rows[k][a] for k in range(0, 200 * lag, lag) for a in range(3)]
    var = statistics.fmean(v * v for v in inc)
    assert var == pytest.approx(q * q * lag * T, rel=0.25)


def test_gauss_markov_bias_is_stationary_with_its_correlation_time():
    """tau = 0.5 s, stationary sigma = walk sqrt(tau/2); increments over a lag L have mean square
    2 sigma^2 (1 - exp(-L T / tau)). 100 s = 200 correlation times x 3 axes: the std is within
    ~4 % (1 s.e.), 20 % allows about 5; 600 non-overlapping increments at L = tau / T give the
    mean square within ~6 % (1 s.e.), 25 % is about 4."""
    tau, walk = 0.5, 0.02
    p = profile(accel_bias_walk_m_s3_rthz=(walk, walk, walk), accel_bias_tau_s=tau)
    sen = Sensors(HOME, G, p, seed=4)
    ref = exact().inertial(state()).accel_frd_m_s2
    rows = [s.accel_frd_m_s2 for s, _ in ticks(sen, 50_000)]
    sigma = walk * math.sqrt(tau / 2.0)
    lag = int(tau / T)
    sq = []
    for a in range(3):
        b = [r[a] - ref[a] for r in rows]
        assert statistics.pstdev(b) == pytest.approx(sigma, rel=0.2)
        sq += [(b[k + lag] - b[k]) ** 2 for k in range(0, len(b) - lag, lag)]
    assert statistics.fmean(sq) == pytest.approx(2 * sigma ** 2 * (1 - math.exp(-1.0)), rel=0.25)


def test_turn_on_bias_is_constant_and_spread_by_its_sigma():
    """300 power-ons x 3 axes = 900 draws: the std is within 2.4 % (1 s.e.); 10 % is 4 s.e."""
    sig = 0.05
    p = profile(gyro_turn_on_bias_rad_s=(sig, sig, sig))
    draws = []
    for seed in range(300):
        sen = Sensors(HOME, G, p, seed=seed)
        first = sen.inertial(state()).gyro_frd_rad_s
        assert sen.inertial(state(t_s=T)).gyro_frd_rad_s == first    # constant
        draws.extend(first)
    assert statistics.pstdev(draws) == pytest.approx(sig, rel=0.1)


def test_vibration_noise_grows_with_thrust():
    p = profile(accel_noise_m_s2_rthz=(0.001, 0.001, 0.001), accel_vibration_m_s2_rthz=(0.0, 0.0, 0.01))
    hover = 1.5 * G / 4.0
    sds = []
    for k in (0.0, 1.0, 2.0):
        sen = Sensors(HOME, G, p, mass_kg=1.5, seed=1)
        rows = [s for s, _ in ticks(sen, 3000, state(thrust=(k * hover,) * 4))]
        sds.append(statistics.pstdev(r.accel_frd_m_s2[2] for r in rows))
    expect = [math.hypot(0.001, 0.01 * k) / math.sqrt(T) for k in (0.0, 1.0, 2.0)]
    assert sds == pytest.approx(expect, rel=0.06)


def test_gps_error_is_gauss_markov_and_eph_tells_the_truth():
    """px4-gz: sigma_h 0.0246 m, tau 0.455 s, sampled at 10 Hz: lag-1 correlation exp(-0.1/0.455)
    = 0.80. 4000 fixes (400 s): the correlation is within 0.01 (1 s.e.) -> 0.04; the effective
    sample size is ~450, so the std is within ~3.4 % (1 s.e.) -> 15 %."""
    sen = Sensors(HOME, G, "px4-gz", seed=3)
    p = sen.profile
    st = state(pos_enu=(0.0, 0.0, 10.0), vel_enu=(1.0, 0.0, 0.0))
    errs, vel_errs, eph, epv = [], [], set(), set()
    for k in range(4000):
        for f in sen.gps_due(st._replace(t_s=k * 0.1)):
            n, e, d = HOME.to_local(f.lat_deg, f.lon_deg, f.alt_amsl_m)
            errs.append((n, e, d + 10.0))
            vel_errs.append((f.vel_ned_m_s[0], f.vel_ned_m_s[1] - 1.0, f.vel_ned_m_s[2]))
            eph.add(f.eph_m)
            epv.add(f.epv_m)
    assert len(errs) > 3990
    for a, sigma in ((0, p.gps_pos_sigma_h_m), (1, p.gps_pos_sigma_h_m), (2, p.gps_pos_sigma_v_m)):
        x = [e[a] for e in errs]
        assert statistics.pstdev(x) == pytest.approx(sigma, rel=0.15)
        assert lag_corr(x) == pytest.approx(math.exp(-0.1 / p.gps_pos_tau_s), abs=0.04)
    assert eph == {p.gps_pos_sigma_h_m} and epv == {p.gps_pos_sigma_v_m}
    rms_h = math.sqrt(statistics.fmean(e[0] ** 2 for e in errs))
    assert eph.pop() == pytest.approx(rms_h, rel=0.15)            # eph is the actual 1-sigma
    for a, sigma in ((0, p.gps_vel_sigma_h_m_s), (2, p.gps_vel_sigma_v_m_s)):
        x = [e[a] for e in vel_errs]
        assert statistics.pstdev(x) == pytest.approx(sigma, rel=0.12)
        assert lag_corr(x) == pytest.approx(math.exp(-0.1 / p.gps_vel_tau_s), abs=0.05)


def test_gps_is_delivered_exactly_its_delay_late():
    """A fix measured at t (the first tick at or after each 1/rate mark) arrives at t + delay and
    holds the position of time t; HIL_GPS.time_usec is the delivery time."""
    p = profile(gps_rate_hz=10.0, gps_delay_s=0.11)
    sen = Sensors(HOME, G, p)
    got = []
    for k in range(1000):                                           # 2 s
        t = k * T
        for f in sen.gps_due(state(t_s=t, pos_enu=(t, 0.0, 0.0))):  # x east = t
            got.append((k * 2000, f))
    assert [t for t, _ in got] == [110_000 + 100_000 * i for i in range(len(got))]
    for t_us, f in got:
        assert f.time_us == t_us and f.measured_us == t_us - 110_000
        east = HOME.to_local(f.lat_deg, f.lon_deg, f.alt_amsl_m)[1]
        assert east == pytest.approx(f.measured_us * 1e-6, abs=1e-6)
    # a rate that does not divide the control rate keeps its average
    sen = Sensors(HOME, G, profile(gps_rate_hz=7.0))
    n = sum(len(due) for _, due in ticks(sen, 5000))
    assert n == 70


def test_mag_and_baro_refresh_at_their_rates_and_hold_in_between():
    sen = Sensors(HOME, G, "px4-gz", seed=1)                        # mag 100 Hz, baro 50 Hz
    rows = [s for s, _ in ticks(sen, 50)]
    mag_ticks = [k for k, s in enumerate(rows) if s.fields_updated & FIELDS_MAG]
    baro_ticks = [k for k, s in enumerate(rows) if s.fields_updated & FIELDS_BARO]
    assert mag_ticks == list(range(0, 50, 5)) and baro_ticks == list(range(0, 50, 10))
    assert all(s.fields_updated & (FIELDS_GYRO | FIELDS_ACCEL) == FIELDS_GYRO | FIELDS_ACCEL for s in rows)
    assert rows[1].mag_frd_gauss == rows[0].mag_frd_gauss and rows[5].mag_frd_gauss != rows[0].mag_frd_gauss
    assert rows[9].abs_pressure_hpa == rows[0].abs_pressure_hpa != rows[10].abs_pressure_hpa


def test_baro_drift_is_gauss_markov_in_pressure():
    """Drift sigma 10 Pa, tau 1 s, sampled at its 50 Hz, no white noise; 200 s = 200 correlation
    times: the std is within ~5 % (1 s.e.), 20 % is 4; the lag-1 correlation exp(-0.02) within
    0.01."""
    sen = Sensors(HOME, G, profile(baro_rate_hz=50.0, baro_drift_pa=10.0, baro_drift_tau_s=1.0), seed=5)
    p0 = isa_pressure_hpa(HOME.alt_m)
    d = [(sen.inertial(state(t_s=k * 0.02)).abs_pressure_hpa - p0) * 100.0 for k in range(10_000)]
    assert statistics.pstdev(d) == pytest.approx(10.0, rel=0.2)
    assert lag_corr(d) == pytest.approx(math.exp(-0.02), abs=0.01)


# -- seeds ----------------------------------------------------------------------------------
def test_noise_is_seeded_and_deterministic():
    def run(seed):
        return ticks(Sensors(HOME, G, "adis16448", seed=seed), 200, state(pos_enu=(1.0, 2.0, 3.0)))
    a, b, c = run(3), run(3), run(4)
    assert a == b
    assert a != c
    assert len({r[0].accel_frd_m_s2 for r in a}) == 200     # it is noise: every draw differs


def test_written_out_gauss_draws_what_random_gauss_draws():
    """sensors._gauss3 replaces three Random.gauss calls on the per-tick path: the same numbers
    bit for bit and the same generator state after, whichever half of a Box-Muller pair the
    generator holds (single draws in between shift it), with zero and negative sigmas too."""
    import random
    from sitl.sensors import _gauss3
    ours, theirs = random.Random("gauss3"), random.Random("gauss3")
    for k in range(20000):
        sigmas = ((0.1, 2.0, 0.0), (3.0, -1.0, 1e-9), (1.0, 1.0, 1.0))[k % 3]
        assert _gauss3(ours, *sigmas) == tuple(theirs.gauss(0.0, s) for s in sigmas)
        if k % 5 == 0:
            assert ours.gauss(0.0, 0.5) == theirs.gauss(0.0, 0.5)
        assert ours.getstate() == theirs.getstate()


@pytest.mark.parametrize("profile", ["px4-gz", "adis16448"])
def test_noise_drawn_ahead_is_the_noise_drawn_in_time(profile):
    """Sensors.draw_ahead (the plant calls it after each send) changes no reading: called once,
    twice or not at all between ticks, and across gyro and accel failures that skip draws.
    (adis16448 has bias walks, so nothing may be drawn ahead there.)"""
    def run(ahead: bool):
        sen = Sensors(HOME, G, profile, seed=5)
        st = state(pos_enu=(1.0, 2.0, 3.0), rates_flu=(0.1, -0.2, 0.3))
        out = []
        for k in range(400):
            if k in (50, 120):
                sen.inject_failure(SensorUnit.GYRO, FailureKind.OFF if k == 50 else FailureKind.STUCK)
            if k in (80, 200):
                sen.inject_failure(SensorUnit.GYRO if k == 200 else SensorUnit.ACCEL, FailureKind.OK)
            if k == 90:
                sen.inject_failure(SensorUnit.ACCEL, FailureKind.OFF)
            s = st._replace(t_s=k * T)
            out.append((sen.inertial(s), sen.gps_due(s)))
            for _ in range(k % 3 if ahead else 0):
                sen.draw_ahead()
        return out
    drawn_ahead, in_time = run(True), run(False)
    assert drawn_ahead == in_time
    # there is noise to draw: 250 fresh readings (150 ticks are off or stuck) and the zeros
    assert len({r[0].gyro_frd_rad_s for r in in_time}) == 251


def test_one_sensors_figures_do_not_change_anothers_draws():
    base = load_profile("adis16448")
    others = [dataclasses.replace(base, gps_pos_sigma_h_m=5.0, baro_noise_pa=9.0, mag_noise_gauss=0.1),
              dataclasses.replace(base, accel_noise_m_s2_rthz=(0.1, 0.1, 0.1)),
              dataclasses.replace(base, gyro_noise_rad_s_rthz=(0.1, 0.1, 0.1))]
    ref = ticks(Sensors(HOME, G, base, seed=5), 100)
    changed = [ticks(Sensors(HOME, G, p, seed=5), 100) for p in others]
    gyro = lambda rows: [s.gyro_frd_rad_s for s, _ in rows]
    accel = lambda rows: [s.accel_frd_m_s2 for s, _ in rows]
    assert gyro(changed[0]) == gyro(ref) and accel(changed[0]) == accel(ref)
    assert gyro(changed[1]) == gyro(ref) and accel(changed[1]) != accel(ref)
    assert accel(changed[2]) == accel(ref) and gyro(changed[2]) != gyro(ref)


# -- failures -------------------------------------------------------------------------------
def test_off_clears_the_sensors_bits_and_sends_zeros():
    sen = Sensors(HOME, G, "px4-gz", seed=1)
    for unit, bits in ((SensorUnit.GYRO, FIELDS_GYRO), (SensorUnit.ACCEL, FIELDS_ACCEL),
                       (SensorUnit.MAG, FIELDS_MAG), (SensorUnit.BARO, FIELDS_BARO)):
        sen.reset_schedule()
        sen.inject_failure(unit, FailureKind.OFF)
        assert sen.failure(unit) is FailureKind.OFF
        s = sen.inertial(state())
        assert s.fields_updated == FIELDS_ALL & ~bits
        values = {SensorUnit.GYRO: s.gyro_frd_rad_s, SensorUnit.ACCEL: s.accel_frd_m_s2,
                  SensorUnit.MAG: s.mag_frd_gauss,
                  SensorUnit.BARO: (s.abs_pressure_hpa, s.pressure_alt_m, s.temperature_degc)}[unit]
        assert values == (0.0, 0.0, 0.0)
        sen.inject_failure(unit, FailureKind.OK)
        sen.reset_schedule()
        assert sen.inertial(state()).fields_updated == FIELDS_ALL


def test_stuck_freezes_the_last_value_with_its_bits_set():
    sen = Sensors(HOME, G, "px4-gz", seed=1)
    rows = [s for s, _ in ticks(sen, 10)]
    for unit in (SensorUnit.GYRO, SensorUnit.ACCEL, SensorUnit.MAG, SensorUnit.BARO):
        sen.inject_failure(unit, FailureKind.STUCK)
    later = [s for s, _ in ticks(sen, 20, state(pos_enu=(0.0, 0.0, 5.0), rates_flu=(1.0, 0.0, 0.0)), t0=0.02)]
    assert all(s.gyro_frd_rad_s == rows[-1].gyro_frd_rad_s and s.accel_frd_m_s2 == rows[-1].accel_frd_m_s2
               and s.mag_frd_gauss == rows[-1].mag_frd_gauss and s.pressure_alt_m == rows[-1].pressure_alt_m
               for s in later)
    assert later[0].fields_updated == FIELDS_ALL
    for unit in SensorUnit:
        sen.inject_failure(unit, FailureKind.OK)
    s = sen.inertial(state(t_s=0.1, pos_enu=(0.0, 0.0, 5.0), rates_flu=(1.0, 0.0, 0.0)))
    assert s.gyro_frd_rad_s[0] == pytest.approx(1.0, abs=0.01) and s.pressure_alt_m == pytest.approx(493.0, abs=1.0)


def test_gps_off_stuck_wrong_and_ok():
    sen = Sensors(HOME, G, "none")
    def fixes(t0, n=250):
        return [f for _, due in ticks(sen, n, state(pos_enu=(0.0, 0.0, 1.0)), t0=t0) for f in due]
    assert len(fixes(0.0)) == 5
    sen.inject_failure(SensorUnit.GPS, FailureKind.OFF)
    assert fixes(0.5) == []
    sen.inject_failure(SensorUnit.GPS, FailureKind.OK)
    ok = fixes(1.0)
    sen.inject_failure(SensorUnit.GPS, FailureKind.WRONG)               # 50 m north by default
    wrong = fixes(1.5)
    north = [HOME.to_local(f.lat_deg, f.lon_deg, f.alt_amsl_m)[0] for f in wrong]
    assert north == pytest.approx([50.0] * 5, abs=1e-6) and wrong[0].eph_m == ok[0].eph_m
    sen.inject_failure(SensorUnit.GPS, FailureKind.STUCK)
    stuck = [f for _, due in ticks(sen, 250, state(pos_enu=(9.0, 9.0, 9.0)), t0=2.0) for f in due]
    assert len(stuck) == 5 and all(f[:8] == wrong[-1][:8] for f in stuck)
    assert [f.time_us for f in stuck] == [2_000_000 + 100_000 * i for i in range(5)]
    with pytest.raises(ValueError, match="not modelled for the gyro"):
        sen.inject_failure(SensorUnit.GYRO, FailureKind.WRONG)


def test_gps_off_loses_the_fixes_in_flight():
    sen = Sensors(HOME, G, profile(gps_delay_s=0.11))
    ticks(sen, 30)                                       # one fix measured at t = 0, not delivered yet
    sen.inject_failure(SensorUnit.GPS, FailureKind.OFF)
    assert [f for _, due in ticks(sen, 100, t0=0.06) for f in due] == []


def test_failure_enums_are_mavlinks_numbers():
    assert [u.value for u in SensorUnit] == [0, 1, 2, 3, 4]     # FAILURE_UNIT_SENSOR_GYRO..GPS
    assert [k.value for k in FailureKind] == [0, 1, 2, 4]      # FAILURE_TYPE_OK, OFF, STUCK, WRONG


def test_sensor_models_are_pure():
    for name in ("sensors.py", "sensor_profile.py"):
        path = Path(__file__).resolve().parents[1] / "sitl" / name
        tree = ast.parse(path.read_text())
        names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        names |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        assert not names & {"pymavlink", "socket", "select", "time", "flightstack", "numpy"}, name
