"""Sensor models (sitl.sensors): pure functions of a PlantState, checked against hand-built
rotation matrices, the ISA's tabulated values and the geodesy module."""
import ast
import math
import statistics
from pathlib import Path

import pytest

from quadcommon.frames import euler_ned_frd_to_enu_flu, euler_to_quat, quat_to_euler
from quadcommon.geodesy import DEFAULT_HOME, Home
from sitl.plant import PlantState
from sitl.sensors import (GPS_FIX_3D, GPS_FIX_NONE, MAG_FIELD_NED_GAUSS, SensorNoise, Sensors,
                          isa_altitude_m, isa_pressure_hpa, isa_temperature_degc)

G = 9.81
HOME = Home(*DEFAULT_HOME)


def state(t_s=0.0, pos_enu=(0.0, 0.0, 0.0), vel_enu=(0.0, 0.0, 0.0), accel_enu=(0.0, 0.0, 0.0),
          rpy_ned_frd=(0.0, 0.0, 0.0), rates_flu=(0.0, 0.0, 0.0)) -> PlantState:
    """A snapshot with its attitude given as NED/FRD Euler angles (roll, pitch nose-up, heading)."""
    q = euler_to_quat(*euler_ned_frd_to_enu_flu(*rpy_ned_frd))
    return PlantState(t_s, pos_enu, vel_enu, q, rates_flu, accel_enu, (0.0,) * 4, (0.0,) * 6, False)


def exact(**kw) -> Sensors:
    return Sensors(HOME, G, SensorNoise.off(), **kw)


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


def test_imu_at_rest_reads_minus_g_on_body_z():
    s = exact().inertial(state())
    assert close(s.accel_frd_m_s2, (0.0, 0.0, -G), 1e-12)
    assert s.gyro_frd_rad_s == (0.0, 0.0, 0.0)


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
    g = Sensors(home, G, SensorNoise.off()).gps(state(pos_enu=(30.0, -40.0, 5.0), vel_enu=(1.0, 2.0, -0.5)))
    assert g.fix_type == GPS_FIX_3D and g.satellites == 10
    north, east, down = home.to_local(g.lat_deg, g.lon_deg, g.alt_amsl_m)
    assert (north, east, down) == pytest.approx((-40.0, 30.0, -5.0), abs=1e-6)
    assert g.alt_amsl_m == pytest.approx(493.0, abs=1e-9)
    assert g.vel_ned_m_s == (2.0, 1.0, 0.5)


def test_truth_is_exact_and_in_ned():
    t = exact().truth(state(pos_enu=(1.0, 2.0, 3.0), vel_enu=(4.0, 5.0, 6.0)))
    assert t.pos_ned_m == (2.0, 1.0, -3.0) and t.vel_ned_m_s == (5.0, 4.0, -6.0)
    assert HOME.to_local(t.lat_deg, t.lon_deg, t.alt_amsl_m) == pytest.approx((2.0, 1.0, -3.0), abs=1e-6)


def test_gps_warmup_gives_fix_0_then_3():
    sen = Sensors(HOME, G, SensorNoise(), seed=1, gps_warmup_s=2.0)
    before = sen.gps(state(t_s=1.998))
    assert before.fix_type == GPS_FIX_NONE and before.satellites == 0
    assert (before.lat_deg, before.lon_deg) == (0.0, 0.0) and math.isnan(before.eph_m)
    after = sen.gps(state(t_s=2.0))
    assert after.fix_type == GPS_FIX_3D
    assert HOME.to_local(after.lat_deg, after.lon_deg, after.alt_amsl_m) == pytest.approx((0, 0, 0), abs=1.0)
    assert exact().gps(state(t_s=0.0)).fix_type == GPS_FIX_3D   # no warm-up: a fix from the start


def readings(sen: Sensors, n: int):
    st = state(pos_enu=(1.0, 2.0, 3.0), rpy_ned_frd=(0.1, 0.2, 0.3))
    return [(sen.inertial(st), sen.gps(st)) for _ in range(n)]


