"""Mission files: every committed mission loads to the expected items (frames, commands, ENU->NED
and yaw conversions pinned with numbers), the paper missions are reproducible from their
generator, save_wpl round-trips, and bad files give one-line errors naming file, field and line."""
import importlib.util
import json
import math
from pathlib import Path

import pytest

from quadcommon.frames import yaw_enu_to_ned

from closedloop import cases
from quadcommon.config import ConfigError, load_file
from quadcommon.geodesy import DEFAULT_HOME, Home
from quadcommon.mission import (
    DO_CHANGE_SPEED, FRAME_GLOBAL_RELATIVE_ALT, FRAME_LOCAL_NED, FRAME_MISSION, NAV_LAND,
    NAV_LOITER_TIME, NAV_RETURN_TO_LAUNCH, NAV_TAKEOFF, NAV_WAYPOINT, MissionPlan)
from quadcommon.missionfile import describe, load_mission, save_wpl, wpl_text
from sitl import disturbances

ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"
COMMITTED = ["hover.yaml", "spiral.yaml", "spiral-wind.yaml", "step.yaml", "square.plan", "square.waypoints"]


def same_item(a, b) -> bool:
    """Field-by-field equality with NaN == NaN (MissionItem's own == says NaN != NaN)."""
    def eq(u, v):
        return (isinstance(u, float) and isinstance(v, float) and math.isnan(u) and math.isnan(v)) or u == v
    return all(eq(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)


def line_of(text: str, needle: str) -> int:
    return text[:text.index(needle)].count("\n") + 1


def error_of(path: Path) -> str:
    with pytest.raises(ConfigError) as exc:
        load_mission(path)
    msg = str(exc.value)
    assert "\n" not in msg, msg
    assert msg.startswith(f"{path}:"), msg
    return msg


# -- the committed missions ---------------------------------------------------------------------
@pytest.mark.parametrize("name", COMMITTED)
def test_every_committed_mission_loads(name):
    plan = load_mission(MISSIONS / name)
    assert isinstance(plan, MissionPlan)
    assert plan.items and plan.source == str(MISSIONS / name)
    assert describe(plan).startswith(plan.name + ": ")
    assert "\n" not in describe(plan)


def test_hover():
    plan = load_mission(MISSIONS / "hover.yaml")
    assert (plan.name, plan.trajectory, plan.mis_traj, plan.has_disturbance) == ("hover", "waypoints", 0, False)
    assert plan.params == {}
    takeoff, hold, land = plan.items
    # takeoff_alt_m 1.5 -> NAV_TAKEOFF above home, local NED z = -1.5; no yaw given -> NaN
    assert (takeoff.command, takeoff.frame) == (NAV_TAKEOFF, FRAME_LOCAL_NED)
    assert (takeoff.x, takeoff.y, takeoff.z) == (0, 0, -1.5)
    assert math.isnan(takeoff.param4)
    assert (hold.command, hold.frame) == (NAV_WAYPOINT, FRAME_LOCAL_NED)
    assert (hold.param1, hold.param2, hold.x, hold.y, hold.z) == (10, 0, 0, 0, -1.5)
    assert (land.command, land.frame, land.x, land.y, land.z) == (NAV_LAND, FRAME_LOCAL_NED, 0, 0, 0)


def test_spiral_is_eq37_sampled_every_half_second():
    plan = load_mission(MISSIONS / "spiral.yaml")
    assert (plan.trajectory, plan.mis_traj, plan.has_disturbance) == ("timed-spline", 2, False)
    assert plan.params == {"MIS_START_T": 20.0}    # t = 0 of eq. 37 at a known simulated time
    assert len(plan.items) == 43
    takeoff, points, land = plan.items[0], plan.items[1:-1], plan.items[-1]
    assert land.command == NAV_LAND and (land.x, land.y, land.z) == (-0.1397, 0.6751, 0.0)
    assert (takeoff.command, takeoff.frame, takeoff.z) == (NAV_TAKEOFF, FRAME_LOCAL_NED, -1.8)
    assert takeoff.param4 == 30.0                        # ENU yaw 60 deg = NED heading 30 deg
    assert len(points) == 41
    for k, it in enumerate(points):
        t = 0.5 * k
        e, n, u = cases.spiral(t).pos_enu_m                    # ENU, the closed loop's own eq. 37
        assert (it.command, it.frame, it.param4) == (NAV_WAYPOINT, FRAME_LOCAL_NED, 30.0)
        # local NED: x = north, y = east, z = -up (rounded to 0.1 mm in the file)
        assert it.x == pytest.approx(n, abs=5e-5) and it.y == pytest.approx(e, abs=5e-5)
        assert it.z == pytest.approx(-u, abs=5e-5)
        assert it.param1 == (2.0 if k == 40 else 0.5)
    # the file's heading is the case's ENU yaw through the one frame module
    assert points[0].param4 == pytest.approx(math.degrees(yaw_enu_to_ned(cases.YAW_60)), abs=1e-9)
    # pinned: t = 0 is ENU (0.8, 0, 1.8); t = 20 s is ENU (0.8 cos 12, 0.5 sin 6, 17.8)
    assert (points[0].x, points[0].y, points[0].z) == (0.0, 0.8, -1.8)
    assert (points[40].x, points[40].y, points[40].z) == (-0.1397, 0.6751, -17.8)
    # t_k = sum of the holds before item k: the last sample is at 20 s
    assert sum(it.param1 for it in points[:-1]) == 20.0


def test_spiral_wind_is_the_spiral_in_eq38_wind():
    spiral = load_mission(MISSIONS / "spiral.yaml")
    wind = load_mission(MISSIONS / "spiral-wind.yaml")
    assert wind.has_disturbance and wind.name == "spiral-wind"
    assert all(same_item(a, b) for a, b in zip(spiral.items, wind.items, strict=True))
    d = disturbances.in_file(load_file(MISSIONS / "spiral-wind.yaml"))
    assert isinstance(d, disturbances.Eq38Wind) and d.scale == 0.1 and d.yaw


def test_step_is_eq39_with_the_disturbance_at_mission_time_12s():
    plan = load_mission(MISSIONS / "step.yaml")
    assert (plan.trajectory, plan.mis_traj, plan.has_disturbance) == ("timed-step", 1, True)
    assert plan.params == {"MIS_START_T": 25.0}              # start_at_s, for the uploading tool
    takeoff, *steps, land = plan.items
    assert (takeoff.command, takeoff.z, takeoff.param4) == (NAV_TAKEOFF, -1.2, 90.0)   # ENU yaw 0 = heading 90
    assert [(s.x, s.y, s.z, s.param1) for s in steps] == [(1.2, 1.2, -1.2, 5.0), (0.2, 0.2, -0.2, 5.0),
                                                           (3.7, 3.7, -3.7, 5.0)]
    t_k = 0.0
    for s, t_step in zip(steps, cases.STEP_TIMES_S, strict=True):
        assert t_k == t_step and s.x == cases.step_level(t_k + 0.1)
        t_k += s.param1
    # land where the last step left the vehicle, on the ground at home level
    assert (land.command, land.x, land.y, land.z) == (NAV_LAND, 3.7, 3.7, 0.0)
    d = disturbances.in_file(load_file(MISSIONS / "step.yaml"))
    assert isinstance(d, disturbances.StepDisturbance) and d.values[:3] == (2.0, 0.0, 0.0)
    assert d.t0_s - plan.params["MIS_START_T"] == cases.DISTURBANCE_T_S   # world 37 s = mission 12 s


def test_square_plan():
    plan = load_mission(MISSIONS / "square.plan")
    assert (plan.trajectory, plan.name, plan.home) == ("waypoints", "square", DEFAULT_HOME)
    assert [it.command for it in plan.items] == [NAV_TAKEOFF] + [NAV_WAYPOINT] * 4 + [NAV_RETURN_TO_LAUNCH]
    takeoff, *corners, rtl = plan.items
    assert (takeoff.frame, takeoff.x, takeoff.y, takeoff.z) == (FRAME_GLOBAL_RELATIVE_ALT, 47.397742, 8.545594, 5.0)
    assert math.isnan(takeoff.param4)                                  # JSON null
    assert rtl.frame == FRAME_MISSION
    home = Home(*DEFAULT_HOME)
    ne = []
    for c in corners:
        assert (c.frame, c.z, c.param1, c.param2) == (FRAME_GLOBAL_RELATIVE_ALT, 5.0, 0.0, 1.0)
        n, e, _ = home.to_local(c.x, c.y, DEFAULT_HOME[2])
        ne.append((n, e))
    want = [(5, 5), (20, 5), (20, 20), (5, 20)]                      # a 15 m square, NED m
    assert [v for p in ne for v in p] == pytest.approx([v for p in want for v in p], abs=0.01)


def test_square_waypoints_is_the_same_mission_as_the_plan():
    plan = load_mission(MISSIONS / "square.plan")
    wpl = load_mission(MISSIONS / "square.waypoints")
    assert all(same_item(a, b) for a, b in zip(plan.items, wpl.items, strict=True))
    assert (MISSIONS / "square.waypoints").read_text() == wpl_text(plan)


def test_square_waypoints_reads_in_pymavlink_as_mavproxy_does():
    from pymavlink import mavwp
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(MISSIONS / "square.waypoints")) == 6
    plan = load_mission(MISSIONS / "square.waypoints")
    for i, it in enumerate(plan.items):
        w = loader.wp(i)
        assert (w.seq, w.command, w.frame) == (i, it.command, it.frame)
        assert (w.x, w.y, w.z) == pytest.approx((it.x, it.y, it.z), rel=1e-7)


