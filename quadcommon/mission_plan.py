"""QGroundControl .plan files (JSON): the mission's SimpleItems."""
from __future__ import annotations

import math

from quadcommon.config import ConfigError, Section, show
from quadcommon.jsonfile import JsonNode, JsonReader
from quadcommon.mission import MAX_ITEMS, SUPPORTED_COMMANDS, MissionItem, MissionPlan, check_item
from quadcommon.missionfields import item_error, lat_lon_alt, supported


def load_plan(text: str, source: str, stem: str) -> MissionPlan:
    """A QGroundControl plan: fileType "Plan" version 1, mission version 2 of SimpleItems.
    QGC writes many more keys (cruiseSpeed, Altitude, doJumpId, ...); they are ignored, because
    params[0..6] carry the item. JSON null in params is NaN."""
    top = JsonReader(text, source).parse()
    if not isinstance(top.value, dict):
        raise ConfigError(f"{source}:{top.line}: expected a JSON object at the top level")
    root = Section(top.value, source, "", top.line)
    file_type = root.string("fileType")
    if file_type != "Plan":
        raise root.error("fileType", f'must be "Plan" (a QGroundControl plan), got {show(file_type)}')
    _check_version(root, 1)
    mission = root.section("mission")
    _check_version(mission, 2)
    _refuse_nonempty(root, "geoFence", ("polygons", "circles"),
                     "the vehicle refuses geofence missions; remove the fence from the plan")
    _refuse_nonempty(root, "rallyPoints", ("points",),
                     "the vehicle refuses rally point missions; remove the rally points from the plan")
    home = None
    if mission.has("plannedHomePosition"):
        home = lat_lon_alt(mission, "plannedHomePosition", "[lat deg, lon deg, alt m AMSL]")

    mission.sections("items")           # checks: a list of objects
    nodes = top.value["mission"].value["items"].value
    if not nodes:
        raise mission.error("items", "is empty: the plan has no mission items")
    if len(nodes) > MAX_ITEMS:
        raise mission.error("items", f"{len(nodes)} items; a mission holds at most {MAX_ITEMS}")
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


def _plan_item(s: Section, data: dict[str, JsonNode], where: str) -> MissionItem:
    kind = s.string("type")
    if kind == "ComplexItem":
        what = s.raw("complexItemType", "complex item")
        raise s.error("type", f"ComplexItem ({what}) is not supported: expand it into simple "
                              f"waypoint items in QGC")
    if kind != "SimpleItem":
        raise s.error("type", f"unknown item type {show(kind)}; expected SimpleItem")
    command = s.integer("command")
    if command not in SUPPORTED_COMMANDS:
        raise s.error("command", f"command {command} is not supported; the vehicle flies {supported()}")
    frame = s.integer("frame", lo=0)
    autocontinue = s.boolean("autoContinue", True)

    raw = s.raw("params")
    if not isinstance(raw, list) or len(raw) != 7:
        raise s.error("params", f"must be a list of 7 numbers (null for NaN), got {show(raw)}")
    params = []
    for k, node in enumerate(data["params"].value):
        v = node.value
        if v is None:
            params.append(math.nan)   # QGC writes NaN as null
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isinf(v):
            raise item_error(s.source, node.line, f"{where}.params[{k}]",
                              f"must be a finite number or null, got {show(v)}")
        params.append(float(v))
    p1, p2, p3, p4, x, y, z = params
    item = MissionItem(command, frame, p1, p2, p3, p4, x, y, z, autocontinue)
    reason = check_item(item)
    if reason is not None:
        raise item_error(s.source, s.line, where, reason[1])
    return item
