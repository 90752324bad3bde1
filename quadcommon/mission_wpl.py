"""QGC WPL 110 waypoint files (what MAVProxy's `wp load` reads): reading and writing."""
from __future__ import annotations

import math
from pathlib import Path

from quadcommon.config import ConfigError, show
from quadcommon.mission import MAX_ITEMS, SUPPORTED_COMMANDS, MissionItem, MissionPlan, check_item
from quadcommon.missionfields import item_error, supported

WPL_HEADER = "QGC WPL 110"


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


def first_line(text: str) -> str:
    return text.lstrip("\ufeff").split("\n", 1)[0].strip()


_WPL_COLUMNS = ("INDEX", "CURRENT", "FRAME", "COMMAND", "PARAM1", "PARAM2", "PARAM3", "PARAM4",
                "X/LAT", "Y/LON", "Z/ALT", "AUTOCONTINUE")


def load_wpl(text: str, source: str, stem: str) -> MissionPlan:
    """QGC WPL 110: a header line, then one item per line in 12 whitespace-separated columns.
    Every line is an item, line 0 included: that is how MAVProxy uploads a file to PX4 (an
    ArduPilot file's line 0 is home and would be flown as an item). Blank and '#' lines are
    skipped, as pymavlink's reader does."""
    lines = text.splitlines()
    first = first_line(text)
    if first != WPL_HEADER:
        raise ConfigError(f"{source}:1: header: expected {WPL_HEADER!r} on the first line, "
                          f"got {first[:40]!r}")
    items = []
    for lineno, line in enumerate(lines[1:], start=2):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        cols = line.split()
        if len(items) == MAX_ITEMS:
            raise ConfigError(f"{source}:{lineno}: items: more than {MAX_ITEMS} items; a mission holds "
                              f"at most {MAX_ITEMS}")
        if len(cols) != len(_WPL_COLUMNS):
            raise ConfigError(f"{source}:{lineno}: columns: expected {len(_WPL_COLUMNS)} "
                              f"({' '.join(_WPL_COLUMNS)}), got {len(cols)}")

        def err(col: int, problem: str, lineno: int = lineno) -> ConfigError:
            return item_error(source, lineno, _WPL_COLUMNS[col], problem)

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
            raise err(3, f"command {command} is not supported; the vehicle flies {supported()}")
        item = MissionItem(command, frame, *values, autocontinue=bool(autocontinue))
        reason = check_item(item)
        if reason is not None:
            raise item_error(source, lineno, f"items[{index}]", reason[1])
        items.append(item)
    if not items:
        raise ConfigError(f"{source}:1: items: the file has no mission items")
    return MissionPlan(items=tuple(items), trajectory="waypoints", name=stem, source=source)


def _wpl_int(text: str, col: int, err) -> int:
    try:
        return int(text)
    except ValueError:
        raise err(col, f"must be an integer, got {show(text)}") from None


def _wpl_float(text: str, col: int, err) -> float:
    try:
        value = float(text)
    except ValueError:
        raise err(col, f"must be a number, got {show(text)}") from None
    if math.isinf(value):
        raise err(col, f"must be a finite number or nan, got {show(text)}")
    return value
