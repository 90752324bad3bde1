"""DO_CHANGE_SPEED, DO_ORBIT and offboard attitude setpoints: the pure parts (legs re-planned at a
new speed, the orbit's reference, the bounds, the SET_ATTITUDE_TARGET decoding) and in-process
flights of each (the flight controller's core flying the plant in simulated time, no sockets).
Bands are about 3x what was measured (noted beside each), against the plant's true state."""
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from closedloop.vehicle import InProcessMission, InProcessVehicle
from flightstack.events import Result
from flightstack.inputs import VehicleState
from flightstack.mavlink.offboard_msgs import attitude_setpoint_from_message
from flightstack.modes import Mode, mode_from_px4
from flightstack.navigator import SpeedKind
from flightstack.offboard import AttitudeSetpoint
from flightstack.orbit import OrbitBehaviour, OrbitRequest, OrbitYaw, plan_orbit, speed_cap
from flightstack.params import build_registry
from flightstack.control.gains import load_preset
from flightstack.trajectory import Leg, Profile
from quadcommon import mission as mi
from quadcommon.frames import (enu_to_ned, euler_rates, euler_to_quat, quat_enu_flu_to_ned_frd, quat_mul,
                               quat_to_euler, wrap_pi)
from tests.test_vehicle import armed_and_airborne

DT = 0.002


def params():
    return build_registry(load_preset("iris"), "smc-aladrc")


def still(pos=(0.0, 0.0, 5.0), yaw=0.0) -> VehicleState:
    return VehicleState(0, pos, (0.0, 0.0, 0.0), euler_to_quat(0.0, 0.0, yaw), (0.0, 0.0, yaw), (0.0, 0.0, 0.0))


# -- legs that start moving, and re-planned legs -------------------------------------------------
def trapezoid(length, v_max, a, tau):
    """The textbook trapezoid from rest (an independent oracle for Profile with v0 = 0)."""
    v = min(v_max, math.sqrt(a * length))
    ta = v / a
    T = 2 * ta + (length - v * ta) / v
    if tau <= 0:
        return 0.0, 0.0
    if tau >= T:
        return length, 0.0
    if tau < ta:
        return 0.5 * a * tau ** 2, a * tau
    if tau < T - ta:
        return 0.5 * a * ta ** 2 + v * (tau - ta), v
    r = T - tau
    return length - 0.5 * a * r ** 2, a * r


@pytest.mark.parametrize("length,v,a", [(30.0, 5.0, 2.0), (3.0, 5.0, 2.0), (0.4, 1.0, 0.5)])
def test_a_profile_from_rest_is_the_trapezoid(length, v, a):
    p = Profile(length, v, a)
    for tau in np.linspace(-0.5, p.duration + 0.5, 400):
        s, sd, _ = p.along(tau)
        s0, sd0 = trapezoid(length, v, a, tau)
        assert s == pytest.approx(s0, abs=1e-12) and sd == pytest.approx(sd0, abs=1e-12)


@pytest.mark.parametrize("t_change,v_new", [(1.0, 2.0), (4.0, 2.0), (4.0, 8.0), (6.5, 1.0), (8.0, 3.0)])
def test_a_replanned_leg_is_continuous_and_keeps_its_acceleration_bound(t_change, v_new):
    """DO_CHANGE_SPEED mid-leg: the new leg starts where the old one is and as fast (no drop of
    the reference velocity to zero), speeds up or slows down within a_max, cruises at the new
    speed and ends at the same point, at rest."""
    a = 2.0
    old = Leg((0.0, 0.0, 3.0), (30.0, 40.0, 3.0), 0.0, 5.0, a)
    new = old.replanned(t_change, v_new)
    before, after = old.sample(t_change), new.sample(t_change)
    assert np.allclose(before.pos, after.pos, atol=1e-12) and np.allclose(before.vel, after.vel, atol=1e-12)
    ts = np.arange(t_change, t_change + new.duration + 0.5, 0.001)
    vel = np.array([new.sample(t).vel for t in ts])
    pos = np.array([new.sample(t).pos for t in ts])
    acc = np.array([new.sample(t).acc for t in ts])
    assert np.abs(np.linalg.norm(acc, axis=1)).max() <= a + 1e-9
    assert np.abs(np.diff(np.linalg.norm(vel, axis=1))).max() <= a * 0.001 + 1e-9
    assert np.allclose(np.diff(pos, axis=0), 0.5 * (vel[1:] + vel[:-1]) * 0.001, atol=1e-6)   # v = dp/dt
    speed = np.linalg.norm(vel, axis=1)
    assert speed.max() <= max(v_new, np.linalg.norm(before.vel)) + 1e-9
    if v_new < np.linalg.norm(before.vel) and new.duration > 3.0:
        assert new.v == pytest.approx(v_new)
    assert np.allclose(new.end, old.end) and np.allclose(new.sample(ts[-1]).pos, old.end, atol=1e-9)
    assert speed[-1] == 0.0


