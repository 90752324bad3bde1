"""Plant oracles: hover equilibrium, free fall and terminal velocity in closed form, torque
response, ground contact, motor lag, and the unrolled RK4 against the plain one."""
import math
import random
from dataclasses import replace

import pytest

from quadcommon.airframe import lag_factors, load_airframe
from sitl import disturbances
from sitl.dynamics import BodyParams, rk4_step, rk4_step_reference
from sitl.motors import MotorBank
from sitl.plant import LiteralPlant, Plant, Status, initial_state

IRIS = load_airframe("iris")
PAPER = load_airframe("paper")


@pytest.mark.parametrize("af", [IRIS, PAPER], ids=lambda a: a.name)
def test_hover_equilibrium_holds(af):
    p = Plant(af, state=initial_state((0.0, 0.0, 5.0), yaw_rad=0.7), ground=False)
    u = af.hover_thrust_n / af.thrust_max_n
    p.motors.reset(af.hover_thrust_n)
    for _ in range(5000):
        p.step([u] * 4)
    s = p.s
    assert max(abs(s[0]), abs(s[1]), abs(s[2] - 5.0)) < 1e-9
    assert max(abs(v) for v in s[3:6] + s[10:13]) < 1e-9


@pytest.mark.parametrize("af", [IRIS, PAPER], ids=lambda a: a.name)
def test_free_fall_with_linear_drag_matches_closed_form(af):
    p = Plant(af, state=initial_state((0.0, 0.0, 0.0)), ground=False)
    g = af.gravity_m_s2
    k = af.drag_trans_n_s_m / af.mass_kg
    for _ in range(3000):
        p.step([0.0] * 4)
    t = p.t_s
    vz = -(g / k) * (1.0 - math.exp(-k * t))
    z = -(g / k) * t + (g / (k * k)) * (1.0 - math.exp(-k * t))
    assert abs(p.s[5] - vz) < 1e-9
    assert abs(p.s[2] - z) < 1e-8


def test_terminal_velocity():
    af = IRIS
    # 130 s = 8.7 time constants (1/k = 15 s) of falling, from near the top of the +-10 km box
    p = Plant(af, state=initial_state((0.0, 0.0, 9900.0)), ground=False, physics_hz=200.0)
    for _ in range(200 * 130):
        p.step([0.0] * 4)
    assert p.status is Status.OK
    v_t = -af.gravity_m_s2 * af.mass_kg / af.drag_trans_n_s_m
    k = af.drag_trans_n_s_m / af.mass_kg
    assert abs(p.s[5] / v_t - 1.0) < 1.01 * math.exp(-k * 130.0)


def test_roll_torque_gives_closed_form_rate():
    af = replace(IRIS, motor_tau_up_s=0.0, motor_tau_down_s=0.0)
    p = Plant(af, state=initial_state((0.0, 0.0, 10.0)), ground=False)
    hover = af.hover_thrust_n / af.thrust_max_n
    du = 0.02
    cmd = [hover - du, hover + du, hover + du, hover - du]   # left motors up: +roll
    for _ in range(100):
        p.step(cmd)
    tau = sum(r.y_m * (c * af.thrust_max_n) for r, c in zip(af.rotors, cmd))
    jx = af.inertia_kg_m2[0]
    c = af.drag_rot_n_m_s_rad / jx
    w = tau / jx / c * (1.0 - math.exp(-c * p.t_s))
    assert tau > 0
    assert abs(p.s[10] - w) < 1e-6 * max(1.0, abs(w))


def test_ground_contact_holds_the_vehicle_up():
    p = Plant(IRIS, state=initial_state((0.0, 0.0, 1.0)))
    for _ in range(3000):
        p.step([0.0] * 4)
        assert p.s[2] >= 0.0
    assert p.on_ground and p.s[2] == 0.0 and p.s[5] == 0.0
    u = 1.0
    for _ in range(200):
        p.step([u] * 4)
    assert p.s[2] > 0.05 and not p.on_ground


def test_nan_command_never_reaches_the_state_as_a_number():
    p = Plant(IRIS, state=initial_state((0.0, 0.0, 1.0)))
    p.step([float("nan")] * 4)
    assert p.status is Status.NAN_VALUE


def test_motor_lag_matches_exponential():
    af = IRIS
    h = 0.001
    m = MotorBank(af, h)
    for _ in range(10):
        m.step([1.0] * 4)
    want = af.thrust_max_n * (1.0 - math.exp(-10 * h / af.motor_tau_up_s))
    assert abs(m.thrust_n[0] - want) < 1e-12
    for _ in range(1000):             # 1 s: the lag has settled to the clipped command
        m.step([2.0, -1.0, 0.5, 0.5])
    assert m.thrust_n[0] == pytest.approx(af.thrust_max_n, abs=1e-9)
    assert m.thrust_n[1] == pytest.approx(0.0, abs=1e-9)
    assert m.thrust_n[2] == pytest.approx(0.5 * af.thrust_max_n, abs=1e-9)


def test_lag_factors_compose_over_steps():
    tau = 0.02
    end1, _ = lag_factors(tau, 0.001)
    end2, mean2 = lag_factors(tau, 0.002)
    assert abs((1 - (1 - end1) ** 2) - end2) < 1e-15
    # mean over 2 ms = average of the two 1 ms means
    _, mean1 = lag_factors(tau, 0.001)
    first = mean1
    second = end1 + (1 - end1) * mean1
    assert abs(0.5 * (first + second) - mean2) < 1e-12


def test_unrolled_rk4_matches_reference():
    p = BodyParams.from_airframe(IRIS)
    rng = random.Random(5)
    worst = 0.0
    for _ in range(300):
        s = [rng.uniform(-2, 2) for _ in range(13)]
        n = sum(v * v for v in s[6:10]) ** -0.5
        s[6:10] = [v * n for v in s[6:10]]
        args = (rng.uniform(0, 24), rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-0.2, 0.2),
                tuple(rng.uniform(-2, 2) for _ in range(6)), tuple(rng.uniform(-5, 5) for _ in range(3)), p)
        a = rk4_step(s, 0.001, *args)
        b = rk4_step_reference(s, 0.001, *args)
        worst = max(worst, max(abs(x - y) for x, y in zip(a, b)))
    assert worst < 1e-12


def test_literal_plant_is_decoupled_double_integrators():
    af = PAPER
    p = LiteralPlant(af)
    g = af.gravity_m_s2
    for _ in range(1000):
        p.step((1.0, 0.0, g, 0.0, 0.0, 0.0))
    k = af.drag_trans_n_s_m / af.mass_kg
    t = p.t_s
    assert abs(p.s[6] - (1.0 / k) * (1.0 - math.exp(-k * t))) < 1e-9
    assert abs(p.s[2]) < 1e-12 and abs(p.s[8]) < 1e-12


def test_disturbances_are_deterministic_and_named():
    a = disturbances.from_name("gusts", seed=4)
    b = disturbances.from_name("gusts", seed=4)
    c = disturbances.from_name("gusts", seed=5)
    times = [0.0, 0.013, 1.5, 7.25, 30.0]
    assert [a.wind(t) for t in times] == [b.wind(t) for t in times]
    assert a.wind(7.25) != c.wind(7.25)
    step = disturbances.from_name("step")
    assert step.accel(11.999)[0] == 0.0 and step.accel(12.0)[0] == 2.0
    eq = disturbances.from_name("eq38")
    assert abs(eq.accel(0.0)[4] - 0.1 * 13.0 * math.cos(-0.4)) < 1e-12
    assert disturbances.from_name("eq38-noyaw").accel(3.0)[5] == 0.0
