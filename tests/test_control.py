"""Unit and oracle tests of the control blocks: LESO, TD, mixer, adaptive gains, attitude
reference, SMC channel, and live gain changes."""
import math
import random

import numpy as np
import pytest

from quadcommon.airframe import load_airframe
from quadcommon.frames import euler_to_quat, quat_rotate
from flightstack.control.adaptive import AdaptivePd
from flightstack.control.attitude_ref import AttitudeReference
from flightstack.control.cascade import Cascade, Measurement, Reference
from flightstack.control.gains import AdaptiveGains, load_preset
from flightstack.control.leso import Leso, leso_gains
from flightstack.control.mixer import Mixer
from flightstack.control.td import TrackingDifferentiator, fhan

IRIS = load_airframe("iris")


@pytest.mark.parametrize("w0,dt", [(20.0, 0.002), (48.0, 0.002), (15.0, 0.004), (50.0, 0.001)])
def test_leso_poles_sit_at_exp_minus_w0_T(w0, dt):
    l1, l2, l3 = leso_gains(w0, dt)
    a = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    lc = np.outer([l1, l2, l3], [1.0, 0.0, 0.0])
    err = (np.eye(3) - lc) @ a               # current-estimator error dynamics
    beta = math.exp(-w0 * dt)
    # a triple pole: the characteristic polynomial is (z - beta)^3
    assert np.allclose(np.poly(err), np.poly([beta, beta, beta]), atol=1e-12)


def test_leso_converges_to_constant_disturbance():
    dt, f = 0.002, -1.7
    obs = Leso(20.0, 1.0, dt)
    x, v, u = 0.3, 0.0, 0.5
    for k in range(2000):                    # 4 s, exact ZOH double integrator
        obs.update(x, u)
        u = 0.5 * math.sin(0.01 * k)
        x += dt * v + 0.5 * dt * dt * (f + u)
        v += dt * (f + u)
    obs.update(x, u)
    assert abs(obs.z3 - f) < 1e-3
    assert abs(obs.z2 - v) < 1e-3
    assert abs(obs.z1 - x) < 1e-6


def test_leso_angle_wrap():
    obs = Leso(15.0, 1.0, 0.002, wrap=True)
    obs.reset(math.pi - 0.01)
    for _ in range(50):
        obs.update(-math.pi + 0.01, 0.0)      # 0.02 rad across the seam, not 2 pi
    assert abs(obs.z3) < 50.0
    assert abs(abs(obs.z1) - math.pi) < 0.02


def test_fhan_bounded_and_td_reaches_a_step_with_bounded_acceleration():
    assert abs(fhan(5.0, 0.0, 2.0, 0.2)) <= 2.0 + 1e-12
    td = TrackingDifferentiator(2.0, 0.2, 0.002)
    td.reset(0.0, 0.0)
    peak = 0.0
    for _ in range(3000):
        v1, v2, a = td.update(1.2)
        peak = max(peak, abs(a))
    assert peak <= 2.0 + 1e-9
    assert abs(td.v1 - 1.2) < 1e-4 and abs(td.v2) < 1e-3


def test_td_tracks_a_ramp_without_lag():
    td = TrackingDifferentiator(3.0, 0.2, 0.002)
    td.reset(0.0, 0.8)
    for k in range(2000):
        t = k * 0.002
        v1, v2, a = td.update(0.8 * t, 0.8, 0.0)
    assert abs(v1 - 0.8 * t) < 1e-6 and abs(v2 - 0.8) < 1e-6


def test_td_disabled_passes_the_reference_through():
    td = TrackingDifferentiator(0.0, 0.0, 0.002)
    assert td.update(3.0, 1.0, 0.5) == (3.0, 1.0, 0.5)


def test_mixer_inverts_allocation_when_feasible():
    mx = Mixer(IRIS)
    w = (15.0, 0.05, -0.04, 0.01)
    t = mx.mix(*w)
    assert not mx.saturated
    assert np.allclose(mx.wrench(t), w, atol=1e-12)


def test_mixer_keeps_roll_and_pitch_under_saturation():
    mx = Mixer(IRIS)
    rng = random.Random(2)
    for _ in range(500):
        f = rng.uniform(0.0, 30.0)
        tx, ty, tz = rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-0.5, 0.5)
        t = mx.mix(f, tx, ty, tz)
        assert all(0.0 <= v <= IRIS.thrust_max_n for v in t)
        _, rx, ry, rz = mx.wrench(t)
        # roll/pitch direction preserved; magnitude scaled down only if it did not fit
        if abs(tx) + abs(ty) > 1e-6:
            scale = (rx * tx + ry * ty) / (tx * tx + ty * ty)
            assert 0.0 < scale <= 1.0 + 1e-9
            assert abs(rx - scale * tx) < 1e-6 and abs(ry - scale * ty) < 1e-6
        # yaw never has the wrong sign and never exceeds its request
        assert rz * tz >= -1e-12 and abs(rz) <= abs(tz) + 1e-9


def test_mixer_gives_up_yaw_before_roll():
    mx = Mixer(IRIS)
    t = mx.mix(4 * IRIS.hover_thrust_n, 0.6, 0.0, 0.2)
    _, rx, ry, rz = mx.wrench(t)
    assert mx.saturated
    assert abs(rx - 0.6) < 1e-9 and abs(rz) < 0.2


