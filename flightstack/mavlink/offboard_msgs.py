"""Offboard messages to typed setpoints (flightstack/offboard.py's `Setpoint`, world ENU).

SET_POSITION_TARGET_LOCAL_NED in the frames PX4 accepts:

    MAV_FRAME_LOCAL_NED (1)          position, velocity and acceleration in local NED
    MAV_FRAME_LOCAL_OFFSET_NED (7)   position relative to where the vehicle is now; velocity
                                     and acceleration in local NED
    MAV_FRAME_BODY_NED (8)           position in local NED; velocity and acceleration forward,
                                     right, down relative to the vehicle's heading now
                                     (MAVSDK's set_velocity_body)
    MAV_FRAME_BODY_OFFSET_NED (9)    position relative to the vehicle, along its heading;
                                     velocity and acceleration along its heading

Yaw is a heading from north in every frame, the yaw rate clockwise-positive. The body frames
are the level frame that turns with the heading (frames.frd_level_to_ned), as PX4 reads them.
Masked fields are ignored; used ones must be finite and within flightstack.limits.

SET_ATTITUDE_TARGET (MAVSDK's set_attitude and set_attitude_rate): the quaternion (NED/FRD,
w-x-y-z) becomes ENU/FLU Euler angles, body rates FRD become FLU; thrust is PX4's normalised
collective, 0..1 of full thrust (flightstack/offboard.py). The attitude, the thrust and any rate
not masked out must be finite; the thrust in [0, 1], rates within MAX_BODY_RATE_RAD_S. A
setpoint must give an attitude or a body rate, and a thrust (THROTTLE_IGNORE is refused).
"""
from __future__ import annotations

import math

from quadcommon.frames import (enu_to_ned, frd_level_to_ned, ned_to_enu, quat_ned_frd_to_enu_flu, quat_to_euler,
                               yaw_enu_to_ned, yaw_ned_to_enu)
from flightstack import limits
from flightstack.inputs import VehicleState
from flightstack.mavlink.codec import mavlink
from flightstack.offboard import AttitudeSetpoint, Setpoint

M = mavlink
LOCAL_FRAMES = {M.MAV_FRAME_LOCAL_NED: "LOCAL_NED", M.MAV_FRAME_LOCAL_OFFSET_NED: "LOCAL_OFFSET_NED",
                M.MAV_FRAME_BODY_NED: "BODY_NED", M.MAV_FRAME_BODY_OFFSET_NED: "BODY_OFFSET_NED"}
_BODY_VEL = {M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED}
_OFFSET_POS = {M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_OFFSET_NED}
MAX_BODY_RATE_RAD_S = math.radians(360.0)
_RATE_BITS = (M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE, M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE,
              M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE)


def setpoint_from_message(m, state: VehicleState | None):
    """(Setpoint, None) from SET_POSITION_TARGET_LOCAL_NED, or (None, why). `state` is the
    vehicle's estimate now: offset and body frames are relative to it."""
    frame = m.coordinate_frame
    if frame not in LOCAL_FRAMES:
        return None, (f"frame {frame} not supported (use MAV_FRAME_LOCAL_NED, LOCAL_OFFSET_NED, "
                      "BODY_NED or BODY_OFFSET_NED)")
    mask = m.type_mask
    fields = {}
    groups = (("pos", 0x7, (m.x, m.y, m.z)), ("vel", 0x38, (m.vx, m.vy, m.vz)),
              ("acc", 0x1C0, (m.afx, m.afy, m.afz)))
    for name, bits, vals in groups:
        if mask & bits == bits:
            fields[name] = None
        elif mask & bits:
            return None, f"{name}: give all three axes or none (type_mask 0x{mask:x})"
        elif not all(math.isfinite(v) for v in vals):
            return None, f"{name} is not finite"
        else:
            fields[name] = vals
    if mask & 0x200:
        return None, "force setpoints are not supported"
    yaw = None if mask & 0x400 else m.yaw
    rate = None if mask & 0x800 else m.yaw_rate
    if yaw is not None and not math.isfinite(yaw) or rate is not None and not math.isfinite(rate):
        return None, "yaw is not finite"
    if fields["pos"] is None and fields["vel"] is None:
        return None, "a position or a velocity is required"
    relative = frame in _BODY_VEL or (frame in _OFFSET_POS and fields["pos"] is not None)
    if relative and state is None:
        return None, f"no state estimate yet for a setpoint in {LOCAL_FRAMES[frame]}"
    if relative:
        heading = yaw_enu_to_ned(state.att_rad[2])
        here = enu_to_ned(state.pos_enu_m)
    if fields["pos"] is not None and frame in _OFFSET_POS:
        d = fields["pos"]
        if frame == M.MAV_FRAME_BODY_OFFSET_NED:
            d = frd_level_to_ned(d, heading)
        fields["pos"] = (here[0] + d[0], here[1] + d[1], here[2] + d[2])
    if frame in _BODY_VEL:
        for name in ("vel", "acc"):
            if fields[name] is not None:
                fields[name] = frd_level_to_ned(fields[name], heading)
    enu = {k: (None if v is None else ned_to_enu(v)) for k, v in fields.items()}
    why = (enu["pos"] is not None and limits.local(enu["pos"])) or limits.motion(enu["vel"], enu["acc"], rate)
    if why:
        return None, why
    return Setpoint(enu["pos"], enu["vel"], enu["acc"],
                    None if yaw is None else yaw_ned_to_enu(yaw), None if rate is None else -rate), None


def attitude_setpoint_from_message(m, state: VehicleState | None):
    """(AttitudeSetpoint, None) from SET_ATTITUDE_TARGET, or (None, why)."""
    if state is None:
        return None, "no state estimate yet"
    mask = m.type_mask
    if mask & M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE:
        return None, "a thrust is required (THROTTLE_IGNORE is not supported)"
    thrust = m.thrust
    if not (math.isfinite(thrust) and 0.0 <= thrust <= 1.0):
        return None, f"thrust {thrust:g} is not in [0, 1]"
    att = None
    if not mask & M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
        q = tuple(m.q)
        n = math.sqrt(sum(c * c for c in q)) if all(math.isfinite(c) for c in q) else math.nan
        if not (0.9 < n < 1.1):
            return None, "the attitude quaternion is not a unit quaternion"
        att = quat_to_euler(quat_ned_frd_to_enu_flu(tuple(c / n for c in q)))
    frd = (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate)
    rates = []
    for bit, v in zip(_RATE_BITS, frd):
        if mask & bit:
            rates.append(None)
        elif not (math.isfinite(v) and abs(v) <= MAX_BODY_RATE_RAD_S):
            return None, f"body rate {v:g} rad/s is not finite or above {MAX_BODY_RATE_RAD_S:.2f} rad/s"
        else:
            rates.append(v)
    if att is None and all(r is None for r in rates):
        return None, "an attitude or a body rate is required"
    # FRD -> FLU: roll rate kept, pitch and yaw rates negated
    flu = (rates[0], None if rates[1] is None else -rates[1], None if rates[2] is None else -rates[2])
    return AttitudeSetpoint(att, flu, thrust, state.pos_enu_m, state.att_rad), None
