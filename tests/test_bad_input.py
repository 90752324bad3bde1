"""Malformed data files and wrong command lines: a clear message naming the field and the
problem, exit code 2, and no traceback."""
import subprocess
import sys
from pathlib import Path

import pytest

from quadcommon.airframe import AIRFRAME_DIR, load_airframe
from quadcommon.config import ConfigError
from flightstack.control.gains import PRESET_DIR, load_preset
from closedloop.runner import run
from sitl import disturbances

ROOT = Path(__file__).resolve().parents[1]


def _edit(tmp_path, src: Path, old: str, new: str) -> Path:
    text = src.read_text()
    assert old in text
    out = tmp_path / src.name
    out.write_text(text.replace(old, new, 1))
    return out


@pytest.mark.parametrize("old,new,expect", [
    ("mass_kg: 1.5\n", "", ["mass_kg", "missing required key"]),
    ("mass_kg: 1.5", "mass_kg: -1.5", ["mass_kg", "must be > 0", "-1.5", ":4:"]),
    ("mass_kg: 1.5", "mass_kg: .nan", ["mass_kg", "NaN"]),
    ("mass_kg: 1.5", "mas_kg: 1.5", ["mas_kg", "unknown key", "did you mean mass_kg"]),
    ("thrust_max_n: 6.0", "thrust_max_n: 3.0", ["thrust_max_n", "cannot lift"]),
    ("yaw_sign: -1}", "yaw_sign: 2}", ["rotors[0].yaw_sign", "must be 1 or -1"]),
    ("inertia_kg_m2: [0.0348, 0.0459, 0.0977]", "inertia_kg_m2: [0.0348, 0.0459]", ["inertia_kg_m2", "list of 3"]),
    ("name: iris", "name: [iris", ["not valid YAML"]),
])
def test_bad_airframe_files_name_field_and_problem(tmp_path, old, new, expect):
    path = _edit(tmp_path, AIRFRAME_DIR / "iris.yaml", old, new)
    with pytest.raises(ConfigError) as exc:
        load_airframe(str(path))
    msg = str(exc.value)
    assert str(path) in msg
    for part in expect:
        assert part in msg, msg


@pytest.mark.parametrize("old,new,expect", [
    ("  x: {wc: 1.5, w0: 20, td_r: 2.0, td_h: 0.2}\n", "", ["channels.x", "missing required section"]),
    ("x: {wc: 1.5, w0: 20", "x: {wc: 1.5, w0: -20", ["channels.x.w0", "must be >= 0.1"]),
    ("x: {wc: 1.5, w0: 20", "x: {wc: .nan, w0: 20", ["channels.x.wc", "NaN"]),
    ("x: {wc: 1.5, w0: 20", "x: {wc: 1.5, omega0: 20", ["channels.x.omega0", "unknown key"]),
    ("  kappa: 0.3", "  kapa: 0.3", ["smc.kapa", "unknown key"]),
    ("kp_range: [0.6, 1.3]", "kp_range: [1.1, 1.3]", ["adaptive.kp_range", "must contain 1"]),
])
def test_bad_gain_files_name_field_and_problem(tmp_path, old, new, expect):
    path = _edit(tmp_path, PRESET_DIR / "iris.yaml", old, new)
    with pytest.raises(ConfigError) as exc:
        load_preset(str(path))
    msg = str(exc.value)
    for part in expect:
        assert part in msg, msg


def test_unknown_names_are_rejected_with_the_choices():
    with pytest.raises(ConfigError, match="unknown airframe 'hexa'.*iris, paper"):
        load_airframe("hexa")
    with pytest.raises(ConfigError, match="unknown gain preset 'fast'"):
        load_preset("fast")
    with pytest.raises(ConfigError, match="unknown disturbance 'storm'"):
        disturbances.from_name("storm")
    with pytest.raises(ValueError, match="unknown cascade 'lqr'.*smc-aladrc, ladrc, pid"):
        run("iris", "lqr", "spiral", duration_s=0.1)
    with pytest.raises(ValueError, match="integer multiple"):
        run("iris", "ladrc", "spiral", control_hz=300.0, duration_s=0.1)


def test_disturbance_file(tmp_path):
    good = tmp_path / "d.yaml"
    good.write_text("disturbance:\n  - {type: wind, velocity_m_s: [1, 2, 0]}\n  - {type: step, t_s: 3, accel: [0, 0, 1]}\n")
    d = disturbances.load(str(good))
    assert d.wind(0.0) == (1.0, 2.0, 0.0) and d.accel(3.5)[2] == 1.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("disturbance:\n  type: gusts\n  sigma_m_s: -1\n")
    with pytest.raises(ConfigError, match=r"bad.yaml:3: disturbance.sigma_m_s: must be >= 0"):
        disturbances.load(str(bad))


def _cli(*args):
    return subprocess.run([sys.executable, *args], cwd=ROOT, capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("args,expect", [
    (["-m", "closedloop", "--controller", "lqr"], "invalid choice: 'lqr'"),
    (["-m", "closedloop", "--rate-hz", "-5"], "positive"),
    (["-m", "closedloop", "--airframe", "hexa"], "unknown airframe 'hexa'"),
    (["-m", "closedloop", "--disturbance", "storm"], "unknown disturbance 'storm'"),
    (["-m", "closedloop", "--bogus"], "unrecognized arguments: --bogus"),
    (["-m", "closedloop.paper"], "--out"),
    (["-m", "groundstation.bench", "--bogus"], "unrecognized arguments: --bogus"),
    (["-m", "closedloop.paper", "--out", "/tmp/x", "--rates", "300"], "--rates"),
])
def test_bad_command_lines_exit_2_with_one_line(args, expect):
    r = _cli(*args)
    assert r.returncode == 2, r
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert expect in lines[0] and "Traceback" not in r.stderr
