"""The sim link's codec (docs/sim-link.md): plant samples -> MAVLink datagrams, datagrams -> typed
values. The only module of `sitl` that imports pymavlink; it does no I/O and reads no clock.

Outgoing: `Encoder.step()` packs one step's datagram (HIL_GPS when due, HIL_STATE_QUATERNION,
LOCAL_POSITION_NED, HIL_SENSOR, in that order) and `Encoder.command_ack()` the handshake answer.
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
# mavutil, which we avoid: it costs about 30 us more per message). pymavlink computes its CRCs
# with the `fastcrc` package when installed; without it one step's packing and parsing cost
# about 40 us more here.
from pymavlink.dialects.v20 import common as mavlink

from sitl.sensors import GpsSample, InertialSample, TruthSample

PLANT_SYSTEM_ID = 1
PLANT_COMPONENT_ID = 51
GPS_PERIOD_US = 100_000                 # HIL_GPS every 100 ms of simulated time
HIL_SENSOR_FIELDS_ALL = 0x1FFF          # accel, gyro, mag, abs/diff pressure, pressure alt, temperature
CONTROL_TOLERANCE = 1e-6                # controls may leave [0, 1] by this much (float32 rounding)
MOTORS = 4

MSG_ID_HIL_SENSOR = mavlink.MAVLINK_MSG_ID_HIL_SENSOR
CMD_SET_MESSAGE_INTERVAL = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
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


class Rejected(NamedTuple):
    """Something in a datagram that is not usable. `kind` is one of REJECT_KINDS."""
    kind: str
    detail: str


UNDECODABLE = "undecodable"             # not MAVLink: bad prefix, truncated, bad CRC or length
UNEXPECTED = "unexpected"               # valid MAVLink, but not a message of the sim link
INVALID = "invalid"                     # an actuator message with a non-finite or out-of-range control
REJECT_KINDS = (UNDECODABLE, UNEXPECTED, INVALID)


class Decoder:
    """Decodes datagrams from the flight controller with one pymavlink MAVLink parser."""

    def __init__(self):
        self._mav = mavlink.MAVLink(None, PLANT_SYSTEM_ID, PLANT_COMPONENT_ID)
        # Robust parsing returns bad bytes as MAVLink_bad_data instead of raising.
        self._mav.robust_parsing = True

    def _reset(self) -> None:
        """Forget any partial frame: a datagram is complete in itself, so a truncated frame at
        the end of one must not swallow the start of the next."""
        mav = self._mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False

    def decode(self, datagram: bytes) -> list:
        """All values in one datagram, in order. Never raises."""
        try:
            msgs = self._mav.parse_buffer(datagram)
            leftover = self._mav.buf_len()
        except Exception as exc:  # pymavlink has more failure modes than it documents
            self._reset()
            return [Rejected(UNDECODABLE, f"{type(exc).__name__}: {exc}")]
        out = []
        if msgs:
            for m in msgs:
                out.append(_typed(m))
        if leftover:
            self._reset()
            out.append(Rejected(UNDECODABLE, f"{leftover} trailing bytes of an incomplete frame"))
        elif not msgs:
            out.append(Rejected(UNDECODABLE, f"no MAVLink frame in {len(datagram)} bytes"))
        return out


def _typed(m):
    mid = m.get_msgId()
    if mid == mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS:
        return _actuators(m)
    if mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
        return Heartbeat(m.get_srcSystem(), m.get_srcComponent())
    if mid == mavlink.MAVLINK_MSG_ID_COMMAND_LONG:
        if m.command == CMD_SET_MESSAGE_INTERVAL and m.param1 == MSG_ID_HIL_SENSOR:
            return Hello(m.param2, m.get_srcSystem(), m.get_srcComponent())
        return Rejected(UNEXPECTED, f"COMMAND_LONG {m.command} (param1 {m.param1:g})")
    if mid == mavlink.MAVLINK_MSG_ID_BAD_DATA:
        return Rejected(UNDECODABLE, str(getattr(m, "reason", "bad data")))
    return Rejected(UNEXPECTED, m.get_type())


def _actuators(m):
    c = m.controls
    lo, hi = -CONTROL_TOLERANCE, 1.0 + CONTROL_TOLERANCE
    # Only the four motor channels are applied, so only they are checked (NaN fails both tests).
    for i in range(MOTORS):
        if not lo <= c[i] <= hi:
            return Rejected(INVALID, f"HIL_ACTUATOR_CONTROLS t={m.time_usec} us: controls[{i}] = {c[i]!r} "
                                     f"is not a number in [0, 1]")
    return Actuators(m.time_usec, (c[0], c[1], c[2], c[3]), bool(m.mode & _ARMED), bool(m.flags & _LOCKSTEP))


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
    """Packs the plant's datagrams with pymavlink's message classes.

    One message object per type is built once and refilled every step (building them costs more
    than filling them); the sequence number advances per packed frame as MAVLink.send would.
    """

    def __init__(self):
        m = mavlink
        self._mav = m.MAVLink(None, PLANT_SYSTEM_ID, PLANT_COMPONENT_ID)
        self._gps = m.MAVLink_hil_gps_message(0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
        self._state = m.MAVLink_hil_state_quaternion_message(0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                                             0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
        self._local = m.MAVLink_local_position_ned_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._sensor = m.MAVLink_hil_sensor_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                                    0.0, 0.0, 0.0, 0.0, HIL_SENSOR_FIELDS_ALL, 0)

    def _pack(self, msg) -> bytes:
        mav = self._mav
        buf = msg.pack(mav)
        mav.seq = (mav.seq + 1) & 0xFF
        return buf

    def command_ack(self, command: int, result: int, target_system: int, target_component: int) -> bytes:
        return self._pack(mavlink.MAVLink_command_ack_message(command, result, 0, 0, target_system,
                                                              target_component))

    def step(self, time_usec: int, sensor: InertialSample, truth: TruthSample,
             gps: GpsSample | None) -> bytes:
        """One step's datagram at simulated time time_usec (us)."""
        parts = []
        if gps is not None:
            parts.append(self._pack(self._fill_gps(time_usec, gps)))
        parts.append(self._pack(self._fill_state(time_usec, truth)))
        lp = self._local
        lp.time_boot_ms = (time_usec // 1000) & 0xFFFFFFFF
        lp.x, lp.y, lp.z = truth.pos_ned_m
        lp.vx, lp.vy, lp.vz = truth.vel_ned_m_s
        parts.append(self._pack(lp))
        s = self._sensor
        s.time_usec = time_usec
        s.xacc, s.yacc, s.zacc = sensor.accel_frd_m_s2
        s.xgyro, s.ygyro, s.zgyro = sensor.gyro_frd_rad_s
        s.xmag, s.ymag, s.zmag = sensor.mag_frd_gauss
        s.abs_pressure = sensor.abs_pressure_hpa
        s.pressure_alt = sensor.pressure_alt_m
        s.temperature = sensor.temperature_degc
        parts.append(self._pack(s))
        return b"".join(parts)

    def _fill_state(self, time_usec: int, t: TruthSample):
        m = self._state
        m.time_usec = time_usec
        m.attitude_quaternion = t.quat_ned_frd
        m.rollspeed, m.pitchspeed, m.yawspeed = t.rates_frd_rad_s
        m.lat = round(t.lat_deg * 1e7)
        m.lon = round(t.lon_deg * 1e7)
        m.alt = round(t.alt_amsl_m * 1000.0)
        vn, ve, vd = t.vel_ned_m_s
        m.vx, m.vy, m.vz = _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0)
        # No air-data model: with no wind sensor, the airspeeds report the ground speed.
        speed = _u16(math.sqrt(vn * vn + ve * ve + vd * vd) * 100.0)
        m.ind_airspeed = m.true_airspeed = speed
        k = 1000.0 / _G0_M_S2
        ax, ay, az = t.accel_frd_m_s2
        m.xacc, m.yacc, m.zacc = _i16(ax * k), _i16(ay * k), _i16(az * k)
        return m

    def _fill_gps(self, time_usec: int, g: GpsSample):
        m = self._gps
        m.time_usec = time_usec
        m.fix_type = g.fix_type
        m.satellites_visible = g.satellites
        vn, ve, vd = g.vel_ned_m_s
        if g.fix_type >= 2:
            m.lat = round(g.lat_deg * 1e7)
            m.lon = round(g.lon_deg * 1e7)
            m.alt = round(g.alt_amsl_m * 1000.0)
        else:
            m.lat = m.lon = m.alt = 0
        m.eph = _u16(g.eph_m * 100.0)
        m.epv = _u16(g.epv_m * 100.0)
        ground_cm_s = math.hypot(vn, ve) * 100.0
        m.vel = _u16(ground_cm_s)
        m.vn, m.ve, m.vd = _i16(vn * 100.0), _i16(ve * 100.0), _i16(vd * 100.0)
        # Course over ground is undefined when not moving (it would be the noise's direction).
        if ground_cm_s < 1.0:
            m.cog = _U16_UNKNOWN
        else:
            m.cog = round(math.atan2(ve, vn) * _RAD_TO_CDEG) % 36000
        return m
