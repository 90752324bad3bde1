"""The bounds of every place and motion a ground station may command, checked where the value
enters (commands, mission items, offboard setpoints), so that nothing accepted can later drive
the vehicle somewhere absurd or fail to fit the MAVLink field it is reported in. PX4 refuses
out-of-range commands the same way.

A red-team test found DO_SET_HOME at 2.2e6 m accepted (the next HOME_POSITION could not be
encoded into its int32 millimetres, and the process died) and DO_REPOSITION at 1e30 m climbing
towards it. The limits:

- latitude in [-90, 90] deg, longitude in [-180, 180] deg;
- altitude AMSL in [ALT_AMSL_MIN_M, ALT_AMSL_MAX_M];
- a target in local ENU within MAX_LOCAL_M of the local origin on each axis: the plant stops
  the simulation at 10 km (sitl.plant POSITION_LIMIT_M), and a target near that edge leaves no
  room for overshoot;
- offboard velocity and acceleration per axis, and yaw rate, within MAX_SPEED_M_S,
  MAX_ACCEL_M_S2 and MAX_YAW_RATE_RAD_S.

Pure: values in, a reason (or None) out.
"""
from __future__ import annotations

import math

from quadcommon import mission as mi
from quadcommon.frames import ned_to_enu
from quadcommon.geodesy import Home

ALT_AMSL_MIN_M = -1_000.0
ALT_AMSL_MAX_M = 20_000.0
MAX_LOCAL_M = 9_000.0
MAX_SPEED_M_S = 50.0
MAX_ACCEL_M_S2 = 50.0
MAX_YAW_RATE_RAD_S = 20.0


def lat_lon(lat: float, lon: float) -> str | None:
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        return f"latitude {lat:g} is not in [-90, 90] deg"
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        return f"longitude {lon:g} is not in [-180, 180] deg"
    return None


def altitude_amsl(alt_m: float) -> str | None:
    if not (math.isfinite(alt_m) and ALT_AMSL_MIN_M <= alt_m <= ALT_AMSL_MAX_M):
        return f"altitude {alt_m:g} m AMSL is not in [{ALT_AMSL_MIN_M:g}, {ALT_AMSL_MAX_M:g}] m"
    return None


def local(pos_enu_m) -> str | None:
    """A target in local ENU (m from the local origin)."""
    if not all(math.isfinite(v) and abs(v) <= MAX_LOCAL_M for v in pos_enu_m):
        shown = ", ".join(f"{v:.6g}" for v in pos_enu_m)
        return f"target ({shown}) m is more than {MAX_LOCAL_M / 1000:g} km from the origin"
    return None


def geodetic(lat: float, lon: float, alt_amsl_m: float, geo_home: Home) -> str | None:
    """A place given as latitude, longitude and AMSL altitude; also checks that it falls in the
    local box."""
    why = lat_lon(lat, lon) or altitude_amsl(alt_amsl_m)
    if why:
        return why
    return local(ned_to_enu(geo_home.to_local(lat, lon, alt_amsl_m)))


def motion(vel, acc, yaw_rate) -> str | None:
    """An offboard setpoint's velocity and acceleration (per axis) and yaw rate; None = unused."""
    if vel is not None and not all(abs(v) <= MAX_SPEED_M_S for v in vel):
        return f"velocity beyond {MAX_SPEED_M_S:g} m/s"
    if acc is not None and not all(abs(v) <= MAX_ACCEL_M_S2 for v in acc):
        return f"acceleration beyond {MAX_ACCEL_M_S2:g} m/s^2"
    if yaw_rate is not None and not abs(yaw_rate) <= MAX_YAW_RATE_RAD_S:
        return f"yaw rate beyond {MAX_YAW_RATE_RAD_S:g} rad/s"
    return None


def mission_item(item: mi.MissionItem, geo_home: Home, home_up_m: float = 0.0) -> tuple[str, str] | None:
    """Whether a mission item (already passed by quadcommon.mission.check_item) places the
    vehicle inside the local box, as (MAV_MISSION_RESULT name, reason), or None. `home_up_m`
    is the home's height above the local origin (relative-altitude frames)."""
    if item.command not in mi.NAV_COMMANDS or item.command == mi.NAV_RETURN_TO_LAUNCH:
        return None
    x, y, z = item.x, item.y, item.z
    if item.frame == mi.FRAME_LOCAL_NED:
        pos = ned_to_enu((x, y, z))
    elif math.isnan(x) or math.isnan(y):
        return None                                  # land where it is
    else:
        alt = z + geo_home.alt_m + home_up_m if item.frame in mi.RELATIVE_ALT_FRAMES else z
        if math.isnan(alt):
            return None
        why = altitude_amsl(alt)
        if why:
            return "INVALID_PARAM7", why
        pos = ned_to_enu(geo_home.to_local(x, y, alt))
    if not all(math.isfinite(v) for v in pos):
        return None if math.isnan(pos[2]) and item.command == mi.NAV_LAND else ("INVALID_PARAM7", "not finite")
    for k, (v, code) in enumerate(zip(pos, ("INVALID_PARAM6_Y", "INVALID_PARAM5_X", "INVALID_PARAM7"))):
        if abs(v) > MAX_LOCAL_M:
            what = ("east", "north", "up")[k]
            return code, f"{what} {v:.6g} m is more than {MAX_LOCAL_M / 1000:g} km from the origin"
    return None
