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

SET_ATTITUDE_TARGET (MAVSDK's set_attitude, set_attitude_rate) is not flown: its refusal names it.
"""
from __future__ import annotations

import math

from quadcommon.frames import enu_to_ned, frd_level_to_ned, ned_to_enu, yaw_enu_to_ned, yaw_ned_to_enu
from flightstack import limits
from flightstack.inputs import VehicleState
from flightstack.mavlink.codec import mavlink
from flightstack.offboard import Setpoint

M = mavlink
LOCAL_FRAMES = {M.MAV_FRAME_LOCAL_NED: "LOCAL_NED", M.MAV_FRAME_LOCAL_OFFSET_NED: "LOCAL_OFFSET_NED",
                M.MAV_FRAME_BODY_NED: "BODY_NED", M.MAV_FRAME_BODY_OFFSET_NED: "BODY_OFFSET_NED"}
_BODY_VEL = {M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED}
_OFFSET_POS = {M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_OFFSET_NED}
ATTITUDE_TARGET_REFUSAL = ("SET_ATTITUDE_TARGET is not supported (attitude and thrust are not flown "
                           "offboard here): stream SET_POSITION_TARGET_LOCAL_NED")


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
