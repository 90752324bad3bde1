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

FW_VERSION = (0 << 24) | (1 << 16) | (0 << 8) | 255      # 0.1.0, official release type
UID = 0x5A1C_1ADC_0000_0001     # system 1's; each system id has its own (UID_BASE | system id)
UID_BASE = UID & ~0xFF

# As PX4 announces them: byte-wise parameter encoding (INT32 parameters), not PARAM_FLOAT
CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
                | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
                | mavlink.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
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
}
STREAM_IDS = {name: getattr(mavlink, f"MAVLINK_MSG_ID_{name}") for name in DEFAULT_RATES}
ID_TO_STREAM = {v: k for k, v in STREAM_IDS.items()}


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
        return self.core.time_us // 1000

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
        gps_ok = ready.gps_fix
        armed = core.commander.armed
        present = SENSORS | GPS_BIT | CONTROL | BATTERY_BIT | PREARM_BIT
        enabled = SENSORS | GPS_BIT | BATTERY_BIT | PREARM_BIT | (CONTROL if armed else 0)
        # GEOFENCE in health only: there is no fence to breach (MAVProxy reads a missing health
        # bit as "fence breach")
        health = ((SENSORS if core.estimator.valid else 0) | (GPS_BIT if gps_ok else 0) | CONTROL | BATTERY_BIT
                  | S.MAV_SYS_STATUS_GEOFENCE)
        if core.commander.armed or self.prearm_ok():
            health |= PREARM_BIT
        b = core.battery
        return [mavlink.MAVLink_sys_status_message(
            present, enabled, health, 100, int(b.voltage_v * 1000), int(b.current_a * 100),
            int(round(b.remaining * 100)), 0, 0, 0, 0, 0, 0)]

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

