"""The sim link's codec (docs/sim-link.md): plant samples -> MAVLink datagrams, datagrams -> typed
values. The only module of `sitl` that imports pymavlink; it does no I/O and reads no clock.
Frames are packed and parsed by `quadcommon.fastmav` (derived from pymavlink, 3 to 6 times
faster); whatever its fast path does not take is pymavlink's to judge.

Outgoing: `Encoder.step()` packs one step's datagram (HIL_GPS when due, HIL_STATE_QUATERNION,
LOCAL_POSITION_NED, HIL_SENSOR, in that order) and `Encoder.command_ack()` the handshake answer;
`truth()`, `min_distance()` and `statustext()` what the truth output carries. One encoder per
vehicle, with the vehicle's system id (quadcommon.instances: instance i is system i + 1).
The inputs are already in MAVLink's frames (`sitl.sensors` converts); this module only scales
to MAVLink's integer units (degE7, mm, cm/s, cdeg, mG) and packs.

Incoming: `Decoder.decode()` turns one datagram into a list of `Hello`, `Heartbeat`,
`Actuators` and `Rejected` values. It never raises on bad bytes: every problem is a `Rejected`
with a kind (for counting) and a detail (for the log).
"""
from __future__ import annotations

import math
from typing import NamedTuple

# The v20 dialect module packs MAVLink 2 whatever MAVLINK20 says (that variable only steers
# mavutil, which we avoid: it costs about 30 us more per message).
from pymavlink.dialects.v20 import common as mavlink

from quadcommon.fastmav import FastDecoder, FastEncoder, Frame, Truncated, frame_of
from sitl.sensors import GpsSample, InertialSample, TruthSample

PLANT_SYSTEM_ID = 1
PLANT_COMPONENT_ID = 51
GPS_PERIOD_US = 100_000                 # HIL_GPS every 100 ms of simulated time
HIL_SENSOR_FIELDS_ALL = 0x1FFF          # accel, gyro, mag, abs/diff pressure, pressure alt, temperature
CONTROL_TOLERANCE = 1e-6                # controls may leave [0, 1] by this much (float32 rounding)
MOTORS = 4

MSG_ID_HIL_SENSOR = mavlink.MAVLINK_MSG_ID_HIL_SENSOR
_HIL_GPS = mavlink.MAVLINK_MSG_ID_HIL_GPS
_HIL_STATE_QUATERNION = mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
_LOCAL_POSITION_NED = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
_COMMAND_ACK = mavlink.MAVLINK_MSG_ID_COMMAND_ACK
_HIL_ACTUATOR_CONTROLS = mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
_HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
_COMMAND_LONG = mavlink.MAVLINK_MSG_ID_COMMAND_LONG
_OUTGOING = (_HIL_GPS, _HIL_STATE_QUATERNION, _LOCAL_POSITION_NED, MSG_ID_HIL_SENSOR, _COMMAND_ACK)
_INCOMING = (_HIL_ACTUATOR_CONTROLS, _HEARTBEAT, _COMMAND_LONG)
_NAMED_VALUE_FLOAT = mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT    # char[] fields: pymavlink packs these
_STATUSTEXT = mavlink.MAVLINK_MSG_ID_STATUSTEXT
MIN_DISTANCE_NAME = b"min_dist"         # NAMED_VALUE_FLOAT: metres to the nearest other vehicle
SEVERITY_WARNING = mavlink.MAV_SEVERITY_WARNING
SEVERITY_CRITICAL = mavlink.MAV_SEVERITY_CRITICAL
STATUSTEXT_CHARS = 50
# COMMAND_ACK.result_param2 of a DENIED handshake: why (docs/sim-link.md)
DENIED_PERIOD = 1                       # the control period is unusable, or not the world's
DENIED_SYSTEM_ID = 2                    # another vehicle's flight controller has this system id
CMD_SET_MESSAGE_INTERVAL = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
CMD_INJECT_FAILURE = mavlink.MAV_CMD_INJECT_FAILURE
RESULT_UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
RESULT_ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
RESULT_DENIED = mavlink.MAV_RESULT_DENIED
_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
_LOCKSTEP = mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP

_G0_M_S2 = 9.80665                      # 1 G, for the mG fields
_U16_UNKNOWN = 65535
_RAD_TO_CDEG = 18000.0 / math.pi


# -- what the decoder returns ----------------------------------------------------------------
class Hello(NamedTuple):
    """The handshake: SET_MESSAGE_INTERVAL(HIL_SENSOR, period). `period_us` is the raw float the
    flight controller sent (the application checks it against its physics step)."""
    period_us: float
    system_id: int
    component_id: int


class Heartbeat(NamedTuple):
    """A HEARTBEAT (it precedes each Hello); nothing to do but not an error either."""
    system_id: int
    component_id: int


class Actuators(NamedTuple):
    """One HIL_ACTUATOR_CONTROLS, checked: four finite motor commands within [0, 1] (+- 1e-6)."""
    time_usec: int                      # the step t_k it answers, simulated us
    controls: tuple[float, float, float, float]  # front-right, front-left, rear-left, rear-right
    armed: bool                         # MAV_MODE_FLAG_SAFETY_ARMED
    lockstep: bool                      # HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP


