"""scripts/fly flying the committed missions through the real pair over UDP, and the headless
autostart's determinism. Bands over simulated time, from the tool's own metrics.json."""
import json

import pytest

from tests.sitl_harness import Pair, run_cli

pytestmark = pytest.mark.slow


def fly(tmp_path, mission, *extra, timeout=180):
    out = tmp_path / "out"
    r = run_cli("-m", "groundstation.fly", mission, "--launch", "--speed", "max", "--quiet", "--no-plots",
                "--out", str(out), *extra, timeout=timeout)
    m = json.loads((out / "metrics.json").read_text()) if (out / "metrics.json").exists() else None
    return r, m, out


def test_spiral_timed_spline_tracks_within_5_cm(tmp_path):
    r, m, out = fly(tmp_path, "missions/spiral.yaml")
    assert r.returncode == 0, r.stderr
    assert m["completed"] and m["trajectory"] == "timed-spline"
    assert m["window_s"][1] - m["window_s"][0] > 15.0           # the 20 s spiral after 3 s to settle
    assert m["samples"] > 500
    assert m["rmse_m"]["norm"] <= 0.05, m["rmse_m"]
    for name in ("flight.tlog", "telemetry.csv"):
        assert (out / name).stat().st_size > 10000


def test_step_timed_step_holds_each_level_within_5_cm(tmp_path):
    r, m, _ = fly(tmp_path, "missions/step.yaml")
    assert r.returncode == 0, r.stderr
    levels = m["levels"]
    assert [lv["target_m"] for lv in levels] == [[1.2, 1.2, 1.2], [0.2, 0.2, 0.2], [3.7, 3.7, 3.7]]
    for lv in levels:
        assert lv["max_err_m"] < 0.05, lv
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
    p = Pair(plant_args=["--gps-warmup", "100000"])
    try:
        r = run_cli("-m", "groundstation.fly", "missions/hover.yaml", "--connect",
                    f"udpin:127.0.0.1:{p.cfg.api_port}", "--ready-timeout", "3", "--quiet", "--no-plots",
                    "--out", str(tmp_path / "o"), timeout=60)
    finally:
        p.close()
    assert r.returncode == 1
    assert "mission failed: the vehicle did not report ready to arm within 3 s" in r.stderr


def test_autostart_flights_are_identical_run_to_run():
    def flight():
        p = Pair(autostart="missions/hover.yaml", disturbance="gusts", seed=7)
        try:
            p.gcs.wait_text("Disarmed after landing", timeout=60)
            with p.gcs.lock:
                ms = p.gcs._since(0)
            return {(m.get_type(), m.time_boot_ms): m.to_dict() for m in ms
                    if m.get_type() in ("LOCAL_POSITION_NED", "ATTITUDE", "POSITION_TARGET_LOCAL_NED")}
        finally:
            p.close()

    a, b = flight(), flight()
    common = set(a) & set(b)
    assert len(common) > 0.99 * max(len(a), len(b)) and len(common) > 500
    assert all(a[k] == b[k] for k in common)
    # and it flew: up to 1.5 m and back
    assert min(v["z"] for (t, _), v in a.items() if t == "LOCAL_POSITION_NED") < -1.4