def test_a_profile_too_fast_to_brake_at_a_max_brakes_harder_and_still_stops_at_its_end():
    p = Profile(1.0, 5.0, 2.0, v0_m_s=4.0)            # needs 4 m at 2 m/s^2
    s, sd, sdd = p.along(0.0)
    assert sd == 4.0 and p.along(p.duration) == (1.0, 0.0, 0.0)
    assert p.along(0.01)[2] == pytest.approx(-8.0)


# -- orbit: the reference and the bounds ---------------------------------------------------------
def orbit(req, state=None, current=None):
    o, note = plan_orbit(req, current, state or still(), (0.0, 0.0, 0.0), params())
    return o, note


@pytest.mark.parametrize("radius,yaw", [(5.0, 0), (-5.0, 1), (5.0, 3)])
def test_the_orbit_reference_is_the_circle_with_its_centripetal_acceleration(radius, yaw):
    p = params()
    o, note = orbit(OrbitRequest(radius, 2.0, yaw, None, (3.0, 2.0), 6.0), still(yaw=0.3))
    assert o is not None and not note
    b = OrbitBehaviour(1.0, still(yaw=0.3), p, o)
    # the entry ends on the circle, at rest, and the circle starts there, at rest
    a_, z_ = b.reference(b.t_circle - 1e-9), b.reference(b.t_circle)
    assert math.dist(a_.pos_enu_m, z_.pos_enu_m) < 1e-6 and math.hypot(*a_.vel_enu_m_s) < 1e-5
    cw = radius > 0
    for t in np.linspace(b.t_circle + 2.0, b.t_circle + 30.0, 50):        # after the 2 s ramp
        r = b.reference(t)
        d = np.subtract(r.pos_enu_m, o.centre)
        assert math.hypot(d[0], d[1]) == pytest.approx(5.0, abs=1e-9) and d[2] == 0.0
        assert math.hypot(*r.vel_enu_m_s) == pytest.approx(2.0, abs=1e-9)
        assert np.dot(d[:2], r.vel_enu_m_s[:2]) == pytest.approx(0.0, abs=1e-9)
        assert (d[0] * r.vel_enu_m_s[1] - d[1] * r.vel_enu_m_s[0] < 0) == cw     # clockwise seen from above
        acc = np.array(r.acc_enu_m_s2[:2])
        assert np.allclose(acc, -d[:2] / 5.0 * 2.0 ** 2 / 5.0, atol=1e-9)      # v^2/r towards the centre
        theta = math.atan2(d[1], d[0])
        want = {0: theta + math.pi, 1: 0.3, 3: theta + (-1 if cw else 1) * math.pi / 2}[yaw]
        assert wrap_pi(r.yaw_rad - want) == pytest.approx(0.0, abs=1e-9)
        assert r.yaw_rate_rad_s == pytest.approx(0.0 if yaw == 1 else (-0.4 if cw else 0.4), abs=1e-9)


def test_an_orbit_of_an_angle_ends_at_rest_and_is_done():
    p = params()
    o, _ = orbit(OrbitRequest(5.0, 2.0, 0, math.pi, (0.0, 0.0), 5.0))
    b = OrbitBehaviour(0.0, still(), p, o)
    end = b.t_circle + b.arc.duration
    assert b.update(end - 0.01, still()).name == "RUNNING" and b.update(end, still()).name == "DONE"
    r0, r1 = b.reference(b.t_circle), b.reference(end)
    assert math.hypot(*r1.vel_enu_m_s) == 0.0
    assert math.dist(r0.pos_enu_m, r1.pos_enu_m) == pytest.approx(10.0, abs=1e-9)   # half a turn