class TruthRequest(NamedTuple):
    """SET_MESSAGE_INTERVAL(HIL_STATE_QUATERNION): the flight controller flies on ground truth
    (its `truth` estimator) and wants it in every step; an interval <= 0 stops it."""
    interval_us: float
    system_id: int
    component_id: int


class InjectFailure(NamedTuple):
    """MAV_CMD_INJECT_FAILURE forwarded by the flight controller: (unit, type, instance) raw."""
    unit: float
    kind: float
    instance: float
    system_id: int
    component_id: int


class Rejected(NamedTuple):
    """Something in a datagram that is not usable. `kind` is one of REJECT_KINDS."""
    kind: str
    detail: str


UNDECODABLE = "undecodable"             # not MAVLink: bad prefix, truncated, bad CRC or length
UNEXPECTED = "unexpected"               # valid MAVLink, but not a message of the sim link
INVALID = "invalid"                     # an actuator message with a non-finite or out-of-range control
REJECT_KINDS = (UNDECODABLE, UNEXPECTED, INVALID)


class Decoder:
    """Decodes datagrams from the flight controller: the fast path for the three messages it
    may send, one pymavlink parser (robust parsing) for anything else."""

    def __init__(self):
        self._fast = FastDecoder(_INCOMING, mavlink.MAVLink(None, PLANT_SYSTEM_ID, PLANT_COMPONENT_ID))

    def decode(self, datagram: bytes) -> list:
        """All values in one datagram, in order. Never raises."""
        out = []
        for item in self._fast.decode(datagram):
            if type(item) is Frame:
                out.append(_typed(item))
            elif type(item) is Truncated:
                out.append(Rejected(UNDECODABLE, f"{len(item.data)} trailing bytes of an incomplete frame"))
            elif item.get_msgId() == mavlink.MAVLINK_MSG_ID_BAD_DATA:
                out.append(Rejected(UNDECODABLE, str(item.reason)))
            elif item.get_msgId() in _INCOMING:        # pymavlink's: signed, or MAVLink 1
                out.append(_typed(frame_of(item)))
            else:
                out.append(Rejected(UNEXPECTED, item.get_type()))
        if not out:
            out.append(Rejected(UNDECODABLE, f"no MAVLink frame in {len(datagram)} bytes"))
        return out


def _typed(f: Frame):
    """One of the sim link's incoming messages; `f.fields` has pymavlink's field names."""
    m = f.fields
    if f.msg_id == _HIL_ACTUATOR_CONTROLS:
        return _actuators(m)
    if f.msg_id == _HEARTBEAT:
        return Heartbeat(f.system_id, f.component_id)
    if m.command == CMD_SET_MESSAGE_INTERVAL and m.param1 == MSG_ID_HIL_SENSOR:   # COMMAND_LONG
        return Hello(m.param2, f.system_id, f.component_id)
    if m.command == CMD_SET_MESSAGE_INTERVAL and m.param1 == _HIL_STATE_QUATERNION:
        return TruthRequest(m.param2, f.system_id, f.component_id)
    if m.command == CMD_INJECT_FAILURE:
        return InjectFailure(m.param1, m.param2, m.param3, f.system_id, f.component_id)
    return Rejected(UNEXPECTED, f"COMMAND_LONG {m.command} (param1 {m.param1:g})")


_LO, _HI = -CONTROL_TOLERANCE, 1.0 + CONTROL_TOLERANCE
_new_tuple = tuple.__new__             # fills a named tuple without its Python __new__


def _actuators(m):
    # Only the four motor channels are applied, so only they are checked (NaN fails both tests).
    # The four tests are written out, and the tuple filled directly: this runs every step, and
    # the loop and the named tuple's __new__ took 0.66 us of it against 0.3 us.
    c0, c1, c2, c3 = motors = tuple(m.controls[:MOTORS])
    if _LO <= c0 <= _HI and _LO <= c1 <= _HI and _LO <= c2 <= _HI and _LO <= c3 <= _HI:
        return _new_tuple(Actuators, (m.time_usec, motors, bool(m.mode & _ARMED), bool(m.flags & _LOCKSTEP)))
    i = next(i for i, c in enumerate(motors) if not _LO <= c <= _HI)
    return Rejected(INVALID, f"HIL_ACTUATOR_CONTROLS t={m.time_usec} us: controls[{i}] = {motors[i]!r} "
                             f"is not a number in [0, 1]")


# -- what the plant sends ----------------------------------------------------------------------
def _i16(v: float) -> int:
    v = round(v)
    return 32767 if v > 32767 else (-32767 if v < -32767 else v)


def _u16(v: float) -> int:
    """Non-negative uint16 with 65535 kept for "unknown" (and used for NaN)."""
    if v != v:
        return _U16_UNKNOWN
    v = round(v)
    return 65534 if v > 65534 else (0 if v < 0 else v)


