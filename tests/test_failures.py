"""Failure injection, in process: every unit x type pair either has its effect or is refused.

The vehicle flies on its sensors through the EKF (px4-gz profile) the waypoint mission below; a
failure is injected in flight, applied where the plant applies it (the sensor or the motor),
and the flight controller must find out for itself. Each effect is asserted against the plant's
truth. The SITL pair's versions of three of them are in test_fly.py.

Measured (seed 1; distances in m, from the point of the failure unless said otherwise):
    GPS off          lands 0.12 from it          GPS stuck      found, lands 8.3 from it
    GPS wrong (kept) estimate reset after 5 s, reported; the flight moves 50 m with it
    accel off/stuck  completes, lands 0.2-0.6 from the land point
    gyro off/stuck   blind descent, down and disarmed 2.7 / 6.1 from it
    mag, baro        complete, land within 0.1 of the land point
    motor 2 off      found as motor 2 in 0.3 s, lands 1.6 from it
"""
from __future__ import annotations

import math

import pytest

from closedloop.vehicle import InProcessMission, InProcessVehicle
from flightstack import sensorcheck
from flightstack.events import MissionState, Result
from flightstack.sensorcheck import StuckCheck
from quadcommon import failures as fl
from quadcommon import mission as mi

U, K = fl.Unit, fl.Kind
LAND_POINT = (0.0, 0.0)
ITEMS = [mi.MissionItem(mi.NAV_TAKEOFF, mi.FRAME_LOCAL_NED, z=-5.0),
         mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, 5.0, x=20.0, y=0.0, z=-5.0, param2=0.5),
         mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, 5.0, x=20.0, y=20.0, z=-5.0, param2=0.5),
         mi.MissionItem(mi.NAV_LAND, mi.FRAME_LOCAL_NED, x=0.0, y=0.0, z=0.0)]
FAIL_AFTER_S = 12.0          # after the mission starts: at the first waypoint
LIMIT_S = 150.0


class Flight:
    def __init__(self, v: InProcessVehicle, reply, where, texts, z_max):
        self.v, self.reply, self.where, self.texts, self.z_max = v, reply, where, texts, z_max

    @property
    def disarmed(self) -> bool:
        return not self.v.core.commander.armed

    @property
    def on_ground(self) -> bool:
        return self.v.pos[2] < 0.05

    def from_failure(self) -> float:
        return math.dist(self.where[:2], self.v.pos[:2])

    def from_land_point(self) -> float:
        # the mission's local NED x north, y east; the plant's ENU
        return math.hypot(self.v.pos[0] - LAND_POINT[1], self.v.pos[1] - LAND_POINT[0])

    @property
    def completed(self) -> bool:
        return self.v.core.mission.state is MissionState.COMPLETE

    def said(self, *words) -> bool:
        return any(all(w in t for w in words) for t in self.texts)


def fly(unit=None, kind=None, instance=0, sensors="px4-gz", seed=1, params=None) -> Flight:
    v = InProcessVehicle(estimator="ekf", sensors=sensors, seed=seed)
    v.params.set("SYS_FAILURE_EN", 1)
    for name, value in (params or {}).items():
        v.params.set(name, value)
    assert v.run_for(60.0, until=lambda v: v.core.readiness().estimate)
    InProcessMission(v, ITEMS).start()
    v.run_for(FAIL_AFTER_S)
    where = v.pos
    reply = v.core.inject_failure(unit, kind, instance) if unit is not None else None
    z_max = 0.0
    while v.core.commander.armed and v.t < LIMIT_S:
        v.step()
        z_max = max(z_max, v.pos[2])
    texts = [e.text for e in v.events if hasattr(e, "text")]
    return Flight(v, reply, where, texts, z_max)


FALSE_ALARMS = ("stuck", "Motor failure", "lost", "Failsafe", "reset to GPS", "blind")


