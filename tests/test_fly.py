"""scripts/fly flying the committed missions through the real pair over UDP, on the EKF and the
px4-gz sensors, and the headless autostart's determinism. Bands over simulated time, about 2.5
times what was measured (in the comments), against the plant's ground truth and the paper's own
equation, not only what the vehicle reports about itself."""
import csv
import json

import numpy as np
import pytest

from closedloop.cases import spiral
from quadcommon.missionfile import load_mission
from tests.sitl_harness import ROOT, Pair, run_cli

pytestmark = pytest.mark.slow


def fly(tmp_path, mission, *extra, timeout=180):
    out = tmp_path / "out"
    r = run_cli("-m", "groundstation.fly", mission, "--launch", "--speed", "max", "--quiet", "--no-plots",
                "--out", str(out), *extra, timeout=timeout)
    m = json.loads((out / "metrics.json").read_text()) if (out / "metrics.json").exists() else None
    return r, m, out


def test_spiral_on_the_ekf_tracks_eq37_and_estimates_within_bands(tmp_path):
    r, m, out = fly(tmp_path, "missions/spiral.yaml")
    assert r.returncode == 0, r.stderr
    assert m["completed"] and m["trajectory"] == "timed-spline"
    assert m["window_s"][1] - m["window_s"][0] > 15.0           # the 20 s spiral after 3 s to settle
    assert m["samples"] > 500
    # the true position against eq. 37 itself: t = 0 is the file's start_at_s (MIS_START_T)
    t0 = load_mission(ROOT / "missions/spiral.yaml").params["MIS_START_T"]
    rows = [r for r in csv.DictReader((out / "telemetry.csv").open()) if r.get("x_true_m")]
    win = [r for r in rows if t0 + 3.0 <= float(r["t_s"]) <= t0 + 20.0]
    assert len(win) > 500
    err = np.array([[float(r[f"{a}_true_m"]) - spiral(float(r["t_s"]) - t0).pos_enu_m[i]
                     for i, a in enumerate("xyz")] for r in win])
    rmse = np.sqrt(np.mean(err * err, axis=0))
    assert np.all(rmse < 0.05), rmse                              # measured 20/20/15 mm
    assert m["rmse_true_m"]["norm"] < 0.08, m["rmse_true_m"]      # measured 32 mm
    assert m["rmse_m"]["norm"] < 0.045, m["rmse_m"]               # the estimate's: 18 mm
    e = m["estimation"]                                           # estimate minus the plant's truth
    assert e["pos_h_m"]["rms"] < 0.075 and e["pos_v_m"]["rms"] < 0.06     # 25 / 19 mm
    assert e["vel_m_s"]["rms"] < 0.04                             # 0.013 m/s
    assert e["roll_pitch_deg"]["rms"] < 0.15 and e["yaw_deg"]["rms"] < 0.3  # 0.04 / 0.10 deg
    for name in ("flight.tlog", "telemetry.csv"):
        assert (out / name).stat().st_size > 10000


def test_step_timed_step_holds_each_level_within_bands(tmp_path):
    r, m, _ = fly(tmp_path, "missions/step.yaml")
    assert r.returncode == 0, r.stderr
    levels = m["levels"]
    assert [lv["target_m"] for lv in levels] == [[1.2, 1.2, 1.2], [0.2, 0.2, 0.2], [3.7, 3.7, 3.7]]
    # each level is dated where its MISSION_ITEM_REACHED came in the telemetry, on the timed
    # schedule (MIS_START_T = 25 s, 5 s holds); the 20 Hz ATTITUDE stream dates it to 50 ms
    at = [m["reached"][str(lv["seq"])] for lv in levels]
    assert 25.0 - 0.06 <= at[0] < 25.5, at
    assert all(abs(b - a - 5.0) <= 0.06 for a, b in zip(at, at[1:])), at
    for lv, band in zip(levels, (0.07, 0.09, 0.09)):           # true: measured 26 / 36 / 33 mm
        assert lv["max_err_true_m"] < band, lv
    assert m["disarmed"]                                       # the mission ends with a landing


def test_qgc_plan_waypoint_mission_reaches_every_item_and_lands(tmp_path):
    r, m, _ = fly(tmp_path, "missions/square.plan")
    assert r.returncode == 0, r.stderr
    assert m["completed"] and m["disarmed"]
    assert sorted(int(k) for k in m["reached"]) == list(range(m["items"]))


def test_a_bad_mission_file_exits_2_with_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\ntrajectory: timed-spline\nitems:\n  - {pos: [0, 0, .nan], hold_s: 1}\n")
    r = run_cli("-m", "groundstation.fly", str(bad), "--launch", timeout=30)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "bad.yaml:4" in lines[0] and "NaN" in lines[0]


