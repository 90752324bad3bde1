"""Sweeps over failure schedules and realistic sensing: the runner applies a failure at its
simulated time, the `failures` axis flies every schedule on the same draw and a failure changes
the outcome, the EKF sensor profiles imply the EKF, and specs that cannot be flown as written
are refused naming the field."""
import json
from pathlib import Path

import numpy as np
import pytest

from closedloop.runner import run
from closedloop.sweep import axes as ax
from closedloop.sweep import load_spec, run_sweep
from closedloop.sweep.__main__ import main
from closedloop.sweep.store import RESULTS
from quadcommon import failures as fl

ROOT = Path(__file__).resolve().parents[1]
MOTOR2_OFF_1S = (fl.Scheduled(1.0, fl.Failure(fl.Unit.MOTOR, fl.Kind.OFF, 2)),)


def test_the_runner_applies_a_failure_at_its_simulated_time_and_not_before():
    base = run("iris", "ladrc", "hover", duration_s=4.0)
    lost = run("iris", "ladrc", "hover", duration_s=4.0, failures=MOTOR2_OFF_1S)
    before = lost.t < 1.0
    assert before.sum() == 500                                    # ticks before t = 1 s
    assert np.array_equal(base.pos[: before.sum()], lost.pos[before])
    assert np.array_equal(base.thrust_n[: before.sum()], lost.thrust_n[before])
    # no failsafe in the runner: a quadrotor with a dead motor is lost (measured: at 3.6 s)
    assert base.status == "ok" and lost.status == "diverged" and 2.0 < lost.t[-1] < 4.0
    assert lost.meta["failures"] == [(1.0, "motor", "off", 2)]


def test_the_runner_refuses_failures_it_cannot_apply():
    gps_off = (fl.Scheduled(1.0, fl.Failure(fl.Unit.GPS, fl.Kind.OFF)),)
    with pytest.raises(ValueError, match="gps failure needs estimator='ekf'"):
        run("iris", "ladrc", "hover", duration_s=0.1, failures=gps_off)
    with pytest.raises(ValueError, match="battery is simulated by the flight controller"):
        run("iris", "ladrc", "hover", duration_s=0.1,
            failures=(fl.Scheduled(1.0, fl.Failure(fl.Unit.BATTERY, fl.Kind.OFF)),))
    with pytest.raises(ValueError, match="paper-literal mode has no motors"):
        run("paper", "ladrc", "hover", duration_s=0.1, mode="paper-literal", failures=MOTOR2_OFF_1S)
    with pytest.raises(ValueError, match="motor failure needs the motor's instance"):
        run("iris", "ladrc", "hover", duration_s=0.1,
            failures=(fl.Scheduled(1.0, fl.Failure(fl.Unit.MOTOR, fl.Kind.OFF, 0)),))


def test_named_sensing_and_failures_map_onto_run_keywords():
    assert ax.run_keywords({"sensors": "px4-gz"}) == dict(estimator="ekf", sensors="px4-gz")
    assert ax.run_keywords({"estimator": "ekf"}) == dict(estimator="ekf", sensors="px4-gz")
    assert ax.run_keywords({"estimator": "ekf", "sensors": "harsh"}) == dict(estimator="ekf", sensors="harsh")
    assert ax.run_keywords({"sensors": "mocap"}) == dict(noise_pos_m=0.001, noise_att_rad=0.0005)
    kw = ax.run_keywords({"sensors": "adis16448", "failures": "gps-wrong-10s", "delay_s": 0.01})
    (e,) = kw["failures"]
    assert (e.t_s, e.failure.unit, e.failure.kind) == (10.0, fl.Unit.GPS, fl.Kind.WRONG)
    assert kw["meas_delay_s"] == 0.01 and kw["estimator"] == "ekf"
    assert ax.run_keywords({"failures": "none"}) == {}
    for name, kw in ax.NAMED["failures"].items():              # every schedule is one the runner takes
        for e in kw.get("failures", ()):
            assert fl.check(e.failure.unit, e.failure.kind, e.failure.instance) is None, name


def test_the_shipped_specs_pair_realistic_and_white_noise_sensing_and_exclude_noise_on_the_ekf():
    rob = load_spec(ROOT / "sweeps" / "robustness.yaml").runs()
    assert len(rob) == 1600
    by_draw = {}
    for r in rob:
        by_draw.setdefault((r.params["draw"], r.params["controller"]), []).append(r.params)
    for pair in by_draw.values():          # the same vehicle, wind and seed with either sensing
        assert sorted(p["axes"]["sensors"] for p in pair) == ["mocap-noisy", "px4-gz"]
        a, b = ({k: v for k, v in p["axes"].items() if k != "sensors"} for p in pair)
        assert a == b and pair[0]["seed"] == pair[1]["seed"]
    sen = load_spec(ROOT / "sweeps" / "sensing.yaml").runs()
    assert len(sen) == (6 * 3 + 4 * 3) * 3 * 4
    assert all(r.params["axes"]["noise_pos_m"] == 0.0 for r in sen if ax.on_ekf(r.params["axes"]))
    fail = load_spec(ROOT / "sweeps" / "failures.yaml").runs()
    assert len(fail) == 7 * 3 * 4 and all(ax.on_ekf(r.params["axes"]) for r in fail)