def test_the_generator_reproduces_the_committed_paper_missions():
    spec = importlib.util.spec_from_file_location("make_paper_missions", MISSIONS / "make_paper_missions.py")
    gen = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    files = gen.render()
    assert sorted(files) == ["spiral-wind.yaml", "spiral.yaml", "step.yaml"]
    for name, text in files.items():
        assert (MISSIONS / name).read_text(encoding="utf-8") == text, f"{name} is stale: run {spec.origin}"
    for t in (0.0, 3.3, 20.0):
        assert gen.spiral_pos(t) == pytest.approx(cases.spiral(t).pos_enu_m, abs=1e-12)
    assert gen.STEP_LEVELS_M == tuple(cases.step_level(t + 0.1) for t in cases.STEP_TIMES_S)
    assert gen.STEP_DISTURBANCE_T_S == cases.DISTURBANCE_T_S


@pytest.mark.parametrize("name", COMMITTED)
def test_save_wpl_round_trips(tmp_path, name):
    plan = load_mission(MISSIONS / name)
    out = tmp_path / "out.waypoints"
    save_wpl(plan, out)
    back = load_mission(out)
    assert back.trajectory == "waypoints"          # WPL holds items only
    assert all(same_item(a, b) for a, b in zip(plan.items, back.items, strict=True))