def test_orbit_bounds_and_defaults():
    ok = OrbitRequest(5.0, 2.0, 0, None, (0.0, 0.0), 5.0)
    bad = {"radius": OrbitRequest(0.5, 2.0, 0, None, None, None),
           "radius max": OrbitRequest(2000.0, 2.0, 0, None, None, None),
           "speed": OrbitRequest(5.0, 11.0, 0, None, None, None),
           "speed sign": OrbitRequest(5.0, -1.0, 0, None, None, None),
           "yaw 2": OrbitRequest(5.0, 2.0, 2, None, None, None), "yaw 4": OrbitRequest(5.0, 2.0, 4, None, None, None),
           "yaw 9": OrbitRequest(5.0, 2.0, 9, None, None, None),
           "far": OrbitRequest(5.0, 2.0, 0, None, (20000.0, 0.0), None),
           "low": OrbitRequest(5.0, 2.0, 0, None, None, 0.5), "high": OrbitRequest(5.0, 2.0, 0, None, None, 600.0),
           "angle": OrbitRequest(5.0, 2.0, 0, -1.0, None, None)}
    for name, req in bad.items():
        o, why = orbit(req)
        assert o is None and why, name
    assert "RC" in orbit(bad["yaw 4"])[1] and "uncontrolled" in orbit(bad["yaw 2"])[1]
    o, note = orbit(ok)
    assert o.speed_m_s == 2.0 and o.clockwise and o.angle_rad == math.inf and not note
    # too fast for the radius: capped so that v^2 / r stays within MPC_ACC_HOR (with the ramp's share)
    o, note = orbit(OrbitRequest(2.0, 5.0, None, None, None, None))
    assert o.speed_m_s == pytest.approx(speed_cap(2.0, 2.0)) and "limited" in note
    assert o.speed_m_s ** 2 / 2.0 < 2.0
    # all defaults: about the vehicle, 10 m clockwise at 1 m/s, facing the centre, forever
    o, _ = orbit(OrbitRequest(None, None, None, None, None, None), still((4.0, 5.0, 7.0)))
    assert (o.centre, o.radius_m, o.clockwise, o.speed_m_s, o.yaw) == ((4.0, 5.0, 7.0), 10.0, True, 1.0,
                                                                       OrbitYaw.FRONT_TO_CENTER)
    # while orbiting, what is not given is kept; UNCHANGED (5) keeps the yaw behaviour
    cur, _ = orbit(OrbitRequest(-7.0, 1.5, 3, 6.0, (1.0, 2.0), 9.0))
    o, _ = orbit(OrbitRequest(None, 2.5, 5, None, None, None), still((50.0, 50.0, 20.0)), cur)
    assert (o.centre, o.radius_m, o.clockwise, o.speed_m_s, o.yaw, o.angle_rad) == \
        ((1.0, 2.0, 9.0), 7.0, False, 2.5, OrbitYaw.FRONT_TANGENT, 6.0)


def test_orbit_is_px4s_posctl_orbit_mode():
    assert Mode.ORBIT.custom_mode == (3 << 16) | (1 << 24) and Mode.ORBIT.label == "Orbit"
    assert mode_from_px4(3, 1) is Mode.ORBIT and mode_from_px4(3, 0) is None


# -- SET_ATTITUDE_TARGET at the edge -------------------------------------------------------------
def attitude_msg(roll_deg=0.0, pitch_deg=0.0, yaw_deg=0.0, thrust=0.5, mask=0b111, rates=(0.0, 0.0, 0.0), q=None):
    """As MAVSDK's set_attitude sends it: NED/FRD Euler angles to a quaternion, rates masked."""
    q = q or euler_to_quat(math.radians(roll_deg), math.radians(pitch_deg), math.radians(yaw_deg))
    return M.MAVLink_set_attitude_target_message(0, 1, 1, mask, list(q), *rates, thrust)