SPEC = """\
name: fail
cases: [spiral-wind]
controllers: [smc-aladrc]
seed: 3
axes:
  sensors: px4-gz
  failures: {grid: [none, gps-off-10s, motor1-off-10s]}
metrics: [rmse5_m, rmse_m]
"""


def test_the_failures_axis_flies_each_schedule_on_the_same_draw_and_a_failure_changes_the_outcome(tmp_path):
    p = tmp_path / "fail.yaml"
    p.write_text(SPEC)
    outcome = run_sweep(load_spec(p), tmp_path / "o", engine="pool", jobs=2, plots=False, progress=False,
                        log=lambda m: None)
    assert outcome.flown == 3
    recs = {}
    for line in (tmp_path / "o" / RESULTS).read_text().splitlines():
        r = json.loads(line)
        recs[r["params"]["axes"]["failures"]] = r
    assert set(recs) == {"none", "gps-off-10s", "motor1-off-10s"}
    params = [{k: v for k, v in r["params"].items() if k != "axes"} for r in recs.values()]
    assert params[0] == params[1] == params[2]                     # same draw, seed, controller
    none, gps, motor = recs["none"], recs["gps-off-10s"], recs["motor1-off-10s"]
    assert none["outcome"] == "ok" and gps["outcome"] == "ok"
    # ten seconds of dead reckoning after GPS loss: measured 2.9x the RMS error of the same flight
    # with GPS (0.154 m against 0.052 m after t = 5 s; the flights are deterministic)
    assert gps["metrics"]["rmse5_m"] > 2.0 * none["metrics"]["rmse5_m"]
    # no failsafe: a dead motor loses the vehicle (measured 2.4 s after the failure)
    assert motor["outcome"] == "diverged"
    t_lost = float(motor["reason"].split("t = ")[1].split(" s")[0])
    assert 10.0 < t_lost < 14.0
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    lost = {g["group"].get("failures"): g["controllers"]["smc-aladrc"]["rmse5_m"]["diverged"] for g in s["groups"]}
    assert lost == {"none": 0, "gps-off-10s": 0, "motor1-off-10s": 1, None: 1}


# (axes and what follows, the line the error must name (a substring of it), the message)
BAD = [
    ("  failures: gps-of\n", "failures:",
     "axes.failures: unknown failure schedule 'gps-of'; expected one of none, gps-off-10s"),
    ("  failures: {uniform: [0, 1]}\n", "failures:", "axes.failures.uniform: failures takes a constant or a grid"),
    ("  failures: gps-off-10s\n", "failures:",
     "axes.failures: 'gps-off-10s' fails the gps, and only the EKF flies on sensors"),
    ("  failures: motor1-off-10s\nduration_s: 8\n", "failures:",
     "axes.failures: 'motor1-off-10s' happens at t = 10 s, but the flight lasts 8 s"),
    ("  sensors: px4-gz\n  noise_pos_m: 0.01\n", "noise_pos_m:",
     "axes.noise_pos_m: white noise on the true state does not apply to runs on the EKF"),
    ("  estimator: ekf\n  sensors: mocap\n", "sensors:",
     "axes.sensors: 'mocap' is white noise on the true state, which the EKF does not fly on"),
    ("  estimator: truth\n  sensors: harsh\n", "sensors:", "axes.sensors: 'harsh' is a sensor profile, flown on the EKF"),
    ("  sensors: {grid: [mocap, px4-gz]}\n  noise_pos_m: {grid: [0, 0.01]}\n", "noise_pos_m:",
     "axes.noise_pos_m: white noise on the true state does not apply to runs on the EKF (sensors 'px4-gz')"),
    ("  sensors: {grid: [mocap, px4-gz]}\nexclude:\n  - {mass_scale: 1.0}\n", "{mass_scale",
     "exclude[0].mass_scale: not a grid axis of this spec (grid axes: sensors)"),
    ("  sensors: {grid: [mocap, px4-gz]}\nexclude:\n  - {sensors: harsh}\n", "{sensors",
     "exclude[0].sensors: 'harsh' is not one of the grid's values (mocap, px4-gz)"),
    ("  sensors: {grid: [mocap, px4-gz]}\nexclude:\n  - {sensors: [mocap, px4-gz]}\n", "- {sensors",
     "exclude: leaves no grid point to fly"),
]
HEAD = "name: bad\ncases: [spiral-wind]\ncontrollers: [smc-aladrc]\nmetrics: [rmse_m]\naxes:\n"


@pytest.mark.parametrize("axes,marker,message", BAD)
def test_a_spec_that_cannot_be_flown_as_written_exits_2_naming_the_field(tmp_path, capsys, axes, marker, message):
    text = HEAD + axes
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(SystemExit) as exc:
        main([str(p), "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    line = next(i for i, t in enumerate(text.splitlines(), 1) if marker in t)
    assert f"bad.yaml:{line}: {message}" in err[0], err[0]
    assert not (tmp_path / "o").exists()
