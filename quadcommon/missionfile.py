"""Mission files -> `MissionPlan`: YAML setpoint missions, QGC `.plan` JSON and QGC WPL 110 text.

`load_mission(path)` picks the format by extension (.yaml/.yml, .plan, .waypoints/.txt, or any
file whose first line is ``QGC WPL 110``) and returns a plan whose items follow MISSION_ITEM_INT
semantics (quadcommon.mission), ready for the mission protocol. Every problem raises
`ConfigError` with one line ``FILE:LINE: FIELD: problem``, where FIELD is a YAML key path
(``items[3].hold_s``), a JSON path (``mission.items[3].params[4]``) or a WPL column name.
`save_wpl` writes a plan as QGC WPL 110 so that MAVProxy's ``wp load`` can upload it, and
`describe` gives a one-line summary.

YAML missions (ARCHITECTURE.md, "Missions") are written in local ENU with z up, metres, seconds
and degrees::

    name: hover                    # required
    description: ...               # optional
    trajectory: waypoints          # waypoints (default) | timed-step | timed-spline (-> MIS_TRAJ)
    frame: local                   # local (default): pos [east, north, up] m from home
                                   # global: pos [lat deg, lon deg, alt m above home]
    home: [47.39, 8.54, 488]       # global only, optional: lat, lon, alt m AMSL (-> plan.home)
    start_at_s: 10                 # timed modes only: simulated time before which the timed
                                   # sequence does not start (-> parameter MIS_START_T)
    params: {MPC_XY_CRUISE: 3}     # set by the uploading tool before upload
    disturbance: {type: eq38}      # for the plant; see below
    takeoff_alt_m: 1.5             # optional: a NAV_TAKEOFF before the items
    default_yaw_deg: 60            # ENU yaw (from east, counter-clockwise) of items without one
    items:
      - {pos: [0, 0, 1.5], hold_s: 10, accept_m: 0.5, yaw_deg: 90}   # type waypoint (default)
      - {type: loiter, pos: [1, 0, 1.5], hold_s: 5}
      - {type: speed, speed_m_s: 2}
      - {type: takeoff, alt_m: 2}  # or pos: [e, n, u]
      - {type: land}               # pos optional
      - {type: rtl}

Local items become MAV_FRAME_LOCAL_NED (x north, y east, z down), global items
MAV_FRAME_GLOBAL_RELATIVE_ALT (x lat, y lon, z alt above home); param1 = hold_s, param2 =
accept_m (0: the vehicle's NAV_ACC_RAD), param4 = the NED heading in degrees, [0, 360), or NaN
(keep the current heading). Conversions go through quadcommon.frames. An item without pos
(takeoff with alt_m only, land) acts where the previous item left the vehicle: above home at
the start, and at home after an rtl.

The uploading tool sets MIS_TRAJ from `plan.mis_traj` and every entry of `plan.params` before
upload. A timed mission's params include MIS_START_T = start_at_s (default 0, so that an
earlier mission's value does not linger).

A mission file's `disturbance:` entry belongs to the simulated world, not to the vehicle.
quadcommon never imports sitl, so this module only records that there is one
(`plan.has_disturbance`); the tool that launches the plant validates and builds it with
``sitl.disturbances.in_file(quadcommon.config.load_file(path))``.
"""
from __future__ import annotations

import bisect
import json
import math
import re
from collections import Counter
from json.decoder import scanstring
from json.scanner import NUMBER_RE
from pathlib import Path
from typing import Any, NamedTuple

from quadcommon.config import ConfigError, Section, load_text, read_text
from quadcommon.frames import enu_to_ned, yaw_enu_to_ned
from quadcommon.mission import (
    DO_CHANGE_SPEED, FRAME_GLOBAL_RELATIVE_ALT, FRAME_LOCAL_NED, FRAME_MISSION, NAV_COMMANDS,
    NAV_LAND, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF, NAV_WAYPOINT, SUPPORTED_COMMANDS,
    TRAJECTORIES, MissionItem, MissionPlan, check_item)