# -- YAML conversions ---------------------------------------------------------------------------
def load_yaml(tmp_path, text: str, name="m.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return load_mission(path)


@pytest.mark.parametrize("yaw_enu,heading", [(0, 90), (90, 0), (180, 270), (-90, 180), (60, 30), (-45, 135),
                                             (270, 180), (359, 91)])
def test_yaw_enu_becomes_ned_heading_in_0_360(tmp_path, yaw_enu, heading):
    plan = load_yaml(tmp_path, f"name: y\nitems:\n  - {{pos: [1, 2, 3], yaw_deg: {yaw_enu}}}\n")
    assert plan.items[0].param4 == heading


def test_item_types_and_fields(tmp_path):
    plan = load_yaml(tmp_path, """\
name: all
default_yaw_deg: 0
params: {MPC_XY_CRUISE: 3, NAV_ACC_RAD: 0.5}
items:
  - {type: takeoff, pos: [1, 2, 3]}
  - {pos: [10, 20, 5], hold_s: 2, accept_m: 0.3, yaw_deg: 90}
  - {type: speed, speed_m_s: 2.5}
  - {type: loiter, pos: [-1, -2, 4], hold_s: 7}
  - {type: rtl}
  - {type: land}
""")
    assert plan.params == {"MPC_XY_CRUISE": 3.0, "NAV_ACC_RAD": 0.5}
    tk, wp, sp, lo, rtl, land = plan.items
    assert (tk.command, tk.x, tk.y, tk.z, tk.param4) == (NAV_TAKEOFF, 2, 1, -3, 90)
    assert (wp.x, wp.y, wp.z, wp.param1, wp.param2, wp.param4) == (20, 10, -5, 2, 0.3, 0)
    assert (sp.command, sp.frame, sp.param1, sp.param2, sp.param3) == (DO_CHANGE_SPEED, FRAME_MISSION, 1, 2.5, -1)
    assert (lo.command, lo.x, lo.y, lo.z, lo.param1, lo.param4) == (NAV_LOITER_TIME, -2, -1, -4, 7, 90)
    assert (rtl.command, rtl.frame) == (NAV_RETURN_TO_LAUNCH, FRAME_MISSION)
    assert (land.x, land.y, land.z) == (0, 0, 0)    # after rtl the vehicle is at home
    assert "sets MPC_XY_CRUISE=3 NAV_ACC_RAD=0.5" in describe(plan)


def test_global_yaml_mission(tmp_path):
    plan = load_yaml(tmp_path, """\
name: g
frame: global
home: [47.397742, 8.545594, 488]
takeoff_alt_m: 10
items:
  - {pos: [47.3978, 8.5457, 12], hold_s: 1}
  - {type: land}
""")
    tk, wp, land = plan.items
    assert plan.home == (47.397742, 8.545594, 488.0)
    assert (tk.frame, tk.x, tk.y, tk.z) == (FRAME_GLOBAL_RELATIVE_ALT, 47.397742, 8.545594, 10)
    assert (wp.frame, wp.x, wp.y, wp.z) == (FRAME_GLOBAL_RELATIVE_ALT, 47.3978, 8.5457, 12)
    assert (land.x, land.y, land.z) == (47.3978, 8.5457, 0)


# -- bad YAML files -----------------------------------------------------------------------------
BASE_YAML = """\
name: test
trajectory: waypoints
takeoff_alt_m: 2
items:
  - pos: [1, 2, 3]
    hold_s: 1
  - type: land
"""


@pytest.mark.parametrize("old,new,line,expect", [
    ("name: test\n", "", 1, ["name", "missing required key"]),
    ("    hold_s: 1", "    hodl_s: 1", 6, ["items[0].hodl_s", "unknown key", "did you mean hold_s"]),
    ("trajectory: waypoints", "trajectroy: waypoints", 2, ["trajectroy", "did you mean trajectory"]),
    ("    hold_s: 1", "    hold_s: .nan", 6, ["items[0].hold_s", "NaN"]),
    ("    hold_s: 1", "    hold_s: -1", 6, ["items[0].hold_s", "must be >= 0", "-1"]),
    ("pos: [1, 2, 3]", "pos: [1, 2]", 5, ["items[0].pos", "3 numbers", "[east, north, up]"]),
    ("pos: [1, 2, 3]", "pos: [1, .nan, 3]", 5, ["items[0].pos", "NaN"]),
    ("type: land", "type: lnd", 7, ["items[1].type", "unknown name 'lnd'", "waypoint"]),
    ("  - type: land", "  - {type: land, hold_s: 2}", 7, ["items[1].hold_s", "not used by a land item"]),
    ("items:\n  - pos: [1, 2, 3]\n    hold_s: 1\n  - type: land\n", "items: []\n", 4, ["items", "must not be empty"]),
    ("takeoff_alt_m: 2", "takeoff_alt_m: 0", 3, ["takeoff_alt_m", "must be > 0"]),
    ("trajectory: waypoints", "trajectory: spline", 2, ["trajectory", "timed-spline"]),
    ("trajectory: waypoints", "trajectory: timed-spline\nstart_at_s: -1", 3, ["start_at_s", "must be >= 0"]),
    ("trajectory: waypoints", "start_at_s: 5", 2, ["start_at_s", "only timed"]),
    ("    hold_s: 1", "    hold_s: 0\n    yaw_deg: 400", 7, ["items[0].yaw_deg", "must be <= 360"]),
    ("  - type: land", "  - {type: speed, speed_m_s: 0}", 7, ["items[1].speed_m_s", "must be > 0"]),
    ("  - type: land", "  - {type: takeoff, alt_m: 3}", 7, ["items[1].type", "takeoff_alt_m already"]),
    ("name: test", "name: test\nparams: {MPC_XY_CRUISE: .nan}", 2, ["params.MPC_XY_CRUISE", "NaN"]),
    ("name: test", "name: test\nparams: {A_VERY_LONG_PARAM_NAME: 1}", 2, ["params.A_VERY_LONG_PARAM_NAME", "16"]),
    ("name: test", "name: test\nparams: {MIS_TRAJ: 2}", 2, ["params.MIS_TRAJ", "trajectory"]),
    ("name: test", "name: test\nparams: {MIS_START_T: 2}", 2, ["params.MIS_START_T", "start_at_s"]),
    ("name: test", "name: test: x", 1, ["not valid YAML"]),
])
def test_bad_yaml_names_file_field_and_line(tmp_path, old, new, line, expect):
    assert old in BASE_YAML
    path = tmp_path / "bad.yaml"
    path.write_text(BASE_YAML.replace(old, new, 1))
    msg = error_of(path)
    assert msg.startswith(f"{path}:{line}: "), msg
    for part in expect:
        assert part in msg, msg


def test_timed_items_need_a_positive_hold(tmp_path):
    path = tmp_path / "t.yaml"
    path.write_text("name: t\ntrajectory: timed-spline\nitems:\n  - {pos: [0, 0, 1], hold_s: 1}\n"
                    "  - {pos: [1, 0, 1]}\n")
    msg = error_of(path)
    assert f"{path}:5: items[1].hold_s: must be > 0 in a timed-spline mission" in msg


def test_yaml_item_refused_by_check_item_reports_its_line(tmp_path):
    path = tmp_path / "g.yaml"
    path.write_text("name: g\nframe: global\nitems:\n  - {pos: [47.4, 8.5, 5]}\n  - {pos: [95, 8.5, 5]}\n")
    msg = error_of(path)
    assert f"{path}:5: items[1].pos: latitude must be in [-90, 90]" in msg


def test_global_takeoff_without_home_is_refused(tmp_path):
    path = tmp_path / "g.yaml"
    path.write_text("name: g\nframe: global\ntakeoff_alt_m: 5\nitems:\n  - {pos: [47.4, 8.5, 5]}\n")
    assert "g.yaml:3: takeoff_alt_m: a global takeoff needs a position" in error_of(path)


def test_unknown_extension_and_missing_file(tmp_path):
    path = tmp_path / "m.json"
    path.write_text("{}")
    assert "unknown mission file type '.json'" in error_of(path)
    assert "cannot read" in error_of(tmp_path / "nope.yaml")


# -- bad .plan files ----------------------------------------------------------------------------
PLAN = (MISSIONS / "square.plan").read_text()


def bad_plan(tmp_path, old: str, new: str) -> tuple[Path, str]:
    assert old in PLAN
    text = PLAN.replace(old, new, 1)
    path = tmp_path / "bad.plan"
    path.write_text(text)
    return path, text


def test_plan_unsupported_command_names_the_item_and_number(tmp_path):
    path, text = bad_plan(tmp_path, '"command": 16', '"command": 201')
    msg = error_of(path)
    line = line_of(text, '"command": 201')
    assert msg.startswith(f"{path}:{line}: mission.items[1].command: command 201 is not supported"), msg


def test_plan_complex_item_is_refused(tmp_path):
    path, text = bad_plan(tmp_path, '"doJumpId": 2,', '"complexItemType": "survey", "doJumpId": 2,')
    old = '"type": "SimpleItem"'
    second = text.index(old, text.index(old) + 1)
    text = text[:second] + '"type": "ComplexItem"' + text[second + len(old):]
    path.write_text(text)
    msg = error_of(path)
    line = line_of(text, '"type": "ComplexItem"')
    assert msg.startswith(f"{path}:{line}: mission.items[1].type: "), msg
    assert "ComplexItem (survey) is not supported" in msg and "expand it" in msg and "QGC" in msg


def test_plan_nonempty_geofence_and_rally_are_refused(tmp_path):
    path, text = bad_plan(tmp_path, '"polygons": []',
                          '"polygons": [{"inclusion": true, "polygon": [[47.39, 8.54], [47.40, 8.54], '
                          '[47.40, 8.55]], "version": 1}]')
    msg = error_of(path)
    line = line_of(text, '"polygons"')
    assert msg.startswith(f"{path}:{line}: geoFence.polygons: "), msg
    assert "geofence" in msg
    path, text = bad_plan(tmp_path, '"points": []', '"points": [[47.39, 8.54, 10]]')
    assert "rallyPoints.points: the vehicle refuses rally point missions" in error_of(path)


def test_plan_null_params_are_nan_and_bad_params_name_their_element(tmp_path):
    # the takeoff's param4 (yaw) is null in the committed file
    assert math.isnan(load_mission(MISSIONS / "square.plan").items[0].param4)
    # a null hold time becomes NaN, which the vehicle refuses: the item is named
    wp_params = '"params": [\n                    0,\n                    1,'
    path, text = bad_plan(tmp_path, wp_params, wp_params.replace("0,", "null,", 1))
    msg = error_of(path)
    assert "mission.items[1]: param1 (hold time)" in msg, msg
    # a string where a number belongs names params[4] and its own line
    path, text = bad_plan(tmp_path, "47.397787,", '"north",')
    msg = error_of(path)
    line = line_of(text, '"north"')
    assert msg.startswith(f"{path}:{line}: mission.items[1].params[4]: "), msg
    assert "must be a finite number or null" in msg


@pytest.mark.parametrize("old,new,expect", [
    ('"version": 1\n}', '"version": 3\n}', ["version", "unsupported version 3; expected 1"]),
    ('"version": 2\n    },\n    "rallyPoints"', '"version": 1\n    },\n    "rallyPoints"',
     ["mission.version", "expected 2"]),
    ('"fileType": "Plan"', '"fileType": "GeoFence"', ["fileType", '"Plan"']),
    ('0,\n                    null,\n                    47.397742,', '47.397742,',    # drop two params
     ["mission.items[0].params", "7 numbers"]),
    ('"frame": 3', '"frame": 7', ["mission.items[0]", "frame 7 is not supported"]),
    ('"autoContinue": true', '"autoContinue": 1', ["mission.items[0].autoContinue", "true or false"]),
    ('"cruiseSpeed": 15,', '"cruiseSpeed": 15', ["not valid JSON", "expected ','"]),
    ('"items": [', '"items": [,', ["not valid JSON", "unexpected character ','"]),
])
def test_bad_plans_name_file_field_and_line(tmp_path, old, new, expect):
    path, text = bad_plan(tmp_path, old, new)
    msg = error_of(path)
    assert msg.split(":")[1].isdigit(), msg
    for part in expect:
        assert part in msg, msg


def test_plan_empty_mission_is_refused(tmp_path):
    plan = json.loads(PLAN)
    plan["mission"]["items"] = []
    path = tmp_path / "empty.plan"
    path.write_text(json.dumps(plan, indent=4))
    assert "mission.items: is empty" in error_of(path)


# -- bad WPL files ------------------------------------------------------------------------------
WPL = (MISSIONS / "square.waypoints").read_text()


def bad_wpl(tmp_path, text: str) -> Path:
    path = tmp_path / "bad.waypoints"
    path.write_text(text)
    return path


def test_wpl_bad_header(tmp_path):
    path = bad_wpl(tmp_path, WPL.replace("QGC WPL 110", "QGC WPL 120"))
    assert f"{path}:1: header: expected 'QGC WPL 110'" in error_of(path)


def test_wpl_bad_column_count(tmp_path):
    lines = WPL.splitlines(keepends=True)
    lines[2] = lines[2].replace("\t1\n", "\n")
    path = bad_wpl(tmp_path, "".join(lines))
    assert f"{path}:3: columns: expected 12" in error_of(path)


def test_wpl_non_sequential_index(tmp_path):
    lines = WPL.splitlines(keepends=True)
    lines[2] = "2" + lines[2][1:]
    path = bad_wpl(tmp_path, "".join(lines))
    assert f"{path}:3: INDEX: expected 1, got 2" in error_of(path)


@pytest.mark.parametrize("col,value,expect", [
    (3, "201", "COMMAND: command 201 is not supported"),
    (4, "abc", "PARAM1: must be a number, got 'abc'"),
    (2, "3.0", "FRAME: must be an integer"),
    (8, "95", "items[1]: latitude must be a finite number in [-90, 90]"),
    (11, "2", "AUTOCONTINUE: must be 0 or 1"),
])
def test_wpl_bad_values_name_line_and_column(tmp_path, col, value, expect):
    lines = WPL.splitlines(keepends=True)
    cols = lines[2].rstrip("\n").split("\t")
    cols[col] = value
    lines[2] = "\t".join(cols) + "\n"
    path = bad_wpl(tmp_path, "".join(lines))
    assert f"{path}:3: {expect}" in error_of(path)


def test_wpl_by_header_with_any_extension_and_blank_lines(tmp_path):
    path = tmp_path / "mission.mavproxy"
    path.write_text(WPL.replace("\n1\t", "\n\n# a comment\n1\t", 1))
    plan = load_mission(path)
    assert len(plan.items) == 6 and plan.name == "mission"


def test_a_failures_list_reads_unquoted_off_and_names_bad_entries(tmp_path):
    from quadcommon import failures as fl
    path = tmp_path / "f.yaml"
    path.write_text("name: f\nfailures:\n  - {t_s: 30, unit: mag, type: off}\n"
                    "  - {t_s: 20, unit: gps, type: wrong, offset_m: [0, 50, 0]}\n"
                    "  - {t_s: 25, unit: motor, type: 'off', instance: 3}\n"
                    "items:\n  - {pos: [0, 0, 2], hold_s: 1}\n")
    got = load_mission(path).failures
    assert [(s.t_s, s.failure.unit, s.failure.kind, s.failure.instance) for s in got] == [
        (20.0, fl.Unit.GPS, fl.Kind.WRONG, 0), (25.0, fl.Unit.MOTOR, fl.Kind.OFF, 3), (30.0, fl.Unit.MAG, fl.Kind.OFF, 0)]
    assert got[0].failure.offset_ned_m == (0.0, 50.0, 0.0)
    for entry, words in (("{t_s: 5, unit: mag, type: wrong}", "failures[0].type: failure 'wrong' is not simulated"),
                         ("{t_s: 5, unit: motor, type: off}", "failures[0].instance: motor failure needs"),
                         ("{t_s: 5, unit: lidar, type: off}", "failures[0].unit"),
                         ("{t_s: 5, unit: mag, type: off, offset_m: [1, 2, 3]}", "only a GPS 'wrong' failure")):
        path.write_text(f"name: f\nfailures:\n  - {entry}\nitems:\n  - {{pos: [0, 0, 2], hold_s: 1}}\n")
        assert "f.yaml:3" in error_of(path) and words in error_of(path), error_of(path)
