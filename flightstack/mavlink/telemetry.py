"""Telemetry: the messages a ground station sees, built from the flight core's state, and the
per-link stream schedule (in simulated time, so a flight's telemetry is the same at any speed).

Frames: everything inside is ENU/FLU; here it becomes NED/FRD via quadcommon.frames.
"""
from __future__ import annotations

import math
import zlib

from quadcommon.frames import enu_to_ned, flu_to_frd, quat_enu_flu_to_ned_frd, quat_to_euler, yaw_enu_to_ned
from flightstack.core import FlightCore
from flightstack.events import Result
from flightstack.mavlink.codec import mavlink
from flightstack.mavlink.mission import mission_current
from flightstack.modes import Mode

FW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 255      # 0.1.0, official release type
UID = 0x5A1C_1ADC_0000_0001     # system 1's; each system id has its own (UID_BASE | system id)
UID_BASE = UID & ~0xFF

# As PX4 announces them: byte-wise parameter encoding (INT32 parameters), not PARAM_FLOAT
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT)

# SYS_STATUS sensor bits (MAV_SYS_STATUS_SENSOR)
S = mavlink
SENSORS = (S.MAV_SYS_STATUS_SENSOR_3D_GYRO | S.MAV_SYS_STATUS_SENSOR_3D_ACCEL | S.MAV_SYS_STATUS_SENSOR_3D_MAG
           | S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | S.MAV_SYS_STATUS_AHRS)
GPS_BIT = S.MAV_SYS_STATUS_SENSOR_GPS
CONTROL = (S.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL | S.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
           | S.MAV_SYS_STATUS_SENSOR_YAW_POSITION | S.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
           | S.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL | S.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS)
BATTERY_BIT = S.MAV_SYS_STATUS_SENSOR_BATTERY
PREARM_BIT = S.MAV_SYS_STATUS_PREARM_CHECK

# Default stream rates (Hz), per link; SET_MESSAGE_INTERVAL changes them.
DEFAULT_RATES = {
    "HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "EXTENDED_SYS_STATE": 1.0, "HOME_POSITION": 0.5,
    "GLOBAL_POSITION_INT": 10.0, "GPS_RAW_INT": 5.0, "ATTITUDE": 20.0, "ATTITUDE_QUATERNION": 10.0,
    "LOCAL_POSITION_NED": 10.0, "VFR_HUD": 4.0, "BATTERY_STATUS": 0.5, "MISSION_CURRENT": 1.0,
    "POSITION_TARGET_LOCAL_NED": 10.0, "SERVO_OUTPUT_RAW": 5.0, "DEBUG_VECT": 10.0,
    # the estimator and the sensors, as PX4 reports them; 0: on request (SET_MESSAGE_INTERVAL,
    # REQUEST_MESSAGE) only
    "ESTIMATOR_STATUS": 1.0, "SCALED_PRESSURE": 1.0, "ALTITUDE": 1.0, "VIBRATION": 0.5,
    "ODOMETRY": 0.0, "HIGHRES_IMU": 0.0,
    "ORBIT_EXECUTION_STATUS": 2.0,      # only while orbiting, as PX4
}
STREAM_IDS = {name: getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in DEFAULT_RATES}
ID_TO_STREAM = {v: k for k, v in STREAM_IDS.items()}


SENSOR_BITS = {"gyroscope": S.MAV_SYS_STATUS_SENSOR_3D_GYRO, "accelerometer": S.MAV_SYS_STATUS_SENSOR_3D_ACCEL,
               "magnetometer": S.MAV_SYS_STATUS_SENSOR_3D_MAG, "barometer": S.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE}