WPL_HEADER = "QGC WPL 110"
START_PARAM = "MIS_START_T"   # s of simulated time before which a timed sequence does not start
_MAX_COORD_M = 1e5            # the limit check_item puts on local metres and altitudes


def load_mission(path: str | Path) -> MissionPlan:
    """Read a mission file (YAML, QGC .plan or QGC WPL 110); raises ConfigError."""
    path = Path(path)
    source = str(path)
    text = read_text(path)
    ext = path.suffix.lower()
    if ext in (".yaml", ".yml"):
        return _load_yaml(text, source)
    if ext == ".plan":
        return _load_plan(text, source, path.stem)
    if ext in (".waypoints", ".txt") or _first_line(text) == WPL_HEADER:
        return _load_wpl(text, source, path.stem)
    raise ConfigError(f"{source}: unknown mission file type {ext!r}: expected .yaml/.yml, .plan "
                      f"(QGC plan) or .waypoints/.txt ({WPL_HEADER})")


def describe(plan: MissionPlan) -> str:
    """One line: name, item counts by command, trajectory mode, frames, params, disturbance."""
    counts = Counter(SUPPORTED_COMMANDS.get(it.command, f"command {it.command}") for it in plan.items)
    text = f"{plan.name or plan.source or 'mission'}: {len(plan.items)} items (" + \
        ", ".join(f"{n} {name}" for name, n in counts.items()) + f"), {plan.trajectory}"
    if plan.trajectory != "waypoints":
        timed_s = sum(it.param1 for it in plan.items if it.command in (NAV_WAYPOINT, NAV_LOITER_TIME))
        text += f" over {timed_s:g} s"
    frames = sorted({_FRAME_NAMES.get(it.frame, f"frame {it.frame}") for it in plan.items
                     if it.command in NAV_COMMANDS and it.command != NAV_RETURN_TO_LAUNCH})
    if frames:
        text += ", " + "/".join(frames)
    if plan.params:
        text += ", sets " + " ".join(f"{k}={v:g}" for k, v in plan.params.items())
    if plan.has_disturbance:
        text += ", names a disturbance"
    return text


_FRAME_NAMES = {0: "GLOBAL", 1: "LOCAL_NED", 2: "MISSION", 3: "GLOBAL_RELATIVE_ALT", 5: "GLOBAL_INT",
                6: "GLOBAL_RELATIVE_ALT_INT"}


def wpl_text(plan: MissionPlan) -> str:
    """The plan's items as QGC WPL 110 text (tab-separated, item 0 marked current)."""
    lines = [WPL_HEADER]
    for seq, it in enumerate(plan.items):
        cols = [str(seq), "1" if seq == 0 else "0", str(it.frame), str(it.command)]
        cols += [_wpl_number(v) for v in (it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z)]
        cols.append("1" if it.autocontinue else "0")
        lines.append("\t".join(cols))
    return "\n".join(lines) + "\n"


def save_wpl(plan: MissionPlan, path: str | Path) -> None:
    """Write the plan's items as QGC WPL 110, every line an item (as MAVProxy uploads them to
    a PX4 vehicle: `wp load FILE`). The format holds items only: the trajectory mode, params,
    start time and disturbance are not written, so a timed mission flown from it needs MIS_TRAJ
    set by hand (MAVProxy: `param set MIS_TRAJ 2`). Raises OSError if the file cannot be written."""
    Path(path).write_text(wpl_text(plan), encoding="utf-8")


def _wpl_number(v: float) -> str:
    # repr round-trips exactly; whole numbers are written without ".0" for readability.
    if math.isnan(v):
        return "nan"
    if v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    return repr(v)


def _first_line(text: str) -> str:
    return text.lstrip("\ufeff").split("\n", 1)[0].strip()


def _item_error(source: str, line: int, where: str, problem: str) -> ConfigError:
    return ConfigError(f"{source}:{line}: {where}: {problem}")


def _supported() -> str:
    return ", ".join(f"{n} {name}" for n, name in SUPPORTED_COMMANDS.items())