def test_attitude_targets_are_converted_to_enu_flu():
    st = still((1.0, 2.0, 3.0), yaw=0.2)
    sp, why = attitude_setpoint_from_message(attitude_msg(10.0, 5.0, 90.0, 0.7), st)
    assert why is None
    roll, pitch, yaw = sp.att_rad
    # NED/FRD roll 10, pitch 5 (nose up), heading east -> ENU/FLU roll 10, pitch -5, yaw 0 (east)
    assert (math.degrees(roll), math.degrees(pitch), math.degrees(yaw)) == pytest.approx((10.0, -5.0, 0.0), abs=1e-9)
    assert sp.thrust == 0.7 and sp.rates_flu_rad_s == (None, None, None)
    assert sp.pos_enu_m == st.pos_enu_m and sp.att_now_rad == st.att_rad
    # the same attitude through the quaternion conversion of the frame module
    q_enu = euler_to_quat(*sp.att_rad)
    assert np.allclose(quat_to_euler(quat_enu_flu_to_ned_frd(q_enu)),
                       [math.radians(10.0), math.radians(5.0), math.radians(90.0)], atol=1e-9)
    # set_attitude_rate: attitude ignored, body rates FRD -> FLU (pitch and yaw negated)
    sp, why = attitude_setpoint_from_message(attitude_msg(thrust=0.6, mask=0b10000000, rates=(0.1, 0.2, 0.3)), st)
    assert why is None and sp.att_rad is None and sp.rates_flu_rad_s == pytest.approx((0.1, -0.2, -0.3))
    refusals = {"thrust 1.5 is not in [0, 1]": attitude_msg(thrust=1.5),
                "thrust -0.1": attitude_msg(thrust=-0.1),
                "not a unit quaternion": attitude_msg(q=(0.0, 0.0, 0.0, 0.0)),
                "attitude or a body rate": attitude_msg(mask=0b10000111),
                "a thrust is required": attitude_msg(mask=0b01000111),
                "body rate": attitude_msg(mask=0b10000000, rates=(50.0, 0.0, 0.0))}
    for text, m in refusals.items():
        sp, why = attitude_setpoint_from_message(m, st)
        assert sp is None and text.split(" is")[0] in why, (text, why)
    assert attitude_setpoint_from_message(attitude_msg(), None)[1] == "no state estimate yet"


def test_euler_rates_match_the_derivative_of_the_integrated_attitude():
    att = (0.3, -0.2, 1.0)
    w = (0.4, -0.7, 0.25)                      # body rates
    q = euler_to_quat(*att)
    h = 1e-6
    dq = (1.0, 0.5 * w[0] * h, 0.5 * w[1] * h, 0.5 * w[2] * h)
    a2 = quat_to_euler(quat_mul(q, dq))
    numeric = [wrap_pi(a2[i] - att[i]) / h for i in range(3)]
    assert np.allclose(euler_rates(att, w), numeric, atol=1e-5)


# -- in-process flights ------------------------------------------------------------------------
def airborne(alt=4.0):
    return armed_and_airborne(alt)


def wp(e, n, u, accept=0.3):
    n_, e_, d = enu_to_ned((e, n, u))
    return mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, 0.0, accept, 0.0, math.nan, n_, e_, d)


def test_change_speed_mid_leg_keeps_the_reference_continuous_and_the_vehicle_reaches_it():
    v = InProcessVehicle()
    v.run_for(0.5)
    c = v.core.commander
    items = [mi.MissionItem(mi.NAV_TAKEOFF, mi.FRAME_LOCAL_NED, z=-3.0), wp(60, 0, 3), wp(60, 10, 3)]
    m = InProcessMission(v, items, 0)
    assert m.start().ok
    assert v.run_for(30, until=lambda v: m.behaviour_obj.current == 1 and v.core.reference is not None
                     and v.core.reference.vel_enu_m_s[0] >= 5.0 - 1e-9)
    v.run_for(1.0)
    refs = []
    for _ in range(50):
        v.step()
        refs.append(v.core.reference)
    assert c.change_speed(v.t, SpeedKind.GROUNDSPEED, 2.0).ok
    speed = []
    for _ in range(int(8.0 / DT)):
        v.step()
        refs.append(v.core.reference)
        speed.append(math.hypot(v.plant.s[3], v.plant.s[4]))
    vel = np.array([r.vel_enu_m_s for r in refs])
    assert np.abs(np.diff(vel[:, 0])).max() <= 2.0 * DT + 1e-9      # MPC_ACC_HOR: no jump
    assert vel[:, 0].min() == pytest.approx(2.0)                    # never below the new speed
    speed = np.array(speed[int(3.0 / DT):])                         # 3 to 8 s after the change
    assert np.abs(speed - 2.0).max() < 0.015, (speed.min(), speed.max())     # measured: 4.6 mm/s
    # the next leg flies at the new speed too, until an item changes it
    assert v.run_for(30, until=lambda v: m.behaviour_obj.current == 2)
    assert m.behaviour_obj.traj.v == pytest.approx(2.0)