# -- no failure: no alarm ---------------------------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("sensors,seed", [("px4-gz", 1), ("px4-gz", 2), ("none", 1), ("adis16448", 1),
                                          ("harsh", 1), ("harsh", 2)])
def test_a_clean_flight_raises_no_alarm(sensors, seed):
    f = fly(sensors=sensors, seed=seed)
    assert f.completed and f.disarmed and f.on_ground
    assert not [t for t in f.texts if any(w in t for w in FALSE_ALARMS)], f.texts
    assert f.from_land_point() < (2.0 if sensors == "harsh" else 0.5)


# -- each failure's effect ---------------------------------------------------------------------
@pytest.mark.slow
def test_gps_off_lands_where_it_was_on_dead_reckoning():
    f = fly(U.GPS, K.OFF)
    assert f.reply.result is Result.ACCEPTED and f.said("Failsafe", "GPS lost")
    assert f.disarmed and f.on_ground and f.from_failure() < 1.0 and not f.completed


@pytest.mark.slow
def test_gps_stuck_is_found_and_the_vehicle_lands_on_dead_reckoning():
    f = fly(U.GPS, K.STUCK)
    assert f.said("GPS stuck") and f.said("Failsafe", "GPS lost")
    assert f.disarmed and f.on_ground and f.from_failure() < 20.0 and not f.completed


@pytest.mark.slow
def test_a_gps_that_jumps_and_stays_wrong_is_rejected_then_reset_to_and_reported():
    # EKF2_NOAID_TOUT of rejection, then the estimate resets to GPS (PX4's behaviour): the
    # rest of the flight is displaced by the jump, and the operator is told by how much
    f = fly(U.GPS, K.WRONG)
    assert f.said("reset to GPS", "jumped 49.") or f.said("reset to GPS", "jumped 50.")
    assert f.completed and f.disarmed and f.on_ground
    assert abs(f.from_land_point() - 50.0) < 2.0


@pytest.mark.slow
@pytest.mark.parametrize("kind", [K.OFF, K.STUCK])
def test_without_its_accelerometer_the_vehicle_completes_the_mission(kind):
    f = fly(U.ACCEL, kind)
    assert f.said("Accelerometer lost", "gyroscope, GPS and barometer")
    assert f.said("Accelerometer stuck") == (kind is K.STUCK)
    assert f.completed and f.disarmed and f.on_ground and f.from_land_point() < 2.0
    assert f.z_max < 7.0 and not f.said("Motor failure")


@pytest.mark.slow
@pytest.mark.parametrize("kind", [K.OFF, K.STUCK])
def test_without_its_gyroscope_the_vehicle_descends_blind_and_disarms(kind):
    f = fly(U.GYRO, kind)
    assert f.said("No IMU", "descending blind") and f.said("Gyroscope lost")
    assert f.said("Gyroscope stuck") == (kind is K.STUCK)
    assert f.disarmed and f.on_ground and f.from_failure() < 15.0 and f.z_max < 5.5
    assert f.v.t < 45.0 and not f.said("Motor failure")


@pytest.mark.slow
@pytest.mark.parametrize("unit,kind", [(U.MAG, K.OFF), (U.MAG, K.STUCK), (U.BARO, K.OFF), (U.BARO, K.STUCK)])
def test_without_mag_or_baro_the_mission_completes(unit, kind):
    f = fly(unit, kind)
    assert f.reply.result is Result.ACCEPTED
    if kind is K.OFF:
        assert f.said("Magnetometer lost" if unit is U.MAG else "Barometer lost", "continuing")
    assert f.completed and f.disarmed and f.on_ground and f.from_land_point() < 0.5


@pytest.mark.slow
def test_a_motor_off_is_found_by_number_and_the_vehicle_lands():
    f = fly(U.MOTOR, K.OFF, instance=2)
    assert f.said("Motor failure detected: motor 2, land") and not f.said("motor 1") and not f.said("motor 3")
    assert f.disarmed and f.on_ground and f.from_failure() < 5.0 and not f.completed