def test_noise_is_seeded_and_deterministic():
    a = readings(Sensors(HOME, G, SensorNoise(), seed=3), 50)
    b = readings(Sensors(HOME, G, SensorNoise(), seed=3), 50)
    c = readings(Sensors(HOME, G, SensorNoise(), seed=4), 50)
    assert a == b
    assert a != c
    assert len({r[0].accel_frd_m_s2 for r in a}) == 50      # it is noise: every draw differs


def test_noise_has_the_configured_spread():
    noise = SensorNoise(accel_m_s2=0.2, gyro_rad_s=0.01, mag_gauss=0.005, baro_m=0.5,
                        gps_pos_m=1.0, gps_vel_m_s=0.1)
    sen = Sensors(HOME, G, noise, seed=0)
    ref = exact()
    st = state(pos_enu=(1.0, 2.0, 3.0))
    n = 4000
    ax, gy, mz, alt, gps_n, gps_vd = [], [], [], [], [], []
    r0, g0 = ref.inertial(st), ref.gps(st)
    n0 = HOME.to_local(g0.lat_deg, g0.lon_deg, g0.alt_amsl_m)[0]
    for _ in range(n):
        s, g = sen.inertial(st), sen.gps(st)
        ax.append(s.accel_frd_m_s2[0] - r0.accel_frd_m_s2[0])
        gy.append(s.gyro_frd_rad_s[1] - r0.gyro_frd_rad_s[1])
        mz.append(s.mag_frd_gauss[2] - r0.mag_frd_gauss[2])
        alt.append(s.pressure_alt_m - r0.pressure_alt_m)
        gps_n.append(HOME.to_local(g.lat_deg, g.lon_deg, g.alt_amsl_m)[0] - n0)
        gps_vd.append(g.vel_ned_m_s[2] - g0.vel_ned_m_s[2])
    for sample, sd in [(ax, 0.2), (gy, 0.01), (mz, 0.005), (alt, 0.5), (gps_n, 1.0), (gps_vd, 0.1)]:
        assert statistics.pstdev(sample) == pytest.approx(sd, rel=0.06)
        assert abs(statistics.fmean(sample)) < 4 * sd / math.sqrt(n)
    assert sen.gps(st).eph_m == 1.0


def test_zero_noise_gives_the_exact_model_every_time():
    sen = Sensors(HOME, G, SensorNoise.off(), seed=123)
    st = state(pos_enu=(1.0, 2.0, 3.0), accel_enu=(0.1, 0.2, 0.3), rpy_ned_frd=(0.1, 0.2, 0.3),
               rates_flu=(0.4, 0.5, 0.6))
    first = (sen.inertial(st), sen.gps(st))
    for _ in range(10):
        assert (sen.inertial(st), sen.gps(st)) == first
    truth = sen.truth(st)
    assert first[0].accel_frd_m_s2 == truth.accel_frd_m_s2
    assert first[0].pressure_alt_m == truth.alt_amsl_m
    assert first[1].eph_m == 0.01    # the reported accuracy never reads as perfect


def test_one_sensors_noise_does_not_change_anothers():
    a = Sensors(HOME, G, SensorNoise(gps_pos_m=0.1), seed=5)
    b = Sensors(HOME, G, SensorNoise(gps_pos_m=5.0), seed=5)
    st = state()
    for _ in range(20):
        a.gps(st), b.gps(st)
        assert a.inertial(st) == b.inertial(st)


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf])
def test_bad_noise_values_are_refused(bad):
    with pytest.raises(ValueError, match="gyro_rad_s"):
        SensorNoise(gyro_rad_s=bad)
    with pytest.raises(ValueError, match="warm-up"):
        Sensors(HOME, G, gps_warmup_s=bad)


def test_sensor_models_are_pure():
    path = Path(__file__).resolve().parents[1] / "sitl" / "sensors.py"
    tree = ast.parse(path.read_text())
    names = {a.name.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module.split(".")[0] for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not names & {"pymavlink", "socket", "select", "time", "flightstack", "numpy"}
