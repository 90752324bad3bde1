"""COMMAND_LONG / COMMAND_INT / SET_MODE -> flight core requests. Every command is answered:
known ones with the core's verdict, unknown ones with UNSUPPORTED.

MAVSDK sends NaN for unused parameters and MAVProxy sends 0: both mean "not given" here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from quadcommon.frames import yaw_ned_to_enu
from flightstack import limits
from flightstack.events import ACCEPTED, Reply, Result
from flightstack.mavlink.codec import mavlink
from flightstack.modes import Mode, describe_px4, mode_from_px4
from flightstack.navigator import SpeedKind
from flightstack.orbit import OrbitRequest

M = mavlink
GLOBAL_FRAMES = {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                 M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
RELATIVE_FRAMES = {M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}
INT32_MAX_DEG = 2147483647 * 1e-7      # COMMAND_INT's "not given" for x and y, after from_int


@dataclass
class Command:
    """A command after decoding: seven parameters, with COMMAND_INT's x/y already in degrees."""
    command: int
    params: list
    frame: int | None            # COMMAND_INT's frame, None for COMMAND_LONG
    source: tuple[int, int]      # requester's (system, component)


def given(v) -> bool:
    return v is not None and math.isfinite(v)


def from_long(m) -> Command:
    return Command(m.command, [m.param1, m.param2, m.param3, m.param4, m.param5, m.param6, m.param7],
                   None, (m.get_srcSystem(), m.get_srcComponent()))


def from_int(m) -> Command:
    glob = m.frame in GLOBAL_FRAMES
    x = m.x * 1e-7 if glob else float(m.x)
    y = m.y * 1e-7 if glob else float(m.y)
    return Command(m.command, [m.param1, m.param2, m.param3, m.param4, x, y, m.z], m.frame,
                   (m.get_srcSystem(), m.get_srcComponent()))


