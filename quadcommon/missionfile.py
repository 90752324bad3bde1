"""Mission files -> `MissionPlan`: YAML setpoint missions, QGC `.plan` JSON and QGC WPL 110 text.

`load_mission(path)` picks the format by extension (.yaml/.yml, .plan, .waypoints/.txt, or any
file whose first line is ``QGC WPL 110``) and returns a plan whose items follow MISSION_ITEM_INT
semantics (quadcommon.mission), ready for the mission protocol. Every problem raises
`ConfigError` with one line ``FILE:LINE: FIELD: problem``, where FIELD is a YAML key path
(``items[3].hold_s``), a JSON path (``mission.items[3].params[4]``) or a WPL column name.
`save_wpl` writes a plan as QGC WPL 110 so that MAVProxy's ``wp load`` can upload it, and
`describe` gives a one-line summary. One module per format: mission_yaml.py, mission_plan.py
(with jsonfile.py, a JSON reader that keeps line numbers) and mission_wpl.py.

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
    sensors: px4-gz                # for the plant: its sensor profile (name or file)
    failures:                      # for the plant: failures injected at simulated times
      - {t_s: 40, unit: gps, type: off}        # unit: gyro accel mag baro gps motor battery;
                                               # type: off stuck wrong (gps) ok; instance (motor 1-4)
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

from collections import Counter
from pathlib import Path

from quadcommon.config import ConfigError, read_text
from quadcommon.mission import (NAV_COMMANDS, NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_WAYPOINT,
                                SUPPORTED_COMMANDS, MissionPlan)
from quadcommon.mission_plan import load_plan
from quadcommon.mission_wpl import WPL_HEADER, first_line, load_wpl, save_wpl, wpl_text  # noqa: F401
from quadcommon.mission_yaml import START_PARAM, load_yaml  # noqa: F401


MISSION_SUFFIXES = (".yaml", ".yml", ".plan", ".waypoints", ".txt")


def find_mission(name_or_path: str | Path) -> Path:
    """The file a user means: a path as given if it exists, else a built-in mission by name
    (`spiral`, `step.yaml`, `square.plan`: the files of missions/, also when installed)."""
    path = Path(name_or_path)
    if path.exists() or len(path.parts) > 1:
        return path
    import sitl_missions
    folder = Path(sitl_missions.__file__).parent
    for candidate in [folder / path.name] + [folder / (path.name + ext) for ext in MISSION_SUFFIXES]:
        if candidate.is_file() and candidate.suffix in MISSION_SUFFIXES:
            return candidate
    names = sorted(f.name for f in folder.iterdir() if f.suffix in MISSION_SUFFIXES)
    raise ConfigError(f"{name_or_path}: no such mission file, and not a built-in mission "
                      f"({', '.join(names)})")


def load_mission(path: str | Path) -> MissionPlan:
    """Read a mission file (YAML, QGC .plan or QGC WPL 110); raises ConfigError."""
    path = Path(path)
    source = str(path)
    text = read_text(path)
    ext = path.suffix.lower()
    if ext in (".yaml", ".yml"):
        return load_yaml(text, source)
    if ext == ".plan":
        return load_plan(text, source, path.stem)
    if ext in (".waypoints", ".txt") or first_line(text) == WPL_HEADER:
        return load_wpl(text, source, path.stem)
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
