"""Flight-controller side of the sim link (docs/sim-link.md): HIL messages <-> typed values."""
from __future__ import annotations

from typing import NamedTuple

from flightstack.inputs import GpsFix, TruthSample
from flightstack.mavlink.codec import Codec, mavlink

HIL_SENSOR_ID = mavlink.MAVLINK_MSG_ID_HIL_SENSOR
HSQ_ID = mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION
LPN_ID = mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED
CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
LOCKSTEP_FLAG = 1


class SensorTick(NamedTuple):
    """A HIL_SENSOR arrived: simulated time advanced to time_us (the tick trigger)."""
    time_us: int


class SimAck(NamedTuple):
    command: int
    result: int


class SimLinkCodec:
    def __init__(self):
        self.codec = Codec()
        self._zeros12 = [0.0] * 12

    def hello(self, period_us: int) -> bytes:
        """HEARTBEAT + SET_MESSAGE_INTERVAL(HIL_SENSOR, period): starts the plant's lockstep."""
        c = self.codec
        hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                               CUSTOM, 0, mavlink.MAV_STATE_STANDBY, 3)
        cmd = mavlink.MAVLink_command_long_message(1, 51, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                   HIL_SENSOR_ID, float(period_us), 0, 0, 0, 0, 0)
        return c.encode(hb) + c.encode(cmd)

    def actuators(self, time_us: int, controls, armed: bool) -> bytes:
        msg = mavlink.MAVLink_hil_actuator_controls_message(
            time_us, list(controls) + self._zeros12, CUSTOM | (ARMED if armed else 0), LOCKSTEP_FLAG)
        return self.codec.encode(msg)

    def decode(self, data: bytes) -> list:
        """Typed values, in datagram order. The tick's time comes from HIL_STATE_QUATERNION,
        which the plant sends in the same datagram just before HIL_SENSOR, so HIL_SENSOR itself
        is decoded only when it arrives alone (the truth estimator does not use the IMU)."""
        codec = self.codec
        frames = codec.frames(data)
        if not frames and data:
            return self._decode_slow(data)
        out = []
        quat = None
        for msg_id, frame in frames:
            if msg_id == HIL_SENSOR_ID:
                if quat is not None:
                    out.append(SensorTick(int(quat.time_usec)))
                else:
                    m = codec.decode_frame(frame)
                    if m is not None:
                        out.append(SensorTick(int(m.time_usec)))
                continue
            m = codec.decode_frame(frame)
            if m is None:
                continue
            if msg_id == HSQ_ID:
                quat = m
            elif msg_id == LPN_ID and quat is not None:
                out.append(_truth(quat, m))
            else:
                self._other(m, out)
        return out

    def _decode_slow(self, data: bytes) -> list:
        out = []
        quat = None
        for m in self.codec.decode(data):
            t = m.get_type()
            if t == "HIL_SENSOR":
                out.append(SensorTick(int(m.time_usec)))
            elif t == "HIL_STATE_QUATERNION":
                quat = m
            elif t == "LOCAL_POSITION_NED" and quat is not None:
                out.append(_truth(quat, m))
            else:
                self._other(m, out)
        return out

    @staticmethod
    def _other(m, out: list) -> None:
        t = m.get_type()
        if t == "HIL_GPS":
            vel = (m.vn * 0.01, m.ve * 0.01, m.vd * 0.01)
            out.append(GpsFix(int(m.time_usec), int(m.fix_type), m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3,
                              vel, m.eph * 0.01, m.epv * 0.01, int(m.satellites_visible)))
        elif t == "COMMAND_ACK":
            out.append(SimAck(int(m.command), int(m.result)))


def _truth(quat, lpn) -> TruthSample:
    """Ground truth from a HIL_STATE_QUATERNION (attitude, rates) and the LOCAL_POSITION_NED
    sent with it (position, velocity)."""
    return TruthSample(int(quat.time_usec), tuple(quat.attitude_quaternion),
                       (quat.rollspeed, quat.pitchspeed, quat.yawspeed),
                       (lpn.x, lpn.y, lpn.z), (lpn.vx, lpn.vy, lpn.vz))