def test_change_speed_is_refused_where_it_has_no_meaning_and_out_of_range():
    v, c = airborne()
    assert c.change_speed(v.t, SpeedKind.GROUNDSPEED, 25.0).result == Result.DENIED        # MPC_XY_CRUISE max 20
    assert c.change_speed(v.t, SpeedKind.CLIMB, 0.0).result == Result.DENIED
    assert c.set_mode(v.t, v.core.state, Mode.LAND).ok
    r = c.change_speed(v.t, SpeedKind.DESCENT, 1.0)
    assert r.result == Result.DENIED and "landing" in r.reason
    v2 = InProcessVehicle()
    v2.run_for(0.2)
    assert v2.core.commander.change_speed(0.2, SpeedKind.GROUNDSPEED, 2.0).result == Result.TEMPORARILY_REJECTED


def test_a_speed_set_in_hold_applies_to_the_next_reposition_until_the_mode_changes():
    v, c = airborne()
    assert c.change_speed(v.t, SpeedKind.GROUNDSPEED, 1.5).ok
    assert c.reposition(v.t, v.core.state, (20.0, 0.0, 4.0), None).ok
    assert c.behaviour.traj.v == pytest.approx(1.5)
    v.run_for(3.0)
    assert c.change_speed(v.t, SpeedKind.GROUNDSPEED, None).ok         # -2: back to MPC_XY_CRUISE
    assert c.behaviour.traj.v == pytest.approx(5.0)
    assert c.reposition(v.t, v.core.state, (-30.0, 0.0, 4.0), None).ok
    assert c.behaviour.traj.v == pytest.approx(5.0)
    assert c.change_speed(v.t, SpeedKind.GROUNDSPEED, 1.5).ok
    assert c.set_mode(v.t, v.core.state, Mode.HOLD).ok                  # a mode change resets it
    assert c.reposition(v.t, v.core.state, (20.0, 0.0, 4.0), None).ok
    assert c.behaviour.traj.v == pytest.approx(5.0)


def test_change_speed_in_return_re_plans_its_climb_and_its_leg_home():
    v, c = airborne(3.0)
    v.params.set("RTL_RETURN_ALT", 10.0)
    assert c.reposition(v.t, v.core.state, (25.0, 0.0, 3.0), None).ok
    v.run_for(12.0)
    assert c.set_mode(v.t, v.core.state, Mode.RTL).ok
    v.run_for(1.5)                                              # climbing at MPC_Z_VEL_MAX_UP (3 m/s)
    before = c.reference(v.t)
    assert before.vel_enu_m_s[2] == pytest.approx(3.0)
    assert c.change_speed(v.t, SpeedKind.CLIMB, 1.0).ok
    after = c.reference(v.t)
    assert math.dist(before.pos_enu_m, after.pos_enu_m) < 1e-9
    assert math.dist(before.vel_enu_m_s, after.vel_enu_m_s) < 1e-9
    v.run_for(2.0)
    assert c.reference(v.t).vel_enu_m_s[2] == pytest.approx(1.0)
    assert v.run_for(20.0, until=lambda v: c.reference(v.t).vel_enu_m_s[0] < -4.99)   # on the leg home
    assert c.change_speed(v.t, SpeedKind.GROUNDSPEED, 2.0).ok
    v.run_for(3.0)
    assert c.reference(v.t).vel_enu_m_s[0] == pytest.approx(-2.0)
    assert math.hypot(v.plant.s[3], v.plant.s[4]) == pytest.approx(2.0, abs=0.03)   # measured: 12 mm/s off, settling
    assert v.run_for(60.0, until=lambda v: not c.armed)         # and it lands at home
    assert math.hypot(v.pos[0], v.pos[1]) < 0.3