# -- YAML setpoint missions ------------------------------------------------------------------
_TOP_KEYS = ("name", "description", "trajectory", "frame", "home", "start_at_s", "params",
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


def _load_yaml(text: str, source: str) -> MissionPlan:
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
        home = _lat_lon_alt(root, "home", "[lat deg, lon deg, alt m AMSL]")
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
            raise _item_error(source, s.line, f"items[{i}]", reason[1])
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
                       params=params, has_disturbance=root.has("disturbance"), home=home)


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
        return _lat_lon_alt(s, "pos", "[lat deg, lon deg, alt m above home]")
    _check_length(s, "pos", "[east, north, up] in metres")
    return enu_to_ned(s.vector("pos", 3, lo=-_MAX_COORD_M, hi=_MAX_COORD_M))


def _lat_lon_alt(s: Section, key: str, what: str) -> tuple[float, float, float]:
    _check_length(s, key, what)
    lat, lon, alt = s.vector(key, 3, lo=-_MAX_COORD_M, hi=_MAX_COORD_M)
    if not -90.0 <= lat <= 90.0:
        raise s.error(key, f"latitude must be in [-90, 90] deg, got {lat:g}")
    if not -180.0 <= lon <= 180.0:
        raise s.error(key, f"longitude must be in [-180, 180] deg, got {lon:g}")
    return (lat, lon, alt)


def _check_length(s: Section, key: str, what: str) -> None:
    value = s.raw(key)
    if not isinstance(value, list) or len(value) != 3:
        raise s.error(key, f"must be {what}: a list of 3 numbers, got {value!r}")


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


# -- QGC .plan (JSON) --------------------------------------------------------------------------
class _JsonNode(NamedTuple):
    """A JSON value and the 1-based line it starts on; objects and arrays hold nodes. Same
    shape (value, line) as config's YAML nodes, so quadcommon.config.Section reads them."""
    value: Any
    line: int


class _JsonReader:
    """Strict JSON (what json.loads reads, without NaN/Infinity) keeping every value's line.

    The stdlib decoder cannot report positions of values it accepted, and the errors for a .plan
    must name the line; strings and numbers are scanned with the stdlib's own pieces."""
    _WS = re.compile(r"[ \t\n\r]*")

    def __init__(self, text: str, source: str):
        self.text = text
        self.source = source
        self._newlines = [m.start() for m in re.finditer("\n", text)]

    def line(self, pos: int) -> int:
        return bisect.bisect_left(self._newlines, pos) + 1

    def fail(self, pos: int, problem: str) -> ConfigError:
        return ConfigError(f"{self.source}:{self.line(pos)}: not valid JSON: {problem}")

    def parse(self) -> _JsonNode:
        node, pos = self._value(self._skip(0))
        pos = self._skip(pos)
        if pos != len(self.text):
            raise self.fail(pos, "extra data after the top-level value")
        return node

    def _skip(self, pos: int) -> int:
        return self._WS.match(self.text, pos).end()

    def _value(self, pos: int) -> tuple[_JsonNode, int]:
        text, line = self.text, self.line(pos)
        c = text[pos:pos + 1]
        if c == "{":
            return self._object(pos + 1, line)
        if c == "[":
            return self._array(pos + 1, line)
        if c == '"':
            s, end = self._string(pos)
            return _JsonNode(s, line), end
        for word, value in (("null", None), ("true", True), ("false", False)):
            if text.startswith(word, pos):
                return _JsonNode(value, line), pos + len(word)
        m = NUMBER_RE.match(text, pos)
        if m:
            integer, frac, exp = m.groups()
            value = float(m.group()) if frac or exp else int(integer)
            return _JsonNode(value, line), m.end()
        raise self.fail(pos, f"unexpected character {c!r}" if c else "unexpected end of file")

    def _string(self, pos: int) -> tuple[str, int]:
        try:
            return scanstring(self.text, pos + 1, True)
        except json.JSONDecodeError as exc:
            raise self.fail(exc.pos, exc.msg) from None

    def _object(self, pos: int, line: int) -> tuple[_JsonNode, int]:
        out: dict[str, _JsonNode] = {}
        pos = self._skip(pos)
        if self.text.startswith("}", pos):
            return _JsonNode(out, line), pos + 1
        while True:
            if not self.text.startswith('"', pos):
                raise self.fail(pos, "expected a quoted key")
            key_line = self.line(pos)
            key, pos = self._string(pos)
            pos = self._skip(pos)
            if not self.text.startswith(":", pos):
                raise self.fail(pos, "expected ':'")
            node, pos = self._value(self._skip(pos + 1))
            if key in out:
                raise ConfigError(f"{self.source}:{key_line}: {key}: duplicate key")
            out[key] = node
            pos = self._skip(pos)
            if self.text.startswith(",", pos):
                pos = self._skip(pos + 1)
            elif self.text.startswith("}", pos):
                return _JsonNode(out, line), pos + 1
            else:
                raise self.fail(pos, "expected ',' or '}'")

    def _array(self, pos: int, line: int) -> tuple[_JsonNode, int]:
        out: list[_JsonNode] = []
        pos = self._skip(pos)
        if self.text.startswith("]", pos):
            return _JsonNode(out, line), pos + 1
        while True:
            node, pos = self._value(pos)
            out.append(node)
            pos = self._skip(pos)
            if self.text.startswith(",", pos):
                pos = self._skip(pos + 1)
            elif self.text.startswith("]", pos):
                return _JsonNode(out, line), pos + 1
            else:
                raise self.fail(pos, "expected ',' or ']'")