F = mavlink
EST_FLAGS = ((lambda st: st.attitude_valid, F.ESTIMATOR_ATTITUDE),
             (lambda st: st.velocity_valid, F.ESTIMATOR_VELOCITY_HORIZ | F.ESTIMATOR_VELOCITY_VERT),
             (lambda st: st.position_valid, F.ESTIMATOR_POS_HORIZ_REL | F.ESTIMATOR_POS_HORIZ_ABS),
             (lambda st: st.height_valid, F.ESTIMATOR_POS_VERT_ABS),
             (lambda st: st.gps_pos.rejected, F.ESTIMATOR_GPS_GLITCH),
             (lambda st: st.imu_timeout or st.accel_lost, F.ESTIMATOR_ACCEL_ERROR))


def _ratio(m) -> float:
    """The largest test ratio of a measurement's axes (0 when it was never tried)."""
    r = [v for v in m.test_ratio if math.isfinite(v)]
    return max(r) if r else 0.0


def _cm_or_unknown(m: float) -> int:
    """A uint16 in cm; 65535 (UINT16_MAX) means unknown."""
    return 65535 if not math.isfinite(m) else min(65534, max(0, int(round(m * 100))))


def _cdeg(yaw_ned: float) -> int:
    d = math.degrees(yaw_ned) % 360.0
    return int(round(d * 100.0)) % 36000


