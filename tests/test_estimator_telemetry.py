"""What a ground station reads about the estimator and the sensors, over the real pair: the
streams PX4 sends (ESTIMATOR_STATUS, SCALED_PRESSURE, ALTITUDE, VIBRATION; ODOMETRY and
HIGHRES_IMU on request) and SYS_STATUS's sensor bits from live health. Values are checked
against the plant's truth and the ISA, not only against each other."""
from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as M

from sitl.sensors import isa_pressure_hpa
from tests.sitl_harness import Pair

pytestmark = pytest.mark.slow

HOME_ALT_M = 488.0
BITS = {"gyro": M.MAV_SYS_STATUS_SENSOR_3D_GYRO, "accel": M.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
        "mag": M.MAV_SYS_STATUS_SENSOR_3D_MAG, "baro": M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE,
        "gps": M.MAV_SYS_STATUS_SENSOR_GPS, "ahrs": M.MAV_SYS_STATUS_AHRS}


@pytest.fixture(scope="module")
def pair():
    p = Pair()
    yield p
    p.close()


def _last(g, name, seconds=3.0):
    ms = g.collect((name,), seconds)
    assert ms, f"no {name} in {seconds} s"
    return ms


def test_the_estimator_streams_by_default(pair):
    g = pair.gcs
    (es, *_) = _last(g, "ESTIMATOR_STATUS")
    want = (M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_VELOCITY_HORIZ | M.ESTIMATOR_VELOCITY_VERT
            | M.ESTIMATOR_POS_HORIZ_ABS | M.ESTIMATOR_POS_VERT_ABS)
    assert es.flags & want == want and not es.flags & (M.ESTIMATOR_GPS_GLITCH | M.ESTIMATOR_ACCEL_ERROR)
    assert 0.0 < es.pos_horiz_accuracy < 1.0 and 0.0 < es.pos_vert_accuracy < 1.5
    assert 0.0 <= es.vel_ratio < 1.0 and 0.0 <= es.pos_horiz_ratio < 1.0 and 0.0 <= es.mag_ratio < 1.0
    (sp, *_) = _last(g, "SCALED_PRESSURE")
    assert abs(sp.press_abs - isa_pressure_hpa(HOME_ALT_M)) < 0.5         # on the ground at home
    assert 1000 < sp.temperature < 3000                                   # cdegC
    (alt, *_) = _last(g, "ALTITUDE")
    assert abs(alt.altitude_amsl - HOME_ALT_M) < 1.0 and abs(alt.altitude_relative) < 1.0
    assert abs(alt.altitude_monotonic - HOME_ALT_M) < 5.0                 # the baro's own
    (vib, *_) = _last(g, "VIBRATION", 4.0)
    assert all(0.0 < v < 1.0 for v in (vib.vibration_x, vib.vibration_y, vib.vibration_z))   # at rest


def test_odometry_and_highres_imu_come_on_request_and_agree_with_truth(pair):
    g = pair.gcs
    assert not g.collect(("ODOMETRY", "HIGHRES_IMU"), 1.0)              # not streamed by default
    for name in ("ODOMETRY", "HIGHRES_IMU"):
        msg_id = getattr(M, f"MAVLINK_MSG_ID_{name}")
        assert g.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 100_000) == M.MAV_RESULT_ACCEPTED
    odo = _last(g, "ODOMETRY", 1.0)
    imu = _last(g, "HIGHRES_IMU", 1.0)
    assert 5 <= len(odo) <= 15 and 5 <= len(imu) <= 15                   # 10 Hz
    o = odo[-1]
    truth = pair.true_ned()
    assert math.dist((o.x, o.y, o.z), truth) < 1.0                        # the estimate vs the plant
    assert o.frame_id == M.MAV_FRAME_LOCAL_NED and o.child_frame_id == M.MAV_FRAME_BODY_FRD
    assert o.estimator_type == M.MAV_ESTIMATOR_TYPE_AUTOPILOT
    for k in (0, 6, 11):                                                  # position variances
        assert 0.0 < o.pose_covariance[k] < 1.0
    assert 0.0 < o.velocity_covariance[0] < 0.25
    h = imu[-1]
    assert abs(h.zacc + 9.8) < 0.5 and max(abs(h.xgyro), abs(h.ygyro), abs(h.zgyro)) < 0.05   # at rest, FRD
    assert 0.1 < math.hypot(h.xmag, h.ymag, h.zmag) < 1.0                 # gauss
    assert abs(h.abs_pressure - isa_pressure_hpa(HOME_ALT_M)) < 0.5
    for name in ("ODOMETRY", "HIGHRES_IMU"):
        g.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, getattr(M, f"MAVLINK_MSG_ID_{name}"), -1)


def test_sys_status_sensor_bits_follow_live_health(pair):
    g = pair.gcs
    (s, *_) = _last(g, "SYS_STATUS", 2.0)
    for name, bit in BITS.items():
        assert s.onboard_control_sensors_present & bit, name
        assert s.onboard_control_sensors_health & bit, name
    g.param_set("SYS_FAILURE_EN", 1)
    assert g.command(M.MAV_CMD_INJECT_FAILURE, 2, 1, 0) == M.MAV_RESULT_ACCEPTED     # mag off
    g.wait_sim(1.5)
    (s, *_) = _last(g, "SYS_STATUS", 1.5)[-1:]
    assert s.onboard_control_sensors_present & BITS["mag"] and not s.onboard_control_sensors_health & BITS["mag"]
    assert s.onboard_control_sensors_health & BITS["baro"] and s.onboard_control_sensors_health & BITS["ahrs"]
    assert g.command(M.MAV_CMD_INJECT_FAILURE, 2, 0, 0) == M.MAV_RESULT_ACCEPTED     # mag ok
    g.wait_sim(1.5)
    (s, *_) = _last(g, "SYS_STATUS", 1.5)[-1:]
    assert s.onboard_control_sensors_health & BITS["mag"]