def _load_plan(text: str, source: str, stem: str) -> MissionPlan:
    """A QGroundControl plan: fileType "Plan" version 1, mission version 2 of SimpleItems.
    QGC writes many more keys (cruiseSpeed, Altitude, doJumpId, ...); they are ignored, because
    params[0..6] carry the item. JSON null in params is NaN."""
    top = _JsonReader(text, source).parse()
    if not isinstance(top.value, dict):
        raise ConfigError(f"{source}:{top.line}: expected a JSON object at the top level")
    root = Section(top.value, source, "", top.line)
    file_type = root.string("fileType")
    if file_type != "Plan":
        raise root.error("fileType", f'must be "Plan" (a QGroundControl plan), got {file_type!r}')
    _check_version(root, 1)
    mission = root.section("mission")
    _check_version(mission, 2)
    _refuse_nonempty(root, "geoFence", ("polygons", "circles"),
                     "the vehicle refuses geofence missions; remove the fence from the plan")
    _refuse_nonempty(root, "rallyPoints", ("points",),
                     "the vehicle refuses rally point missions; remove the rally points from the plan")
    home = None
    if mission.has("plannedHomePosition"):
        home = _lat_lon_alt(mission, "plannedHomePosition", "[lat deg, lon deg, alt m AMSL]")

    mission.sections("items")           # checks: a list of objects
    nodes = top.value["mission"].value["items"].value
    if not nodes:
        raise mission.error("items", "is empty: the plan has no mission items")
    items = []
    for i, node in enumerate(nodes):
        where = f"mission.items[{i}]"
        items.append(_plan_item(Section(node.value, source, where + ".", node.line), node.value, where))
    return MissionPlan(items=tuple(items), trajectory="waypoints", name=stem, source=source, home=home)


def _check_version(s: Section, expected: int) -> None:
    version = s.integer("version")
    if version != expected:
        raise s.error("version", f"unsupported version {version}; expected {expected}")


def _refuse_nonempty(root: Section, key: str, lists: tuple[str, ...], why: str) -> None:
    if not root.has(key):
        return
    s = root.section(key)
    for name in lists:
        if s.has(name):
            value = s.raw(name)
            if not isinstance(value, list):
                raise s.error(name, "must be a list")
            if value:
                raise s.error(name, why)