class Telemetry:
    """Builds messages from a FlightCore. One instance per process; messages are cached per tick
    so that several links sending the same stream encode it once."""

    def __init__(self, core: FlightCore, system_id: int = 1):
        self.core = core
        self.uid = UID_BASE | system_id     # vehicles of one swarm must not share a uid
        self._builders = {n: getattr(self, "_" + n.lower()) for n in DEFAULT_RATES}
        self._cache_tick = -1
        self._cache: dict[str, list] = {}

    @property
    def time_boot_ms(self) -> int:
        """Simulated ms since boot, modulo 2^32 as MAVLink's uint32 field carries it (and PX4
        sends it): it wraps after 49.7 days instead of failing to encode."""
        return (self.core.time_us // 1000) & 0xFFFFFFFF

    def build(self, name: str) -> list:
        """Messages of stream `name` now (a list: some streams send several)."""
        if self._cache_tick != self.core.ticks:
            self._cache_tick = self.core.ticks
            self._cache = {}
        msgs = self._cache.get(name)
        if msgs is None:
            msgs = self._builders[name]()
            self._cache[name] = msgs
        return msgs

    # -- identity ------------------------------------------------------------------------
    def heartbeat_msg(self):
        c = self.core.commander
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_AUTO_ENABLED \
            | mavlink.MAV_MODE_FLAG_GUIDED_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if c.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        status = mavlink.MAV_STATE_ACTIVE if c.armed else mavlink.MAV_STATE_STANDBY
        return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                                 base, c.mode.custom_mode, status, 3)

    def _heartbeat(self):
        return [self.heartbeat_msg()]

    def autopilot_version(self):
        return mavlink.MAVLink_autopilot_version_message(
            CAPABILITIES, FW_VERSION, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, self.uid, [0] * 18)

    # -- state ---------------------------------------------------------------------------
    def _ned(self):
        st = self.core.state
        return enu_to_ned(st.pos_enu_m), enu_to_ned(st.vel_enu_m_s)

    def _attitude(self):
        st = self.core.state
        if st is None:
            return []
        q = quat_enu_flu_to_ned_frd(st.quat_enu_flu)
        r, p, y = quat_to_euler(q)
        w = flu_to_frd(st.rates_flu_rad_s)
        return [mavlink.MAVLink_attitude_message(self.time_boot_ms, r, p, y, w[0], w[1], w[2])]

    def _attitude_quaternion(self):
        st = self.core.state
        if st is None:
            return []
        q = quat_enu_flu_to_ned_frd(st.quat_enu_flu)
        w = flu_to_frd(st.rates_flu_rad_s)
        return [mavlink.MAVLink_attitude_quaternion_message(self.time_boot_ms, q[0], q[1], q[2], q[3],
                                                            w[0], w[1], w[2], [0.0] * 4)]

    def _local_position_ned(self):
        if self.core.state is None:
            return []
        p, v = self._ned()
        return [mavlink.MAVLink_local_position_ned_message(self.time_boot_ms, p[0], p[1], p[2], v[0], v[1], v[2])]

    def global_position(self):
        p, v = self._ned()
        return self.core.geo_home.to_global(*p), v

    def _global_position_int(self):
        st = self.core.state
        if st is None:
            return []
        (lat, lon, alt), v = self.global_position()
        home = self.core.commander.home
        rel = st.pos_enu_m[2] - (home[2] if home else 0.0)
        yaw_ned = quat_to_euler(quat_enu_flu_to_ned_frd(st.quat_enu_flu))[2]
        return [mavlink.MAVLink_global_position_int_message(
            self.time_boot_ms, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)),
            int(round(rel * 1000)), int(round(v[0] * 100)), int(round(v[1] * 100)), int(round(v[2] * 100)),
            _cdeg(yaw_ned))]

    def _gps_raw_int(self):
        g = self.core.gps
        if g is None:
            return []
        vn, ve, vd = g.vel_ned_m_s
        cog = _cdeg(math.atan2(ve, vn)) if math.hypot(vn, ve) > 0.2 else 65535
        return [mavlink.MAVLink_gps_raw_int_message(
            g.time_us, g.fix_type, int(round(g.lat_deg * 1e7)), int(round(g.lon_deg * 1e7)),
            int(round(g.alt_amsl_m * 1000)), _cm_or_unknown(g.eph_m), _cm_or_unknown(g.epv_m),
            int(round(math.hypot(vn, ve) * 100)), cog, g.satellites)]

    def _vfr_hud(self):
        st = self.core.state
        if st is None:
            return []
        (lat, lon, alt), v = self.global_position()
        speed = math.hypot(v[0], v[1])
        yaw_ned = quat_to_euler(quat_enu_flu_to_ned_frd(st.quat_enu_flu))[2]
        throttle = int(round(100.0 * sum(self.core.output.controls) / 4.0))
        return [mavlink.MAVLink_vfr_hud_message(speed, speed, int(round(math.degrees(yaw_ned))) % 360,
                                                throttle, alt, -v[2])]

    def _sys_status(self):
        core = self.core
        ready = core.readiness()
        armed = core.commander.armed
        present = SENSORS | GPS_BIT | CONTROL | BATTERY_BIT | PREARM_BIT
        enabled = SENSORS | GPS_BIT | BATTERY_BIT | PREARM_BIT | (CONTROL if armed else 0)
        # GEOFENCE in health only: there is no fence to breach (MAVProxy reads a missing health
        # bit as "fence breach")
        health = self.sensor_health(ready) | CONTROL | BATTERY_BIT | S.MAV_SYS_STATUS_GEOFENCE
        if core.commander.armed or self.prearm_ok():
            health |= PREARM_BIT
        b = core.battery
        return [mavlink.MAVLink_sys_status_message(
            present, enabled, health, 100, int(b.voltage_v * 1000), int(b.current_a * 100),
            int(round(b.remaining * 100)), 0, 0, 0, 0, 0, 0)]

    def sensor_health(self, ready) -> int:
        """Live health bits: a sensor whose data keeps coming (and is not stuck); GPS with a
        recent 3D fix the estimator fuses; AHRS when the estimator's attitude is valid."""
        core = self.core
        lost = set(core.sensors_lost()) if core.imu is not None else set(SENSOR_BITS)
        bits = 0
        for name, bit in SENSOR_BITS.items():
            if name not in lost:
                bits |= bit
        st = core.estimator.status
        if st is None:                          # truth: the plant's state stands in for everything
            return (bits | SENSORS | (GPS_BIT if ready.gps_fix else 0)) if core.estimator.valid else bits
        if core.gps_ok() and st.gps_pos.fused_count > 0 and not st.gps_pos.rejected:
            bits |= GPS_BIT
        if st.attitude_valid:
            bits |= S.MAV_SYS_STATUS_AHRS
        return bits

    def prearm_ok(self) -> bool:
        r = self.core.readiness()
        return r.estimate and r.gps_fix and r.battery_ok

    def _extended_sys_state(self):
        return [mavlink.MAVLink_extended_sys_state_message(mavlink.MAV_VTOL_STATE_UNDEFINED,
                                                           int(self.core.commander.landed))]

    def home_position(self):
        home = self.core.commander.home
        if home is None:
            return None
        n, e, d = enu_to_ned(home)
        lat, lon, alt = self.core.geo_home.to_global(n, e, d)
        return mavlink.MAVLink_home_position_message(
            int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000)), n, e, d,
            [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0, self.core.time_us)

    def _home_position(self):
        m = self.home_position()
        return [m] if m is not None else []

    def _battery_status(self):
        b = self.core.battery
        cell_mv = int(b.voltage_v / b.cells * 1000)
        volts = [cell_mv] * b.cells + [65535] * (10 - b.cells)
        return [mavlink.MAVLink_battery_status_message(
            0, mavlink.MAV_BATTERY_FUNCTION_ALL, mavlink.MAV_BATTERY_TYPE_LIPO, 32767, volts[:10],
            int(b.current_a * 100), int(b.used_mah), -1, int(round(b.remaining * 100)))]

    def _mission_current(self):
        return [mission_current(self.core)]

    def _position_target_local_ned(self):
        ref = self.core.reference
        if ref is None:
            return []
        p, v, a = enu_to_ned(ref.pos_enu_m), enu_to_ned(ref.vel_enu_m_s), enu_to_ned(ref.acc_enu_m_s2)
        yaw = yaw_enu_to_ned(ref.yaw_rad)
        return [mavlink.MAVLink_position_target_local_ned_message(
            self.time_boot_ms, mavlink.MAV_FRAME_LOCAL_NED, 0, p[0], p[1], p[2], v[0], v[1], v[2],
            a[0], a[1], a[2], yaw, -ref.yaw_rate_rad_s)]

    def _servo_output_raw(self):
        out = self.core.output
        pwm = [int(1000 + 1000 * min(max(u, 0.0), 1.0)) if out.armed else 900 for u in out.controls]
        pwm += [0] * 4
        return [mavlink.MAVLink_servo_output_raw_message(self.core.time_us & 0xFFFFFFFF, 0, *pwm)]

    def _orbit_execution_status(self):
        c = self.core.commander
        if c.mode != Mode.ORBIT or not c.flying:
            return []
        o = c.behaviour.orbit                      # the OrbitBehaviour in force
        lat, lon, alt = self.core.geo_home.to_global(*enu_to_ned(o.centre))
        return [mavlink.MAVLink_orbit_execution_status_message(
            self.core.time_us, o.signed_radius_m, mavlink.MAV_FRAME_GLOBAL, int(round(lat * 1e7)),
            int(round(lon * 1e7)), alt)]

    def _debug_vect(self):
        snap = self.core.cascade.snapshot()
        us = self.core.time_us
        z = snap.disturbance
        pos = enu_to_ned(z[0:3])
        att = flu_to_frd(z[3:6])
        kp = enu_to_ned(snap.kp)
        kd = enu_to_ned(snap.kd)
        return [mavlink.MAVLink_debug_vect_message(b"LESO_NED", us, *pos),
                mavlink.MAVLink_debug_vect_message(b"LESO_FRD", us, *att),
                mavlink.MAVLink_debug_vect_message(b"KP_NED", us, *(abs(v) for v in kp)),
                mavlink.MAVLink_debug_vect_message(b"KD_NED", us, *(abs(v) for v in kd))]

    # -- the estimator and the sensors -------------------------------------------------
    def _estimator_status(self):
        st = self.core.estimator.status
        if st is None:
            return []
        flags = 0
        for test, bit in EST_FLAGS:
            if test(st):
                flags |= bit
        sp = st.pos_sigma_enu_m
        return [mavlink.MAVLink_estimator_status_message(
            self.core.time_us, flags, _ratio(st.gps_vel), _ratio(st.gps_pos), max(_ratio(st.baro), _ratio(st.gps_hgt)),
            _ratio(st.mag), 0.0, 0.0, math.hypot(sp[0], sp[1]), sp[2])]

    def _odometry(self):
        core = self.core
        state, st = core.state, core.estimator.status
        if state is None:
            return []
        q = quat_enu_flu_to_ned_frd(state.quat_enu_flu)
        p, v = enu_to_ned(state.pos_enu_m), enu_to_ned(state.vel_enu_m_s)
        w = flu_to_frd(state.rates_flu_rad_s)
        nan21 = [math.nan] * 21
        pose_cov, vel_cov = list(nan21), list(nan21)
        if st is not None:
            # the upper-right triangle, row-major: the diagonal entries sit at 0, 6, 11, 15, 18, 20
            sp, sa, sv = enu_to_ned(st.pos_sigma_enu_m), enu_to_ned(st.att_sigma_rad), enu_to_ned(st.vel_sigma_enu_m_s)
            for k, s in zip((0, 6, 11, 15, 18, 20), (*sp, *sa)):
                pose_cov[k] = s * s
            for k, s in zip((0, 6, 11), sv):
                vel_cov[k] = s * s
        return [mavlink.MAVLink_odometry_message(
            core.time_us, mavlink.MAV_FRAME_LOCAL_NED, mavlink.MAV_FRAME_BODY_FRD, p[0], p[1], p[2], list(q),
            v[0], v[1], v[2], w[0], w[1], w[2], pose_cov, vel_cov, st.resets if st is not None else 0,
            mavlink.MAV_ESTIMATOR_TYPE_NAIVE if st is None else mavlink.MAV_ESTIMATOR_TYPE_AUTOPILOT, 0)]

    def _highres_imu(self):
        s = self.core.imu
        if s is None:
            return []
        return [mavlink.MAVLink_highres_imu_message(
            s.time_us, *s.accel_frd_m_s2, *s.gyro_frd_rad_s, *s.mag_frd_gauss, s.abs_pressure_hpa, 0.0,
            s.pressure_alt_m, s.temperature_degc, s.fields_updated & 0x1FFF, 0)]

    def _scaled_pressure(self):
        s = self.core.imu
        if s is None:
            return []
        return [mavlink.MAVLink_scaled_pressure_message(self.time_boot_ms, s.abs_pressure_hpa, 0.0,
                                                        int(round(s.temperature_degc * 100)), 0)]

    def _altitude(self):
        core = self.core
        st = core.state
        if st is None:
            return []
        home = core.commander.home
        amsl = core.geo_home.alt_m + st.pos_enu_m[2]
        baro = core.imu.pressure_alt_m if core.imu is not None else math.nan
        return [mavlink.MAVLink_altitude_message(core.time_us, baro, amsl, st.pos_enu_m[2],
                                                 st.pos_enu_m[2] - (home[2] if home else 0.0), math.nan, math.nan)]

    def _vibration(self):
        v = self.core.vibration
        x, y, z = v.levels_m_s2
        c = v.clipping
        return [mavlink.MAVLink_vibration_message(self.core.time_us, x, y, z, c[0], c[1], c[2])]


def statustext(severity: int, text: str) -> list:
    """STATUSTEXT messages for a text of any length (50 characters per chunk, linked by id)."""
    text = text.encode("utf-8", "replace")
    if len(text) <= 50:
        return [mavlink.MAVLink_statustext_message(severity, text, 0, 0)]
    chunks = [text[i:i + 50] for i in range(0, len(text), 50)]
    if len(chunks[-1]) == 50:
        chunks.append(b"")          # receivers know a text ended by a chunk shorter than 50
    sid = (zlib.crc32(text) & 0x7FFF) or 1
    return [mavlink.MAVLink_statustext_message(severity, c, sid, i) for i, c in enumerate(chunks)]


def command_ack(command: int, result: Result, target_system: int, target_component: int):
    return mavlink.MAVLink_command_ack_message(command, int(result), 0, 0, target_system, target_component)
