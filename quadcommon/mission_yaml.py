"""YAML setpoint missions (the format is described in quadcommon/missionfile.py)."""
from __future__ import annotations

import math
from typing import NamedTuple

from quadcommon.config import Section, load_text
from quadcommon.failures import load_schedule
from quadcommon.frames import enu_to_ned, yaw_enu_to_ned
from quadcommon.mission import (
    DO_CHANGE_SPEED, FRAME_GLOBAL_RELATIVE_ALT, FRAME_LOCAL_NED, FRAME_MISSION, NAV_COMMANDS,
    NAV_LAND, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF, NAV_WAYPOINT,
    MAX_ITEMS, TRAJECTORIES, MissionItem, MissionPlan, check_item)
from quadcommon.missionfields import MAX_COORD_M, check_length, item_error, lat_lon_alt

START_PARAM = "MIS_START_T"   # s of simulated time before which a timed sequence does not start
_TOP_KEYS = ("name", "description", "trajectory", "frame", "home", "start_at_s", "params", "sensors", "failures",
             "disturbance", "takeoff_alt_m", "default_yaw_deg", "items")
_ITEM_KEYS = {
    "waypoint": ("type", "pos", "hold_s", "accept_m", "yaw_deg"),
    # NAV_LOITER_TIME's param2 is "heading required", not an acceptance radius: no accept_m.
    "loiter": ("type", "pos", "hold_s", "yaw_deg"),
    "takeoff": ("type", "pos", "alt_m", "yaw_deg"),
    "land": ("type", "pos", "yaw_deg"),
    "rtl": ("type",),
    "speed": ("type", "speed_m_s"),
}
_ALL_ITEM_KEYS = tuple(dict.fromkeys(k for keys in _ITEM_KEYS.values() for k in keys))
_PARAM_NAME_MAX = 16


class _Where(NamedTuple):
    """Where the vehicle is, horizontally, when an item begins, in the item frame's x and y
    (local: north, east m; global: lat, lon deg, NaN if unknown)."""
    x: float
    y: float


def load_yaml(text: str, source: str) -> MissionPlan:
    root = load_text(text, source)
    root.allow_only(*_TOP_KEYS)
    name = root.string("name")
    root.string("description", "")      # for people reading the file; checked, not kept
    trajectory = root.string("trajectory", "waypoints", choices=TRAJECTORIES)
    is_global = root.string("frame", "local", choices=("local", "global")) == "global"
    timed = trajectory != "waypoints"

    start_at_s = 0.0
    if root.has("start_at_s"):
        if not timed:
            raise root.error("start_at_s", "only timed-step and timed-spline missions have a start time")
        start_at_s = root.number("start_at_s", lo=0.0, hi=1e6)

    home = None
    if root.has("home"):
        if not is_global:
            raise root.error("home", "only a global mission takes a home; local positions are "
                                     "metres from the vehicle's home")
        home = lat_lon_alt(root, "home", "[lat deg, lon deg, alt m AMSL]")
    if not is_global:
        home_xy = _Where(0.0, 0.0)               # local positions are metres from home
    elif home is not None:
        home_xy = _Where(home[0], home[1])
    else:
        home_xy = _Where(math.nan, math.nan)     # unknown: only items with pos can be placed
    here = home_xy

    default_yaw = root.number("default_yaw_deg", lo=-360.0, hi=360.0) \
        if root.has("default_yaw_deg") else None
    frame = FRAME_GLOBAL_RELATIVE_ALT if is_global else FRAME_LOCAL_NED

    items: list[MissionItem] = []
    if root.has("takeoff_alt_m"):
        alt = root.number("takeoff_alt_m", lo=0.0, lo_open=True, hi=1e4)
        if math.isnan(here.x):
            raise root.error("takeoff_alt_m", "a global takeoff needs a position: give home "
                                              "[lat, lon, alt_amsl] or a takeoff item with pos")
        items.append(MissionItem(NAV_TAKEOFF, frame, param4=_heading(default_yaw), x=here.x, y=here.y,
                                 z=alt if is_global else -alt))

    sections = root.sections("items")
    if not sections:
        raise root.error("items", "must not be empty: give at least one item")
    if len(items) + len(sections) > MAX_ITEMS:
        raise root.error("items", f"{len(items) + len(sections)} items; a mission holds at most {MAX_ITEMS}")
    for i, s in enumerate(sections):
        s.allow_only(*_ALL_ITEM_KEYS)
        kind = s.string("type", "waypoint", choices=_ITEM_KEYS)
        for key in s.keys():
            if key not in _ITEM_KEYS[kind]:
                users = ", ".join(k for k, keys in _ITEM_KEYS.items() if key in keys)
                raise s.error(key, f"not used by a {kind} item (only by: {users})")
        if kind == "takeoff" and root.has("takeoff_alt_m"):
            raise s.error("type", "takeoff_alt_m already adds a takeoff; remove one of them")
        item = _yaml_item(s, kind, frame, is_global, here, default_yaw, trajectory)
        reason = check_item(item)
        if reason is not None:
            raise item_error(source, s.line, f"items[{i}]", reason[1])
        items.append(item)
        if kind == "rtl":
            here = home_xy
        elif item.command in NAV_COMMANDS:
            here = _Where(item.x, item.y)

    if timed and not any(it.command == NAV_WAYPOINT for it in items):
        raise root.error("items", f"a {trajectory} mission needs waypoint items to time")

    params = _yaml_params(root)
    if timed:
        params[START_PARAM] = start_at_s
    return MissionPlan(items=tuple(items), trajectory=trajectory, name=name, source=source,
                       params=params, has_disturbance=root.has("disturbance"), home=home,
                       sensors=root.string("sensors") if root.has("sensors") else None,
                       failures=load_schedule(root))


