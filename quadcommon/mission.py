"""Mission items as both sides of the mission protocol see them (MAVLink MISSION_ITEM_INT
semantics, without pymavlink), and the mission plans that files describe.

Frames and units follow MAVLink: x/y are degrees in global frames and metres (north, east) in
MAV_FRAME_LOCAL_NED; z is metres AMSL (GLOBAL), above home (GLOBAL_RELATIVE_ALT) or down
(LOCAL_NED). param1 = hold time (s), param2 = acceptance radius (m), param4 = yaw (deg, NED
heading), as the spec defines them for NAV_WAYPOINT.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

# MAV_CMD
NAV_WAYPOINT = 16
NAV_LOITER_TIME = 19
NAV_RETURN_TO_LAUNCH = 20
NAV_LAND = 21
NAV_TAKEOFF = 22
DO_CHANGE_SPEED = 178
SUPPORTED_COMMANDS = {NAV_WAYPOINT: "NAV_WAYPOINT", NAV_LOITER_TIME: "NAV_LOITER_TIME",
                      NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH", NAV_LAND: "NAV_LAND",
                      NAV_TAKEOFF: "NAV_TAKEOFF", DO_CHANGE_SPEED: "DO_CHANGE_SPEED"}
NAV_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_LAND, NAV_TAKEOFF}

# MAV_FRAME
FRAME_GLOBAL = 0
FRAME_LOCAL_NED = 1
FRAME_MISSION = 2
FRAME_GLOBAL_RELATIVE_ALT = 3
FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
GLOBAL_FRAMES = {FRAME_GLOBAL, FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT}
RELATIVE_ALT_FRAMES = {FRAME_GLOBAL_RELATIVE_ALT, FRAME_GLOBAL_RELATIVE_ALT_INT}
POSITION_FRAMES = GLOBAL_FRAMES | {FRAME_LOCAL_NED}

FLOAT32_MAX = 3.4028234663852886e38
MAX_ITEMS = 2000              # items a mission holds: the vehicle's limit, for uploads and files alike

# MIS_TRAJ: how items become the reference the controller tracks
TRAJECTORIES = {"waypoints": 0, "timed-step": 1, "timed-spline": 2}


@dataclass(frozen=True)
class MissionItem:
    command: int
    frame: int
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = math.nan
    x: float = 0.0
    y: float = 0.0
    z: float = 0.0
    autocontinue: bool = True


@dataclass(frozen=True)
class MissionPlan:
    """A mission as a file describes it: items plus how to fly them."""
    items: tuple[MissionItem, ...]
    trajectory: str = "waypoints"                  # a TRAJECTORIES key
    name: str = ""
    source: str = ""                               # the file it came from
    params: dict = field(default_factory=dict)     # parameters to set before upload
    has_disturbance: bool = False                  # the file names a disturbance for the plant
    sensors: str | None = None                     # a sensor profile for the plant (its name or file)
    failures: tuple = ()                           # quadcommon.failures.Scheduled, for the plant
    home: tuple[float, float, float] | None = None # plannedHomePosition (lat, lon, alt AMSL), if given

    @property
    def mis_traj(self) -> int:
        return TRAJECTORIES[self.trajectory]


def check_item(item: MissionItem) -> tuple[str, str] | None:
    """Why the vehicle cannot fly an item, as (MAV_MISSION_RESULT name, reason), or None.
    The names are MAV_MISSION_RESULT enum names without the prefix."""
    if item.command not in SUPPORTED_COMMANDS:
        return "UNSUPPORTED", f"command {item.command} is not supported"
    for k, v in enumerate((item.param1, item.param2, item.param3, item.param4), start=1):
        # what a download sends back must fit MISSION_ITEM_INT's float fields (a .plan can say 1e300)
        if not (math.isnan(v) or abs(v) <= FLOAT32_MAX):
            return f"INVALID_PARAM{k}", f"param{k} must be NaN or a number that fits a 32-bit float"
    if item.command == DO_CHANGE_SPEED:
        if not (math.isfinite(item.param2) and 0.0 < item.param2 <= 30.0):
            return "INVALID_PARAM2", "DO_CHANGE_SPEED: param2 (speed) must be in (0, 30] m/s"
        return None
    if item.command == NAV_RETURN_TO_LAUNCH:
        return None
    if item.frame not in POSITION_FRAMES:
        return "UNSUPPORTED_FRAME", f"frame {item.frame} is not supported for {SUPPORTED_COMMANDS[item.command]}"
    if item.command in (NAV_WAYPOINT, NAV_LOITER_TIME):
        if not (math.isfinite(item.param1) and 0.0 <= item.param1 <= 3600.0):
            return "INVALID_PARAM1", "param1 (hold time) must be in [0, 3600] s"
        if not (math.isfinite(item.param2) and 0.0 <= item.param2 <= 1000.0):
            return "INVALID_PARAM2", "param2 (acceptance radius) must be in [0, 1000] m"
    if not (math.isnan(item.param4) or (math.isfinite(item.param4) and -360.0 <= item.param4 <= 360.0)):
        return "INVALID_PARAM4", "param4 (yaw) must be NaN or in [-360, 360] deg"
    land_here = item.command == NAV_LAND
    if item.frame in GLOBAL_FRAMES:
        if not (math.isfinite(item.x) and -90.0 <= item.x <= 90.0):
            if not (land_here and math.isnan(item.x)):
                return "INVALID_PARAM5_X", "latitude must be a finite number in [-90, 90]"
        if not (math.isfinite(item.y) and -180.0 <= item.y <= 180.0):
            if not (land_here and math.isnan(item.y)):
                return "INVALID_PARAM6_Y", "longitude must be a finite number in [-180, 180]"
    else:
        if not (math.isfinite(item.x) and abs(item.x) <= 1e5):
            return "INVALID_PARAM5_X", "x must be a finite number of metres"
        if not (math.isfinite(item.y) and abs(item.y) <= 1e5):
            return "INVALID_PARAM6_Y", "y must be a finite number of metres"
    if not (math.isfinite(item.z) and abs(item.z) <= 1e5):
        if not (land_here and math.isnan(item.z)):
            return "INVALID_PARAM7", "altitude must be a finite number of metres"
    return None