def _plan_item(s: Section, data: dict[str, _JsonNode], where: str) -> MissionItem:
    kind = s.string("type")
    if kind == "ComplexItem":
        what = s.raw("complexItemType", "complex item")
        raise s.error("type", f"ComplexItem ({what}) is not supported: expand it into simple "
                              f"waypoint items in QGC")
    if kind != "SimpleItem":
        raise s.error("type", f"unknown item type {kind!r}; expected SimpleItem")
    command = s.integer("command")
    if command not in SUPPORTED_COMMANDS:
        raise s.error("command", f"command {command} is not supported; the vehicle flies {_supported()}")
    frame = s.integer("frame", lo=0)
    autocontinue = s.boolean("autoContinue", True)

    raw = s.raw("params")
    if not isinstance(raw, list) or len(raw) != 7:
        raise s.error("params", f"must be a list of 7 numbers (null for NaN), got {raw!r}")
    params = []
    for k, node in enumerate(data["params"].value):
        v = node.value
        if v is None:
            params.append(math.nan)   # QGC writes NaN as null
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isinf(v):
            raise _item_error(s.source, node.line, f"{where}.params[{k}]",
                              f"must be a finite number or null, got {v!r}")
        params.append(float(v))
    p1, p2, p3, p4, x, y, z = params
    item = MissionItem(command, frame, p1, p2, p3, p4, x, y, z, autocontinue)
    reason = check_item(item)
    if reason is not None:
        raise _item_error(s.source, s.line, where, reason[1])
    return item


# -- QGC WPL 110 text --------------------------------------------------------------------------
_WPL_COLUMNS = ("INDEX", "CURRENT", "FRAME", "COMMAND", "PARAM1", "PARAM2", "PARAM3", "PARAM4",
                "X/LAT", "Y/LON", "Z/ALT", "AUTOCONTINUE")


def _load_wpl(text: str, source: str, stem: str) -> MissionPlan:
    """QGC WPL 110: a header line, then one item per line in 12 whitespace-separated columns.
    Every line is an item, line 0 included: that is how MAVProxy uploads a file to PX4 (an
    ArduPilot file's line 0 is home and would be flown as an item). Blank and '#' lines are
    skipped, as pymavlink's reader does."""
    lines = text.splitlines()
    first = _first_line(text)
    if first != WPL_HEADER:
        raise ConfigError(f"{source}:1: header: expected {WPL_HEADER!r} on the first line, "
                          f"got {first[:40]!r}")
    items = []
    for lineno, line in enumerate(lines[1:], start=2):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        cols = line.split()
        if len(cols) != len(_WPL_COLUMNS):
            raise ConfigError(f"{source}:{lineno}: columns: expected {len(_WPL_COLUMNS)} "
                              f"({' '.join(_WPL_COLUMNS)}), got {len(cols)}")

        def err(col: int, problem: str, lineno: int = lineno) -> ConfigError:
            return _item_error(source, lineno, _WPL_COLUMNS[col], problem)

        index, current, frame, command = (_wpl_int(cols[k], k, err) for k in range(4))
        if index != len(items):
            raise err(0, f"expected {len(items)}, got {index}: items are numbered 0, 1, 2, ... in order")
        if current not in (0, 1):
            raise err(1, f"must be 0 or 1, got {current}")
        values = [_wpl_float(cols[k], k, err) for k in range(4, 11)]
        autocontinue = _wpl_int(cols[11], 11, err)
        if autocontinue not in (0, 1):
            raise err(11, f"must be 0 or 1, got {autocontinue}")
        if command not in SUPPORTED_COMMANDS:
            raise err(3, f"command {command} is not supported; the vehicle flies {_supported()}")
        item = MissionItem(command, frame, *values, autocontinue=bool(autocontinue))
        reason = check_item(item)
        if reason is not None:
            raise _item_error(source, lineno, f"items[{index}]", reason[1])
        items.append(item)
    if not items:
        raise ConfigError(f"{source}:1: items: the file has no mission items")
    return MissionPlan(items=tuple(items), trajectory="waypoints", name=stem, source=source)


def _wpl_int(text: str, col: int, err) -> int:
    try:
        return int(text)
    except ValueError:
        raise err(col, f"must be an integer, got {text!r}") from None


def _wpl_float(text: str, col: int, err) -> float:
    try:
        value = float(text)
    except ValueError:
        raise err(col, f"must be a number, got {text!r}") from None
    if math.isinf(value):
        raise err(col, f"must be a finite number or nan, got {text!r}")
    return value
