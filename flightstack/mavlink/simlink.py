"""Flight-controller side of the sim link (docs/sim-link.md): HIL messages <-> typed values.

Frames are packed and parsed by `quadcommon.fastmav` (derived from pymavlink); whatever its fast
path does not take is parsed by the pymavlink endpoint of `self.codec`.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from flightstack.inputs import GpsFix, ImuSample, TruthSample
from flightstack.mavlink.codec import AUTOPILOT_COMPONENT, SYSTEM_ID, Codec, mavlink
from quadcommon.fastmav import FastDecoder, FastEncoder, Frame, Truncated, frame_of

HIL_SENSOR_ID = mavlink.MAVLINK_MSG_ID_HIL_SENSOR
HIL_GPS_ID = mavlink.MAVLINK_MSG_ID_HIL_GPS
HSQ_ID = mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
LPN_ID = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
COMMAND_ACK_ID = mavlink.MAVLINK_MSG_ID_COMMAND_ACK
HEARTBEAT_ID = mavlink.MAVLINK_MSG_ID_HEARTBEAT
COMMAND_LONG_ID = mavlink.MAVLINK_MSG_ID_COMMAND_LONG
ACTUATORS_ID = mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
LOCKSTEP_FLAG = 1
PLANT_COMPONENT = 51                    # the plant's side of a vehicle (its system id: instance i's is i + 1)
U16_UNKNOWN = 65535
_new_tuple = tuple.__new__


class SensorTick(NamedTuple):
    """A HIL_SENSOR arrived: simulated time advanced to time_us (the tick trigger), with the
    IMU, magnetometer and barometer sample it carries."""
    time_us: int
    imu: ImuSample


class SimAck(NamedTuple):
    command: int
    result: int
    reason: int = 0                     # result_param2 of a DENIED handshake (docs/sim-link.md)


DENIED_PERIOD = 1                       # the plant's reasons for a DENIED handshake
DENIED_SYSTEM_ID = 2


class SimLinkCodec:
    def __init__(self, system_id: int = SYSTEM_ID):
        self.codec = Codec(system_id)   # the fallback's pymavlink endpoint; counts bad frames
        self._out = FastEncoder(system_id, AUTOPILOT_COMPONENT, (HEARTBEAT_ID, COMMAND_LONG_ID, ACTUATORS_ID))
        self._plant_system = system_id  # commands to the plant name our own vehicle (it checks no target)
        self._in = FastDecoder((HIL_SENSOR_ID, HIL_GPS_ID, HSQ_ID, LPN_ID, COMMAND_ACK_ID), self.codec.mav)
        self._zeros12 = (0.0,) * 12

    def hello(self, period_us: int, truth: bool = False) -> bytes:
        """HEARTBEAT + SET_MESSAGE_INTERVAL(HIL_SENSOR, period): starts the plant's lockstep;
        with `truth`, SET_MESSAGE_INTERVAL(HIL_STATE_QUATERNION, period) too: ground truth in
        every step, for the `truth` estimator."""
        encode = self._out.encode
        # type, autopilot, base_mode, custom_mode, system_status, mavlink_version
        hb = encode(HEARTBEAT_ID, (mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, CUSTOM, 0,
                                   mavlink.MAV_STATE_STANDBY, 3))
        out = hb + self._command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, HIL_SENSOR_ID, float(period_us))
        if truth:
            out += self._command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, HSQ_ID, float(period_us))
        return out

    def _command(self, command: int, *params: float) -> bytes:
        p = (list(params) + [0.0] * 7)[:7]
        # target_system, target_component, command, confirmation, param1..param7
        return self._out.encode(COMMAND_LONG_ID, (self._plant_system, PLANT_COMPONENT, command, 0, *p))

    def inject_failure(self, unit: int, kind: int, instance: int) -> bytes:
        """MAV_CMD_INJECT_FAILURE for the plant, which applies it to its sensors or motors."""
        return self._command(mavlink.MAV_CMD_INJECT_FAILURE, float(unit), float(kind), float(instance))

    def actuators(self, time_us: int, controls, armed: bool) -> bytes:
        # time_usec, controls[16], mode, flags
        return self._out.encode(ACTUATORS_ID, (time_us, (*controls, *self._zeros12),
                                               CUSTOM | (ARMED if armed else 0), LOCKSTEP_FLAG))

    def decode(self, data: bytes) -> list:
        """Typed values, in datagram order. Ground truth is one TruthSample from a
        HIL_STATE_QUATERNION and the LOCAL_POSITION_NED after it in the same datagram."""
        out = []
        quat = None
        for item in self._in.decode(data):
            if type(item) is not Frame:
                if type(item) is Truncated:
                    continue            # a partial frame: dropped, as it always was
                if item.get_msgId() == mavlink.MAVLINK_MSG_ID_BAD_DATA:
                    self.codec.bad_frames += 1
                    continue
                item = frame_of(item)   # pymavlink's: signed, or MAVLink 1, or another message
            msg_id, m = item.msg_id, item.fields
            if msg_id == HIL_SENSOR_ID:
                # (tuple.__new__: the named tuples without their generated Python __new__, as
                # fastmav fills `m`; 0.2 us each, every tick)
                out.append(_new_tuple(SensorTick, (m.time_usec, _new_tuple(ImuSample, (
                    m.time_usec, (m.xacc, m.yacc, m.zacc), (m.xgyro, m.ygyro, m.zgyro), (m.xmag, m.ymag, m.zmag),
                    m.abs_pressure, m.pressure_alt, m.temperature, m.fields_updated)))))
            elif msg_id == HSQ_ID:
                quat = m
            elif msg_id == LPN_ID:
                if quat is not None:
                    out.append(_truth(quat, m))
            elif msg_id == HIL_GPS_ID:
                vel = (m.vn * 0.01, m.ve * 0.01, m.vd * 0.01)
                # eph/epv 65535: unknown
                eph = math.nan if m.eph == U16_UNKNOWN else m.eph * 0.01
                epv = math.nan if m.epv == U16_UNKNOWN else m.epv * 0.01
                out.append(GpsFix(m.time_usec, m.fix_type, m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3,
                                  vel, eph, epv, m.satellites_visible))
            elif msg_id == COMMAND_ACK_ID:
                out.append(SimAck(m.command, m.result, m.result_param2))
        return out


def _truth(quat, lpn) -> TruthSample:
    """Ground truth from a HIL_STATE_QUATERNION (attitude, rates) and the LOCAL_POSITION_NED
    sent with it (position, velocity)."""
    return TruthSample(quat.time_usec, tuple(quat.attitude_quaternion),
                       (quat.rollspeed, quat.pitchspeed, quat.yawspeed),
                       (lpn.x, lpn.y, lpn.z), (lpn.vx, lpn.vy, lpn.vz))