@pytest.mark.slow
@pytest.mark.parametrize("action,lands", [(0, False), (2, True)])
def test_a_battery_failure_reads_empty_and_com_low_bat_act_decides(action, lands):
    f = fly(U.BATTERY, K.OFF, params={"COM_LOW_BAT_ACT": action})
    assert f.said("Battery emergency: 0 %")
    assert f.v.core.battery.remaining == 0.0
    assert f.completed is not lands and f.disarmed and f.on_ground
    if lands:
        assert f.from_failure() < 1.0


# -- what is refused ------------------------------------------------------------------------------
def _vehicle(enabled=True) -> InProcessVehicle:
    v = InProcessVehicle(estimator="ekf", sensors="px4-gz", seed=1)
    v.params.set("SYS_FAILURE_EN", 1 if enabled else 0)
    return v


def test_every_pair_is_accepted_only_where_it_has_an_effect():
    v = _vehicle()
    for unit in list(U) + [5, 7, 99, 102]:
        for kind in list(K) + [3, 5, 6, 9]:
            instance = 1 if unit == U.MOTOR else 0
            r = v.core.inject_failure(int(unit), int(kind), instance)
            supported = unit in fl.SUPPORTED and (kind == K.OK or kind in fl.SUPPORTED[U(unit)])
            assert (r.result is Result.ACCEPTED) == supported, (unit, kind, r)
            if not supported:
                assert r.result is Result.UNSUPPORTED and "not simulated" in r.reason


def test_a_motor_failure_needs_a_motor_number():
    v = _vehicle()
    for instance in (0, 5, -1):
        r = v.core.inject_failure(int(U.MOTOR), int(K.OFF), instance)
        assert r.result is Result.UNSUPPORTED and "instance 1-4" in r.reason


def test_injection_is_denied_unless_sys_failure_en():
    v = _vehicle(enabled=False)
    r = v.core.inject_failure(int(U.GPS), int(K.OFF), 0)
    assert r.result is Result.DENIED and "SYS_FAILURE_EN" in r.reason
    assert not any(hasattr(e, "failure") for e in v.core.take_events())


# -- the stuck-sensor check (pure) ------------------------------------------------------------------
def test_an_imu_reading_is_stuck_only_when_repeated_while_the_model_says_it_moved():
    c = StuckCheck()
    for _ in range(sensorcheck.IMU_REPEATS + 10):
        assert not c.imu("gyroscope", (0.0, 0.0, 0.0), moved=False)      # a true, quiet reading
    assert c.imu("gyroscope", (0.0, 0.0, 0.0), moved=True)
    assert c.imu("gyroscope", (0.0, 0.0, 0.0), moved=False)              # stays stuck
    assert not c.imu("gyroscope", (0.0, 0.0, 1e-6), moved=True)          # the first change frees it
    assert c.stale == set()
    c2 = StuckCheck()
    for _ in range(sensorcheck.IMU_REPEATS):          # the first reading and IMU_REPEATS - 1 repeats
        assert not c2.imu("accelerometer", (0.0, 0.0, -9.8), moved=True)
    assert c2.imu("accelerometer", (0.0, 0.0, -9.8), moved=True)


def test_an_aiding_reading_is_stuck_when_repeated_and_rejected_or_contradicted():
    c = StuckCheck()
    fix = (3, 47.0, 8.0, 500.0)
    for _ in range(10):
        assert not c.aiding("gps", fix, rejected=False)                  # a still, exact GPS
    assert c.aiding("gps", fix, rejected=True)
    c = StuckCheck()
    c.aiding("gps", fix, rejected=False)
    assert not c.aiding("gps", fix, rejected=False, moving=True)
    assert c.aiding("gps", fix, rejected=False, moving=True)             # MOVING_REPEATS = 2
    assert not c.aiding("gps", (3, 47.0, 8.0, 500.1), rejected=True)