ORBIT_CASES = {  # yaw behaviour, radius (sign: direction): bands (radius RMS m, yaw error deg, RMS or max)
    (0, 5.0): (0.0025, 0.11),        # measured: 0.89 mm, yaw RMS 0.037 deg
    (1, -5.0): (0.0008, 0.1),        # 0.27 mm, yaw max 0.035 deg
    (3, 5.0): (0.0028, 0.12),        # 0.92 mm, yaw RMS 0.041 deg
}


@pytest.mark.parametrize("yaw,radius", list(ORBIT_CASES))
def test_an_orbit_of_5_m_at_2_m_s_is_flown_within_a_band(yaw, radius):
    rad_band, yaw_band = ORBIT_CASES[(yaw, radius)]
    v, c = airborne(4.0)
    v.run_for(1.0)
    yaw0 = v.core.state.att_rad[2]
    r = c.orbit(v.t, v.core.state, OrbitRequest(radius, 2.0, yaw, None, (3.0, 2.0), 5.0))
    assert r.ok and c.mode == Mode.ORBIT
    b = c.behaviour
    v.run_for(b.t_circle + 3.0 - v.t)              # the entry, then 3 s of the circle
    rad, yaw_err, speed, spin = [], [], [], []
    end = v.t + 5 * math.pi / 2.0                  # one turn
    cw = radius > 0
    while v.t < end:
        v.step()
        p, s = v.pos, v.plant.s
        dx, dy = p[0] - 3.0, p[1] - 2.0
        rad.append(math.hypot(dx, dy) - 5.0)
        theta = math.atan2(dy, dx)
        want = {0: theta + math.pi, 1: yaw0, 3: theta + (-1 if cw else 1) * math.pi / 2}[yaw]
        yaw_err.append(math.degrees(wrap_pi(v.core.state.att_rad[2] - want)))
        speed.append(math.hypot(s[3], s[4]))
        spin.append(dx * s[4] - dy * s[3])
        assert abs(p[2] - 5.0) < 0.015              # measured: 7.9 mm at most
    rms = math.sqrt(np.mean(np.square(rad)))
    assert rms < rad_band, rms
    ye = np.abs(yaw_err)
    assert (math.sqrt(np.mean(np.square(ye))) if yaw != 1 else ye.max()) < yaw_band, ye.max()
    assert np.abs(np.subtract(speed, 2.0)).max() < 0.007            # measured: 2.4 mm/s
    assert all((w < 0) == cw for w in spin)                         # the direction asked
    # a ground speed change (here -2, back to the default orbit speed, 1 m/s) goes on from where
    # the orbit is, bumplessly
    ref0 = v.core.reference
    assert c.change_speed(v.t, SpeedKind.GROUNDSPEED, None).ok
    ref1 = c.reference(v.t)
    assert math.dist(ref0.pos_enu_m, ref1.pos_enu_m) < 0.005 and math.dist(ref0.vel_enu_m_s, ref1.vel_enu_m_s) < 0.005
    v.run_for(4.0)
    assert math.hypot(v.plant.s[3], v.plant.s[4]) == pytest.approx(1.0, abs=0.01)


def test_an_orbit_of_half_a_turn_ends_in_hold():
    v, c = airborne(4.0)
    assert c.orbit(v.t, v.core.state, OrbitRequest(-4.0, 2.0, 0, math.pi, None, None)).ok
    assert v.run_for(40.0, until=lambda v: c.mode == Mode.HOLD)
    assert any(e.text == "Orbit finished, holding" for e in v.events)
    assert math.hypot(v.plant.s[3], v.plant.s[4]) < 0.05
    assert c.set_mode(v.t, v.core.state, Mode.ORBIT).result == Result.DENIED       # needs DO_ORBIT


