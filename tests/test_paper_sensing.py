"""scripts/paper with sensing (closedloop.paper, closedloop.report): every physical case is flown
on the truth and on the px4-gz sensors and the EKF, the report puts both side by side for every
controller over two windows (t > 2 s and t > 5 s), and every figure in the EKF column is of the
vehicle's TRUE state, not of the estimate the controller flew on.

In process, eight 20 s spiral flights on iris at 500 Hz (four controllers, truth and EKF)."""
import dataclasses
import re

import numpy as np
import pytest

from closedloop.cases import CONTROLLERS, label
from closedloop.metrics import evaluate, tracking
from closedloop.paper import EKF_SENSORS, RunSpec, execute, protocol
from closedloop.report import _mm, write_report


def test_the_protocol_flies_every_physical_run_on_the_truth_and_on_the_ekf():
    specs = protocol()
    main = [s for s in specs if s.mode == "physical" and s.gains is None and s.observer is None
            and not s.noise_pos_m]
    key = lambda s: (s.case, s.airframe, s.controller, s.gain_scale, s.rate_hz)
    truth = {key(s) for s in main if s.estimator == "truth"}
    ekf = {key(s) for s in main if s.estimator == "ekf"}
    assert truth == ekf and len(truth) == 2 * (3 + 4) * len(CONTROLLERS)     # 2 rates, iris 3 + paper 4 cases
    assert {s.sensors for s in specs if s.estimator == "ekf"} == {EKF_SENSORS}
    # the paper-literal mode reproduces a model without sensors: truth only
    assert {s.estimator for s in specs if s.mode == "paper-literal"} == {"truth"}
    assert not [s for s in protocol(ekf_rates=()) if s.estimator != "truth"]


@pytest.fixture(scope="module")
def spiral():
    """entries and traces of the calm spiral on iris at 500 Hz, every controller, both estimators."""
    specs = [RunSpec("spiral", "iris", c, k, "physical", 500.0, estimator=est, keep_trace=True)
             for c, k in CONTROLLERS for est in ("truth", "ekf")]
    done = [execute(s) for s in specs]
    return {(s.controller, s.gain_scale, s.estimator): r for s, r in zip(specs, done)}


@pytest.fixture(scope="module")
def report(spiral, tmp_path_factory):
    path = tmp_path_factory.mktemp("paper") / "report.md"
    write_report(path, [e for e, _ in spiral.values()])
    return path.read_text()


def _spiral_table(report):
    """The iris 500 Hz spiral table: its header and {controller label: cells}."""
    section = report.split("### `iris` airframe, physical, 500 Hz")[1].split("**spiral**")[1]
    rows = section.strip().split("\n\n")[0].splitlines()        # up to the table's end
    cells = lambda line: [c.strip() for c in line.strip("|").split("|")]
    body = {}
    for line in rows[2:]:
        c = cells(line)
        body[c[0]] = c[1:]
    return cells(rows[0]), body


def test_the_report_shows_truth_and_ekf_side_by_side_over_both_windows(report):
    head, body = _spiral_table(report)
    assert head[1:5] == ["RMSE x / y / z, mm, t > 2 s: truth", "EKF px4-gz",
                         "RMSE x / y / z, mm, t > 5 s: truth", "EKF px4-gz"]
    assert set(body) == {label(c, k) for c, k in CONTROLLERS}
    number = re.compile(r"^[\d.]+ / [\d.]+ / [\d.]+$")
    for cells in body.values():
        assert all(number.match(c) for c in cells[:4]), cells
    # the verdicts on sensing are there, judged from the EKF runs
    assert "Which of the paper's claims survive realistic sensing" in report
    assert re.search(r"better tracking than LADRC on the calm spiral: (does not survive|survives)", report)
    assert "After t = 5 s the three LADRC variants track to" in report


def test_the_ekf_column_is_of_the_true_state(spiral, report):
    entry, tr = spiral[("smc-aladrc", 1.0, "ekf")]
    assert (entry["estimator"], entry["sensors"]) == ("ekf", EKF_SENSORS)
    # the trace keeps the truth and the estimate apart (the old runner recorded the estimate as pos)
    assert np.sqrt(np.mean((tr.est_pos - tr.pos)[tr.t > 2.0] ** 2)) > 0.01
    for t_from, key in ((2.0, "rmse_m"), (5.0, "rmse_from_5s_m")):
        true, _ = tracking(tr, t_from)
        seen, _ = tracking(dataclasses.replace(tr, pos=tr.est_pos), t_from)
        assert entry[key] == true
        assert abs(seen["x"] - true["x"]) > 0.002, (seen, true)     # the two differ visibly
    _, body = _spiral_table(report)
    r = entry["rmse_m"]
    assert body["SMC&A-LADRC"][1] == " / ".join(_mm(r[a]) for a in "xyz")
    # the estimate's own error is reported beside it, against the same truth
    est = entry["estimation"]["pos_m"]
    assert est["x"] == pytest.approx(np.sqrt(np.mean((tr.est_pos - tr.pos)[tr.t > 2.0, 0] ** 2)), abs=1e-6)


def test_metrics_ignore_what_the_controller_measured(spiral):
    """evaluate() reads the true state only: replacing the estimate changes nothing, replacing the
    position changes the figures."""
    _, tr = spiral[("ladrc", 1.0, "ekf")]
    rng = np.random.default_rng(0)
    junk = dataclasses.replace(tr, est_pos=tr.est_pos + rng.normal(0, 1.0, tr.est_pos.shape))
    a, b = evaluate(tr, "spiral"), evaluate(junk, "spiral")
    assert (a["rmse_m"], a["rmse_from_5s_m"], a["max_err_m"]) == (b["rmse_m"], b["rmse_from_5s_m"], b["max_err_m"])
    moved = evaluate(dataclasses.replace(tr, pos=tr.est_pos), "spiral")
    assert moved["rmse_m"] != a["rmse_m"]


def test_the_ekf_costs_every_controller_tracking(spiral):
    """Measured (x RMSE, t > 2 s, truth -> EKF): SMC&A-LADRC 2.6 -> 37.8 mm, LADRC 3.2 -> 38.8,
    x1.3 2.7 -> 37.7, PID 9.7 -> 42.2; the EKF's x error is about 26 mm RMS. Bands: about 2x."""
    for (c, k, est), (e, _) in spiral.items():
        assert not e["diverged"], (c, k, est)
        if est == "ekf":
            assert 0.015 < e["estimation"]["pos_m"]["x"] < 0.055, (c, e["estimation"])
            assert 0.025 < e["rmse_m"]["x"] < 0.085, (c, e["rmse_m"])
            assert e["rmse_m"]["x"] > 3 * spiral[(c, k, "truth")][0]["rmse_m"]["x"]
