"""MAV_CMD_DO_ORBIT and MAV_CMD_DO_CHANGE_SPEED against the real pair over UDP, sent as a
pymavlink script sends them, measured against the plant's truth (the vehicle flies on its EKF
and simulated sensors here)."""
import math

import numpy as np
import pytest

from groundstation.client import stamp_ms
from groundstation.missionclient import upload
from pymavlink.dialects.v20 import common as M
from quadcommon import mission as mi
from quadcommon.frames import quat_to_euler
from quadcommon.geodesy import DEFAULT_HOME, Home
from tests.test_sitl import takeoff_and_wait

pytestmark = pytest.mark.slow
ORBIT_MODE = (3 << 16) | (1 << 24)            # PX4 POSCTL / ORBIT
HOLD_MODE = (4 << 16) | (3 << 24)


def test_do_orbit_as_command_int_flies_the_circle_and_ends_in_hold(pair):
    g = pair.gcs
    takeoff_and_wait(g, 4.0)
    geo = Home(*DEFAULT_HOME)
    n0, e0, _ = pair.true_ned()
    lat, lon, _ = geo.to_global(n0 + 3.0, e0 - 2.0, 0.0)
    x, y = int(round(lat * 1e7)), int(round(lon * 1e7))
    centre_ned = geo.to_local(x * 1e-7, y * 1e-7, DEFAULT_HOME[2])[0:2]     # as the vehicle gets it (1e-7 deg)
    rel = M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    # bounded at the edge: refusals say why
    assert g.command_int(34, rel, [5.0, 2.0, 4.0, 0.0], x, y, 5.0) == M.MAV_RESULT_DENIED
    g.wait_text("Orbit denied", "RC controlled")
    assert g.command_int(34, rel, [0.5, 2.0, 0.0, 0.0], x, y, 5.0) == M.MAV_RESULT_DENIED
    assert g.command_int(34, M.MAV_FRAME_LOCAL_NED, [5.0, 2.0, 0.0, 0.0], 0, 0, -5.0) == M.MAV_RESULT_DENIED
    # one turn, clockwise (positive radius), 5 m at 2 m/s, facing the centre, 5 m above home
    assert g.command_int(34, rel, [5.0, 2.0, 0.0, 2 * math.pi], x, y, 5.0) == M.MAV_RESULT_ACCEPTED
    g.wait_for(lambda m: m.custom_mode == ORBIT_MODE, "HEARTBEAT", timeout=5)
    st = g.wait_for(lambda m: True, "ORBIT_EXECUTION_STATUS", timeout=5)
    assert st.radius == pytest.approx(5.0) and st.frame == M.MAV_FRAME_GLOBAL
    assert abs(st.x - x) <= 1 and abs(st.y - y) <= 1
    assert st.z == pytest.approx(DEFAULT_HOME[2] + 5.0, abs=0.05)
    # on the circle at speed (the reference the vehicle reports), then 8 s of it against the truth
    ptn = g.wait_for(lambda m: abs(math.hypot(m.x - centre_ned[0], m.y - centre_ned[1]) - 5.0) < 1e-2
                     and abs(math.hypot(m.vx, m.vy) - 2.0) < 1e-3, "POSITION_TARGET_LOCAL_NED", timeout=60)
    t0 = ptn.time_boot_ms * 1e-3 + 1.0
    g.wait_sim(9.0)
    truth = pair.truth.between(t0, t0 + 8.0)
    assert len(truth) > 350                                             # 50 Hz
    p = np.array([s.pos_ned_m for s in truth])
    v = np.array([s.vel_ned_m_s for s in truth])
    d = p[:, :2] - centre_ned
    rad = np.hypot(d[:, 0], d[:, 1]) - 5.0
    rms = math.sqrt(np.mean(rad ** 2))
    assert rms < 0.07, rms                                              # measured: 23 mm (on the EKF)
    assert np.abs(p[:, 2] + 5.0).max() < 0.1                           # measured: 37 mm
    assert np.abs(np.hypot(v[:, 0], v[:, 1]) - 2.0).max() < 0.12       # measured: 43 mm/s
    assert np.all(d[:, 0] * v[:, 1] - d[:, 1] * v[:, 0] > 0)           # clockwise from above (NED: +z down)
    # facing the centre (ORBIT_YAW_BEHAVIOUR 0): the true heading against the bearing to it
    yaw = np.array([quat_to_euler(s.quat_ned_frd)[2] for s in truth])
    err = np.degrees(np.remainder(yaw - np.arctan2(-d[:, 1], -d[:, 0]) + np.pi, 2 * np.pi) - np.pi)
    assert math.sqrt(np.mean(err ** 2)) < 1.0                           # measured: 0.34 deg
    # the turn done, it holds where it stopped and the status stops
    g.wait_text("Orbit finished, holding", timeout=30)
    g.wait_for(lambda m: m.custom_mode == HOLD_MODE, "HEARTBEAT", timeout=5)
    assert not g.collect("ORBIT_EXECUTION_STATUS", 2.0)


def test_do_change_speed_mid_leg_of_a_mission(pair):
    g = pair.gcs
    items = [mi.MissionItem(mi.NAV_TAKEOFF, mi.FRAME_LOCAL_NED, z=-3.0),
             mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, 0.0, 0.5, 0.0, math.nan, 60.0, 0.0, -3.0),
             mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, 0.0, 0.5, 0.0, math.nan, 60.0, 10.0, -3.0)]
    upload(g, items)
    assert g.command(300) == M.MAV_RESULT_ACCEPTED
    g.wait_for(lambda m: m.vx > 4.99, "POSITION_TARGET_LOCAL_NED", timeout=60)      # cruising north at 5 m/s
    assert g.command(178, 1, 50.0, -1) == M.MAV_RESULT_DENIED                      # above MPC_XY_CRUISE's range
    assert g.command(178, 1, 2.0, -1) == M.MAV_RESULT_ACCEPTED
    t0 = g.sim_time
    refs = g.collect("POSITION_TARGET_LOCAL_NED", 7.0)
    vx = np.array([m.vx for m in refs])
    assert vx.min() > 2.0 - 1e-3 and abs(vx[-1] - 2.0) < 1e-3          # slowed down, never dropped to zero
    assert np.abs(np.diff(vx)).max() <= 2.0 * 0.1 + 1e-3                # MPC_ACC_HOR at 10 Hz
    truth = pair.truth.between(t0 + 3.0, t0 + 7.0)
    speed = np.array([math.hypot(s.vel_ned_m_s[0], s.vel_ned_m_s[1]) for s in truth])
    assert np.abs(speed - 2.0).max() < 0.07, (speed.min(), speed.max())  # measured: 23 mm/s
    # the next leg flies at it too
    # (3 s into it by the stamps: the leg is 10 m, so a late look would see it slow down to its end)
    n = g.count
    leg = g._wait_after(n, lambda m: m.seq == 2, "MISSION_CURRENT", 60)
    with g.lock:            # MISSION_CURRENT has no stamp: the newest stamp before it dates it
        ms = g._since(n)
    t_leg = max(t for t in map(stamp_ms, ms[:ms.index(leg)]) if t is not None)
    ref = g._wait_after(n, lambda m: m.time_boot_ms >= t_leg + 3000, "POSITION_TARGET_LOCAL_NED", 60)
    assert math.hypot(ref.vx, ref.vy) == pytest.approx(2.0, abs=1e-3)