class AttitudeStream:
    """Attitude setpoints every 50 ms of simulated time, as MAVSDK streams them."""

    def __init__(self, v):
        self.v = v
        self.att, self.rates, self.thrust = (0.0, 0.0, 0.0), (None, None, None), 0.0

    def set(self, att=(0.0, 0.0, 0.0), thrust=0.0, rates=(None, None, None)):
        self.att, self.thrust, self.rates = att, thrust, rates
        self._send()

    def _send(self):
        s = self.v.core.state
        self.v.core.offboard.accept(AttitudeSetpoint(self.att, self.rates, self.thrust, s.pos_enu_m, s.att_rad),
                                    0.0, self.v.t)

    def fly(self, seconds, record=None):
        v, out = self.v, []
        end = v.t + seconds
        while v.t < end:
            if v.time_us % 50_000 == 0:
                self._send()
            v.step()
            if record is not None:
                out.append(record(v))
        return np.array(out)


def test_an_attitude_setpoint_is_flown_by_the_inner_loop_from_the_ground():
    """MAVSDK's standard sequence in process: stream, offboard, arm, thrust up, hold 10 deg of
    roll, thrust below hover descends; let down onto the ground it is detected as landed."""
    v = InProcessVehicle()
    v.run_for(0.5)
    c = v.core.commander
    hover = v.core.offboard.hover_fraction
    assert hover == pytest.approx(v.af.hover_thrust_n / v.af.thrust_max_n)
    sp = AttitudeStream(v)
    sp.set(thrust=0.0)
    assert c.set_mode(v.t, v.core.state, Mode.OFFBOARD).ok
    assert c.arm(v.t, v.core.state, v.core.readiness()).ok
    sp.set(thrust=hover - 0.02)                   # below hover: the motors stay at idle
    sp.fly(1.0)
    assert not c.flying and v.pos[2] == 0.0
    sp.set(thrust=0.75)                           # above hover: it takes off and climbs
    vz = sp.fly(2.0, lambda v: v.plant.s[5])
    assert c.flying
    climb = (vz[-1] - vz[len(vz) // 2]) / 1.0
    assert 1.8 < climb < 2.2, climb                # measured 1.99 m/s^2 (g (0.75 / hover - 1) = 2.19, less drag)
    sp.set(thrust=0.5)
    vz = sp.fly(1.0, lambda v: v.plant.s[5])
    descent = (vz[-1] - vz[len(vz) // 4]) / 0.75
    assert -2.15 < descent < -1.75, descent        # measured -1.96 (g (0.5 / hover - 1) = -1.81, plus drag)
    sp.set(thrust=0.7)
    sp.fly(1.0)
    r10 = math.radians(10.0)
    sp.set((r10, 0.0, 0.0), hover / math.cos(r10))
    att = sp.fly(3.0, lambda v: v.core.state.att_rad)
    err = np.degrees(att[:, 0]) - 10.0
    assert next(i for i, e in enumerate(err) if e > -1.0) * DT < 0.5    # measured: 9 deg at 0.36 s
    late = err[int(0.5 / DT):]
    assert math.sqrt(np.mean(late ** 2)) < 0.15 and np.abs(late).max() < 0.9   # measured 0.047, 0.30 deg
    assert np.abs(np.degrees(att[:, 1:])).max() < 0.05                          # pitch and yaw held
    # body rates: -20 deg/s of roll for 0.5 s takes the 10 deg back to level
    sp.set(None, hover, rates=(math.radians(-20.0), None, None))
    roll = sp.fly(0.5, lambda v: v.core.state.att_rad[0])
    assert abs(math.degrees(roll[-1])) < 3.0                                      # measured 0.99 deg (lag)
    # position control takes over bumplessly: Hold brakes and holds
    sp.set((0.0, 0.0, 0.0), hover)
    sp.fly(0.5)
    assert c.set_mode(v.t, v.core.state, Mode.HOLD).ok
    v.run_for(6.0)
    assert np.linalg.norm(v.plant.s[3:6]) < 0.02
    # below hover thrust back in offboard: down onto the ground, landed, disarmed
    sp.set((0.0, 0.0, 0.0), hover - 0.03)
    assert c.set_mode(v.t, v.core.state, Mode.OFFBOARD).ok
    for _ in range(300):
        if not c.armed:
            break
        sp.fly(0.1)
        if v.pos[2] < 2.0:
            sp.set((0.0, 0.0, 0.0), hover - 0.005)
    assert not c.armed and v.pos[2] == 0.0
    texts = [e.text for e in v.events]
    assert "Landing detected" in texts and "Disarmed after landing" in texts