class Encoder:
    """Packs one vehicle's datagrams, from its system id and the plant's component; the
    sequence number advances by one per frame."""

    def __init__(self, system_id: int = PLANT_SYSTEM_ID):
        self._fast = FastEncoder(system_id, PLANT_COMPONENT_ID, _OUTGOING)

    def truth(self, time_usec: int, truth: TruthSample) -> bytes:
        """Ground truth: HIL_STATE_QUATERNION then LOCAL_POSITION_NED (its float position; the
        degE7 latitude carries only 1.1 cm)."""
        encode = self._fast.encode
        # time_boot_ms, x, y, z, vx, vy, vz
        return (encode(_HIL_STATE_QUATERNION, _state_values(time_usec, truth))
                + encode(_LOCAL_POSITION_NED, ((time_usec // 1000) & 0xFFFFFFFF, *truth.pos_ned_m,
                                               *truth.vel_ned_m_s)))

    def command_ack(self, command: int, result: int, target_system: int, target_component: int,
                    reason: int = 0) -> bytes:
        # command, result, progress, result_param2, target_system, target_component
        return self._fast.encode(_COMMAND_ACK, (command, result, 0, reason, target_system, target_component))

    def min_distance(self, time_usec: int, distance_m: float) -> bytes:
        """NAMED_VALUE_FLOAT "min_dist": the distance (m) from this vehicle's centre to the
        nearest other vehicle's."""
        return self._fast.encode(_NAMED_VALUE_FLOAT, ((time_usec // 1000) & 0xFFFFFFFF, MIN_DISTANCE_NAME,
                                                      distance_m))

    def statustext(self, text: str, severity: int = SEVERITY_CRITICAL) -> bytes:
        """One STATUSTEXT (the text cut to its 50 characters)."""
        return self._fast.encode(_STATUSTEXT, (severity, text.encode()[:STATUSTEXT_CHARS], 0, 0))

    def step(self, time_usec: int, sensor: InertialSample, truth: TruthSample | None,
             gps: GpsSample | None) -> bytes:
        """One step's datagram at simulated time time_usec (us); ground truth only when given
        (the flight controller asked for it)."""
        encode = self._fast.encode
        parts = []
        if gps is not None:
            parts.append(encode(_HIL_GPS, _gps_values(time_usec, gps)))
        if truth is not None:
            parts.append(self.truth(time_usec, truth))
        # time_usec, xacc, yacc, zacc, xgyro, ygyro, zgyro, xmag, ymag, zmag, abs_pressure,
        # diff_pressure, pressure_alt, temperature, fields_updated, id
        parts.append(encode(MSG_ID_HIL_SENSOR, (
            time_usec, *sensor.accel_frd_m_s2, *sensor.gyro_frd_rad_s, *sensor.mag_frd_gauss,
            sensor.abs_pressure_hpa, 0.0, sensor.pressure_alt_m, sensor.temperature_degc,
            sensor.fields_updated, 0)))
        return b"".join(parts)


def _state_values(time_usec: int, t: TruthSample) -> tuple:
    """HIL_STATE_QUATERNION's fields, in pymavlink's constructor order."""
    vn, ve, vd = t.vel_ned_m_s
    # No air-data model: with no wind sensor, the airspeeds report the ground speed.
    speed = _u16(math.sqrt(vn * vn + ve * ve + vd * vd) * 100.0)
    k = 1000.0 / _G0_M_S2
    ax, ay, az = t.accel_frd_m_s2
    return (time_usec, t.quat_ned_frd, *t.rates_frd_rad_s,             # rollspeed, pitchspeed, yawspeed
            round(t.lat_deg * 1e7), round(t.lon_deg * 1e7), round(t.alt_amsl_m * 1000.0),
            _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0),       # vx, vy, vz
            speed, speed,                                               # ind_airspeed, true_airspeed
            _i16(ax * k), _i16(ay * k), _i16(az * k))                   # xacc, yacc, zacc


def _gps_values(time_usec: int, g: GpsSample) -> tuple:
    """HIL_GPS's fields, in pymavlink's constructor order."""
    vn, ve, vd = g.vel_ned_m_s
    if g.fix_type >= 2:
        lat, lon, alt = round(g.lat_deg * 1e7), round(g.lon_deg * 1e7), round(g.alt_amsl_m * 1000.0)
    else:
        lat = lon = alt = 0
    ground_cm_s = math.hypot(vn, ve) * 100.0
    # Course over ground is undefined when not moving (it would be the noise's direction).
    cog = _U16_UNKNOWN if ground_cm_s < 1.0 else round(math.atan2(ve, vn) * _RAD_TO_CDEG) % 36000
    return (time_usec, g.fix_type, lat, lon, alt, _u16(g.eph_m * 100.0), _u16(g.epv_m * 100.0),
            _u16(ground_cm_s), _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0),   # vel, vn, ve, vd
            cog, g.satellites, 0, 0)                                    # satellites_visible, id, yaw