def _yaml_item(s: Section, kind: str, frame: int, is_global: bool, here: _Where,
               default_yaw: float | None, trajectory: str) -> MissionItem:
    """One YAML item as a MissionItem; `here` is where the previous item left the vehicle."""
    if kind == "rtl":
        return MissionItem(NAV_RETURN_TO_LAUNCH, FRAME_MISSION, param4=0.0)
    if kind == "speed":
        speed = s.number("speed_m_s", lo=0.0, lo_open=True, hi=30.0)
        # param1 1 = ground speed; param3 -1 = leave the throttle alone (MAV_CMD_DO_CHANGE_SPEED)
        return MissionItem(DO_CHANGE_SPEED, FRAME_MISSION, param1=1.0, param2=speed, param3=-1.0,
                           param4=0.0)

    yaw = _heading(s.number("yaw_deg", lo=-360.0, hi=360.0) if s.has("yaw_deg") else default_yaw)
    if kind == "takeoff":
        if s.has("pos") and s.has("alt_m"):
            raise s.error("alt_m", "give pos or alt_m, not both")
        if s.has("pos"):
            x, y, z = _position(s, is_global)
        elif s.has("alt_m"):
            alt = s.number("alt_m", lo=0.0, lo_open=True, hi=1e4)
            if math.isnan(here.x):
                raise s.error("alt_m", "a global takeoff without pos needs home [lat, lon, alt_amsl] "
                                       "at the top level")
            x, y, z = here.x, here.y, (alt if is_global else -alt)
        else:
            raise s.error("pos", "a takeoff needs pos or alt_m")
        return MissionItem(NAV_TAKEOFF, frame, param4=yaw, x=x, y=y, z=z)
    if kind == "land":
        # Without pos: land where the vehicle is; the ground is at home level (z = 0).
        x, y, z = _position(s, is_global) if s.has("pos") else (here.x, here.y, 0.0)
        return MissionItem(NAV_LAND, frame, param4=yaw, x=x, y=y, z=z)

    # waypoint, loiter
    x, y, z = _position(s, is_global)
    hold = s.number("hold_s", 0.0, lo=0.0, hi=3600.0)
    if trajectory != "waypoints" and hold == 0.0:
        # In timed modes the hold is the item's duration; two spline knots at one time are
        # not a trajectory.
        raise s.error("hold_s", f"must be > 0 in a {trajectory} mission: it is how long the item lasts")
    if kind == "loiter":
        return MissionItem(NAV_LOITER_TIME, frame, param1=hold, param4=yaw, x=x, y=y, z=z)
    accept = s.number("accept_m", 0.0, lo=0.0, hi=1000.0)
    return MissionItem(NAV_WAYPOINT, frame, param1=hold, param2=accept, param4=yaw, x=x, y=y, z=z)


def _position(s: Section, is_global: bool) -> tuple[float, float, float]:
    """`pos` as item x, y, z: local ENU [e, n, u] -> NED (n, e, -u); global [lat, lon, alt]."""
    if is_global:
        return lat_lon_alt(s, "pos", "[lat deg, lon deg, alt m above home]")
    check_length(s, "pos", "[east, north, up] in metres")
    return enu_to_ned(s.vector("pos", 3, lo=-MAX_COORD_M, hi=MAX_COORD_M))






def _heading(yaw_enu_deg: float | None) -> float:
    """ENU yaw in degrees -> MAVLink param4: NED heading in degrees, [0, 360); None -> NaN."""
    if yaw_enu_deg is None:
        return math.nan
    heading = math.degrees(yaw_enu_to_ned(math.radians(yaw_enu_deg)))
    # Rounding drops the 1e-14 that the trip through radians leaves (60 -> 30, not 30.000000000000004).
    return round(heading, 9) % 360.0


def _yaml_params(root: Section) -> dict[str, float]:
    if not root.has("params"):
        return {}
    p = root.section("params")
    out = {}
    for name in p.keys():
        if not 0 < len(name) <= _PARAM_NAME_MAX:
            raise p.error(name, f"parameter names have 1 to {_PARAM_NAME_MAX} characters")
        if not name.isascii() or not name.isprintable() or " " in name:
            raise p.error(name, "parameter names are printable ASCII without spaces")
        if name == "MIS_TRAJ":
            raise p.error(name, "set by the trajectory key; leave it out of params")
        if name == START_PARAM:
            raise p.error(name, "set by the start_at_s key; leave it out of params")
        out[name] = p.number(name)
    return out