def test_a_failing_mission_exits_1_saying_why(tmp_path):
    p = Pair(plant_args=["--gps-warmup", "100000"], ready=False)
    try:
        r = run_cli("-m", "groundstation.fly", "missions/hover.yaml", "--connect",
                    f"udpin:127.0.0.1:{p.cfg.api_port}", "--ready-timeout", "3", "--quiet", "--no-plots",
                    "--out", str(tmp_path / "o"), timeout=60)
    finally:
        p.close()
    assert r.returncode == 1
    assert "mission failed: the vehicle did not report ready to arm within 3 s" in r.stderr


def test_autostart_flights_on_noisy_sensors_are_identical_run_to_run_and_the_seed_changes_them():
    def flight(seed, speed="max"):
        p = Pair(autostart="missions/hover.yaml", disturbance="gusts", seed=seed, speed=speed, ready=False)
        try:
            p.gcs.wait_text("Disarmed after landing", timeout=90)
            with p.gcs.lock:
                ms = p.gcs._since(0)
            # the record ends at the disarm text: the pair flies on while this thread wakes, and on
            # a busy machine it woke 0.5 s simulated late at --speed 20 (CI: 954 against 935)
            end = next(i for i, m in enumerate(ms)
                       if m.get_type() == "STATUSTEXT" and m.text == "Disarmed after landing")
            return {(m.get_type(), m.time_boot_ms): m.to_dict() for m in ms[:end]
                    if m.get_type() in ("LOCAL_POSITION_NED", "ATTITUDE", "POSITION_TARGET_LOCAL_NED")}
        finally:
            p.close()

    a, b, c = flight(7), flight(7, speed="20"), flight(8)
    common = set(a) & set(b)
    assert len(common) > 0.99 * max(len(a), len(b)) and len(common) > 500
    assert all(a[k] == b[k] for k in common)                   # the same flight, at another speed too
    other = set(a) & set(c)
    assert len(other) > 500 and sum(a[k] != c[k] for k in other) > 0.9 * len(other)   # another seed: another flight
    # and it flew: up to 1.5 m and back
    assert min(v["z"] for (t, _), v in a.items() if t == "LOCAL_POSITION_NED") < -1.4


@pytest.mark.parametrize("mission,rmse_band", [("missions/spiral-wind.yaml", 0.10), ("missions/square.waypoints", 0.11)])
def test_the_other_committed_missions_fly_on_the_ekf_without_divergence(tmp_path, mission, rmse_band):
    # measured: spiral-wind 40 mm true RMSE, square.waypoints 44 mm; estimation 28-29 mm RMS horizontal,
    # velocity 0.017-0.025 m/s, roll/pitch 0.05-0.07 deg, yaw 0.06 deg
    r, m, _ = fly(tmp_path, mission)
    assert r.returncode == 0, r.stderr
    assert m["completed"] and m["disarmed"]
    assert m["rmse_true_m"]["norm"] < rmse_band, m["rmse_true_m"]
    e = m["estimation"]
    assert e["pos_h_m"]["rms"] < 0.09 and e["pos_v_m"]["rms"] < 0.06 and e["vel_m_s"]["rms"] < 0.075
    assert e["roll_pitch_deg"]["rms"] < 0.25 and e["yaw_deg"]["rms"] < 0.2


def test_a_mission_whose_holds_end_before_the_settling_time_has_no_tracking_figures(tmp_path):
    """The window runs from the first item + --settle to the end of the last hold: with a 2 s
    hold and 3 s to settle it is empty, and the one sample that may fall on its instant is not
    a figure (the swarm test's flights printed one, or none, by chance)."""
    from groundstation.flightmetrics import metrics
    from quadcommon import mission as mi
    rows = [dict(t_s=0.02 * k, x_m=1.0, y_m=1.0, z_m=2.01, x_ref_m=1.0, y_ref_m=1.0, z_ref_m=2.0)
            for k in range(1000)]
    for hold, has in ((2, False), (5, True)):
        p = tmp_path / f"hold-{hold}.yaml"
        p.write_text("name: short\ntrajectory: waypoints\nframe: local\ntakeoff_alt_m: 1.5\nitems:\n"
                     f"  - {{pos: [1, 1, 2], hold_s: {hold}, accept_m: 0.3}}\n  - {{type: land}}\n")
        plan = load_mission(p)
        wp = next(k for k, it in enumerate(plan.items) if it.command == mi.NAV_WAYPOINT)
        flight = dict(t_start=0.0, t_end=20.0, reached={wp: 5.0}, complete=True, disarmed=True)
        m = metrics(plan, flight, rows, 3.0)
        assert ("rmse_m" in m) is has, (hold, m)
        if has:         # 8.0 .. 10.0 s
            assert m["samples"] == 101 and m["rmse_m"]["z"] == pytest.approx(0.01)