def test_adaptive_gains_stay_inside_bounds():
    cfg = AdaptiveGains()
    ad = AdaptivePd(2.25, 3.0, cfg)
    rng = random.Random(9)
    for _ in range(20000):
        kp, kd = ad.update(rng.uniform(-5, 5), rng.uniform(-3, 3), rng.uniform(-3, 3), 0.002, False)
        assert 0.6 * 2.25 - 1e-12 <= kp <= 1.3 * 2.25 + 1e-12
        assert 1.0 * 3.0 - 1e-12 <= kd <= 1.5 * 3.0 + 1e-12
    frozen = (ad.kp, ad.kd)
    assert ad.update(4.0, 3.0, 3.0, 0.002, True) == frozen


def test_adaptive_gains_leak_back_to_nominal():
    ad = AdaptivePd(2.25, 3.0, AdaptiveGains())
    ad.update(5.0, 1.0, 1.0, 0.5, False)
    assert ad.kp > 2.25
    for _ in range(20000):
        ad.update(0.0, 0.0, 0.0, 0.002, False)
    assert abs(ad.kp - 2.25) < 1e-3


def test_attitude_reference_realises_the_commanded_acceleration():
    rng = random.Random(4)
    ar = AttitudeReference(IRIS.mass_kg, IRIS.gravity_m_s2, 4 * IRIS.thrust_max_n, 30.0)
    g = IRIS.gravity_m_s2
    for _ in range(200):
        a = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-2, 2))
        yaw = rng.uniform(-3, 3)
        roll, pitch, f = ar.update(*a, 1.0, math.cos(yaw), math.sin(yaw))
        assert not ar.limited
        # at that attitude (level measurement, so F = m Gz), thrust direction times F/m - g = a
        thrust_dir = quat_rotate(euler_to_quat(roll, pitch, yaw), (0.0, 0.0, 1.0))
        gz = a[2] + g
        # the horizontal part is exact; the vertical part of F is m*Gz/cos(tilt) in flight
        f_flight = IRIS.mass_kg * gz / thrust_dir[2]
        got = [f_flight / IRIS.mass_kg * c for c in thrust_dir]
        got[2] -= g
        assert np.allclose(got, a, atol=1e-9)


def test_attitude_reference_limits_tilt():
    ar = AttitudeReference(IRIS.mass_kg, IRIS.gravity_m_s2, 4 * IRIS.thrust_max_n, 30.0)
    roll, pitch, _ = ar.update(50.0, 0.0, 0.0, 1.0, 1.0, 0.0)
    assert ar.limited and abs(pitch - math.radians(30.0)) < 1e-9 and abs(roll) < 1e-12


def _hover_meas(z=2.0):
    return Measurement((0.0, 0.0, z), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@pytest.mark.parametrize("kind", ["smc-aladrc", "ladrc", "pid"])
def test_cascade_at_hover_commands_hover_thrust(kind):
    c = Cascade(IRIS, load_preset("iris"), kind, 500.0)
    c.reset(_hover_meas())
    for _ in range(50):
        cmd = c.update(_hover_meas(), Reference((0.0, 0.0, 2.0)))
    hover = IRIS.hover_thrust_n / IRIS.thrust_max_n
    assert all(abs(u - hover) < 1e-6 for u in cmd)


def test_live_gain_change_has_no_bump():
    c = Cascade(IRIS, load_preset("iris"), "smc-aladrc", 500.0)
    m = Measurement((0.1, -0.2, 2.0), (0.05, 0.0, 0.0), (0.01, 0.0, 0.3), (0.0, 0.0, 0.0))
    ref = Reference((0.0, 0.0, 2.0), yaw_rad=0.3)
    c.reset(m)
    for _ in range(100):
        before = c.update(m, ref)
    z = [ch.leso.z3 for ch in c.pos_channels + c.att_channels]
    c.set_gains(c.gains.with_channel("x", w0=25.0).with_channel("roll", kp=150.0, kd=24.0))
    assert [ch.leso.z3 for ch in c.pos_channels + c.att_channels] == z
    after = c.update(m, ref)
    assert max(abs(a - b) for a, b in zip(after, before)) < 0.05


def test_the_actuator_model_is_the_plant_motor_model():
    """The flight controller's ActuatorModel (one 2 ms control step) and the plant's MotorBank
    (two 1 ms physics steps) are deliberate twins: the mean thrust over each control interval and
    the state at its end agree to rounding, for random commands, so the LESOs are fed what the
    plant really realises."""
    from flightstack.control.mixer import ActuatorModel
    from sitl.motors import MotorBank
    af = IRIS
    fc = ActuatorModel(af, 0.002)
    plant = MotorBank(af, 0.001)
    rng = random.Random(5)
    t0 = af.hover_thrust_n
    fc.reset([t0] * 4)
    plant.reset(t0)
    for _ in range(2000):
        cmd = [rng.random() for _ in range(4)]
        mean_fc = fc.apply([u * af.thrust_max_n for u in cmd])
        means = []
        for _ in range(2):
            plant.step(cmd)
            means.append(list(plant.mean_n))
        mean_plant = [0.5 * (a + b) for a, b in zip(*means)]
        assert mean_fc == pytest.approx(mean_plant, abs=1e-9)
        assert fc.thrust_n == pytest.approx(plant.thrust_n, abs=1e-9)