class CommandHandler:
    """Executes commands against the vehicle (`gcs` is the GcsServer: core, telemetry, links)."""

    def __init__(self, gcs):
        self.gcs = gcs

    @property
    def core(self):
        return self.gcs.core

    def _t(self) -> float:
        return self.core.time_us * 1e-6

    def handle(self, c: Command, link, addr) -> Reply:
        fn = getattr(self, f"cmd_{c.command}", None)
        if fn is None:
            return Reply(Result.UNSUPPORTED, "")
        return fn(c, link, addr)

    # -- arming and modes ----------------------------------------------------------------
    def cmd_400(self, c, link, addr):          # MAV_CMD_COMPONENT_ARM_DISARM
        p1, p2 = c.params[0], c.params[1]
        if not given(p1) or round(p1) not in (0, 1):
            return Reply(Result.DENIED, "Arm/disarm: param1 must be 1 (arm) or 0 (disarm)")
        force = given(p2) and round(p2) == 21196
        cmd = self.core.commander
        if round(p1) == 1:
            return cmd.arm(self._t(), self.core.state, self.core.readiness(), force=force)
        return cmd.disarm(self._t(), force=force)

    def set_mode(self, main: int, sub: int) -> Reply:
        mode = mode_from_px4(main, sub)
        if mode is None:
            return Reply(Result.DENIED, f"Mode {describe_px4(main, sub)} is not supported "
                                        "(no manual control in this SITL)")
        return self.core.commander.set_mode(self._t(), self.core.state, mode)

    def cmd_176(self, c, link, addr):          # MAV_CMD_DO_SET_MODE
        base, main, sub = c.params[0], c.params[1], c.params[2]
        if not (given(base) and given(main)):
            return Reply(Result.DENIED, "Set mode: param1 (base mode) and param2 (main mode) are required")
        if not int(base) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return Reply(Result.DENIED, "Set mode: only custom (PX4) modes are supported")
        return self.set_mode(int(main), int(sub) if given(sub) else 0)

    def cmd_22(self, c, link, addr):           # MAV_CMD_NAV_TAKEOFF
        alt = self.takeoff_altitude(c.params[6], c.frame)
        return self.core.commander.takeoff(self._t(), self.core.state, alt)

    def takeoff_altitude(self, p7, frame) -> float:
        """Metres above home. NaN or 0: MIS_TAKEOFF_ALT. PX4 and QGC give param7 as AMSL;
        MAVProxy and many scripts give it relative to home: a value below the home's AMSL
        altitude is read as relative, and COMMAND_INT's frame decides when it says."""
        if not given(p7) or p7 == 0.0:
            return self.core.params.get("MIS_TAKEOFF_ALT")
        home_amsl = self.gcs.home_amsl()
        if frame in RELATIVE_FRAMES:
            return p7
        if frame in GLOBAL_FRAMES or p7 >= home_amsl:
            return p7 - home_amsl
        return p7

    def cmd_21(self, c, link, addr):           # MAV_CMD_NAV_LAND
        return self.core.commander.set_mode(self._t(), self.core.state, Mode.LAND)

    def cmd_20(self, c, link, addr):           # MAV_CMD_NAV_RETURN_TO_LAUNCH
        return self.core.commander.set_mode(self._t(), self.core.state, Mode.RTL)

    def cmd_192(self, c, link, addr):          # MAV_CMD_DO_REPOSITION
        p = c.params
        st = self.core.state
        if st is None:
            return Reply(Result.TEMPORARILY_REJECTED, "Reposition rejected: no state estimate")
        if not (given(p[4]) and given(p[5])):
            return Reply(Result.DENIED, "Reposition: latitude and longitude are required")
        if not (-90.0 <= p[4] <= 90.0 and -180.0 <= p[5] <= 180.0):
            return Reply(Result.DENIED, "Reposition: latitude/longitude out of range")
        alt = p[6]
        if given(alt):
            if c.frame in RELATIVE_FRAMES:
                alt = alt + self.gcs.home_amsl()
        else:
            alt = self.core.geo_home.alt_m + st.pos_enu_m[2]
        why = limits.geodetic(p[4], p[5], alt, self.core.geo_home)
        if why:
            return Reply(Result.DENIED, f"Reposition denied: {why}")
        target = self.gcs.local_enu(p[4], p[5], alt)
        yaw = None
        if given(p[3]):
            yaw = yaw_ned_to_enu(math.radians(p[3]))
        return self.core.commander.reposition(self._t(), st, target, yaw)

    def cmd_179(self, c, link, addr):          # MAV_CMD_DO_SET_HOME
        st = self.core.state
        if st is None:
            return Reply(Result.TEMPORARILY_REJECTED, "Set home: no state estimate")
        if given(c.params[0]) and round(c.params[0]) == 1:
            self.core.commander.set_home(st.pos_enu_m)
            return ACCEPTED
        p = c.params
        if not (given(p[4]) and given(p[5]) and given(p[6])):
            return Reply(Result.DENIED, "Set home: latitude, longitude and altitude are required")
        why = limits.geodetic(p[4], p[5], p[6], self.core.geo_home)
        if why:
            return Reply(Result.DENIED, f"Set home denied: {why}")
        self.core.commander.set_home(self.gcs.local_enu(p[4], p[5], p[6]))
        return ACCEPTED

    def cmd_178(self, c, link, addr):          # MAV_CMD_DO_CHANGE_SPEED
        kind, v = c.params[0], c.params[1]
        if not given(kind) or kind not in (0.0, 1.0, 2.0, 3.0):
            return Reply(Result.DENIED, "Change speed: param1 (speed type) must be 0 airspeed, 1 ground "
                                        "speed, 2 climb or 3 descent")
        if not given(v):
            return Reply(Result.DENIED, "Change speed: param2 (speed, m/s) is required")
        if v == -1.0:                          # no change (param3, the throttle, has no meaning here)
            return ACCEPTED
        return self.core.commander.change_speed(self._t(), SpeedKind(int(kind)), None if v == -2.0 else v)

    def cmd_34(self, c, link, addr):           # MAV_CMD_DO_ORBIT
        p = c.params
        st = self.core.state
        if st is None:
            return Reply(Result.TEMPORARILY_REJECTED, "Orbit rejected: no state estimate")
        if c.frame is not None and c.frame not in GLOBAL_FRAMES:
            return Reply(Result.DENIED, f"Orbit: frame {c.frame} is not supported (use a global frame)")

        def opt(v):                            # NaN and 0 (MAVProxy) mean "not given"
            return v if given(v) and v != 0.0 else None

        def coord(v):                          # NaN and INT32_MAX (COMMAND_INT) mean "not given"
            return v if given(v) and abs(v - INT32_MAX_DEG) > 1e-6 else None

        lat, lon, alt = coord(p[4]), coord(p[5]), opt(p[6])
        if lat == 0.0 and lon == 0.0:          # MAVProxy's zeros
            lat = lon = None
        if (lat is None) != (lon is None):
            return Reply(Result.DENIED, "Orbit: give the centre's latitude and longitude, or neither")
        if lat is not None and not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return Reply(Result.DENIED, "Orbit: centre latitude/longitude out of range")
        if alt is not None and c.frame in RELATIVE_FRAMES and alt < self.gcs.home_amsl():
            # relative to home, as the frame says; at or above the home's AMSL altitude it is
            # AMSL: MAVSDK's do_orbit sends an AMSL altitude in MAV_FRAME_GLOBAL_RELATIVE_ALT,
            # which PX4 reads as AMSL whatever the frame
            alt += self.gcs.home_amsl()
        z = None if alt is None else alt - self.core.geo_home.alt_m
        centre = None
        if lat is not None:
            centre = self.gcs.local_enu(lat, lon, self.core.geo_home.alt_m)[0:2]
        yaw = p[2]
        if given(yaw) and yaw != int(yaw):
            return Reply(Result.DENIED, f"Orbit: param3 (yaw behaviour) must be a whole number, got {yaw:g}")
        req = OrbitRequest(opt(p[0]), opt(p[1]), int(yaw) if given(yaw) else None,
                           p[3] if given(p[3]) else None, centre, z)
        return self.core.commander.orbit(self._t(), st, req)

    # -- missions --------------------------------------------------------------------------
    def cmd_300(self, c, link, addr):          # MAV_CMD_MISSION_START
        return self.core.mission_start(c.params[0])

    def cmd_224(self, c, link, addr):          # MAV_CMD_DO_SET_MISSION_CURRENT
        return self.core.mission_set_current(c.params[0])

    # -- messages and capabilities --------------------------------------------------------
    def cmd_512(self, c, link, addr):          # MAV_CMD_REQUEST_MESSAGE
        if not given(c.params[0]):
            return Reply(Result.DENIED, "Request message: param1 (message id) is required")
        return self.gcs.request_message(int(c.params[0]), link, addr)

    def cmd_520(self, c, link, addr):          # MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
        return self.gcs.request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, link, addr)

    def cmd_519(self, c, link, addr):          # MAV_CMD_REQUEST_PROTOCOL_VERSION
        # pymavlink 2.4.50's dialects do not define PROTOCOL_VERSION (#300), and we do not
        # hand-encode MAVLink: refuse at once, as for any message we cannot send.
        return Reply(Result.UNSUPPORTED, "")

    def cmd_410(self, c, link, addr):          # MAV_CMD_GET_HOME_POSITION
        return self.gcs.request_message(M.MAVLINK_MSG_ID_HOME_POSITION, link, addr)

    def cmd_511(self, c, link, addr):          # MAV_CMD_SET_MESSAGE_INTERVAL
        if not (given(c.params[0]) and given(c.params[1])):
            return Reply(Result.DENIED, "Message interval: param1 (id) and param2 (us) are required")
        return self.gcs.set_interval(link, int(c.params[0]), c.params[1])

    def cmd_420(self, c, link, addr):          # MAV_CMD_INJECT_FAILURE
        p = c.params
        if not (given(p[0]) and given(p[1])):
            return Reply(Result.DENIED, "Inject failure: param1 (unit) and param2 (type) are required")
        instance = int(p[2]) if given(p[2]) and 0 <= p[2] <= 255 else 0
        return self.core.inject_failure(int(p[0]), int(p[1]), instance)

    def cmd_245(self, c, link, addr):          # MAV_CMD_PREFLIGHT_STORAGE
        if not given(c.params[0]):
            return Reply(Result.DENIED, "Preflight storage: param1 is required")
        return self.gcs.param_storage(int(round(c.params[0])))
