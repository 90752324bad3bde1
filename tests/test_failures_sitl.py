"""Failures injected in flight over the real pair, as a user injects them: MAV_CMD_INJECT_FAILURE
from a pymavlink script, or a mission file's `failures:` list flown with scripts/fly. The
vehicle flies on the EKF and the px4-gz sensors; what it did is measured on the plant's truth.
(Every unit x type pair's effect, in process: test_failures.py.)"""
from __future__ import annotations

import math
import re
import time
from dataclasses import replace

import pytest
from pymavlink.dialects.v20 import common as M

from groundstation import missionclient
from quadcommon.missionfile import load_mission
from tests.sitl_harness import ROOT, Pair
from tests.test_fly import fly as fly_file

pytestmark = pytest.mark.slow


def _texts(tlog) -> list[str]:
    from pymavlink import mavutil
    m = mavutil.mavlink_connection(str(tlog))
    out = []
    while (msg := m.recv_match(type="STATUSTEXT")) is not None:
        out.append(msg.text)
    return out


def test_gps_off_by_command_in_the_hover_lands_within_1_m_of_where_it_was_and_disarms():
    p = Pair()
    try:
        g = p.gcs
        g.param_set("SYS_FAILURE_EN", 1)
        plan = load_mission(ROOT / "missions/failure-mag.yaml")       # its square, without its failure
        items = list(plan.items)
        assert items[1].command == M.MAV_CMD_NAV_WAYPOINT
        items[1] = replace(items[1], param1=12.0)  # a long hold at the first corner: the command
        g.param_set("MIS_TRAJ", plan.mis_traj)     # comes in the hover however late this thread is
        missionclient.upload(g, items)
        assert g.command(M.MAV_CMD_MISSION_START, 0, len(items) - 1) == M.MAV_RESULT_ACCEPTED
        g.wait_for(lambda m: m.seq == 1, "MISSION_ITEM_REACHED", timeout=60)   # the first corner
        g.wait_sim(2.0)
        assert g.command(M.MAV_CMD_INJECT_FAILURE, 4, 1, 0) == M.MAV_RESULT_ACCEPTED   # GPS off
        g.wait_text("Failsafe", "GPS lost", timeout=30)
        g.wait_text("Disarmed", timeout=90)
        time.sleep(0.3)
        # where it was: the plant's truth when the plant switched the GPS off
        t_off = float(re.search(r"failure injected at t=([0-9.]+) s: gps", p.log()).group(1))
        at_off = p.truth.at(t_off)
        where = at_off.pos_ned_m
        assert -where[2] > 4.0 and math.hypot(*at_off.vel_ned_m_s) < 0.3   # in the hover at the corner
        end = p.true_ned()
        assert -end[2] < 0.1                                         # on the ground
        assert math.hypot(end[0] - where[0], end[1] - where[1]) < 1.0   # measured 0.31-0.37 m
        assert not g.armed
    finally:
        p.close()


def test_injection_is_refused_by_default_and_unsupported_pairs_are_nacked():
    p = Pair(ready=False)
    try:
        g = p.gcs
        assert g.command(M.MAV_CMD_INJECT_FAILURE, 4, 1, 0) == M.MAV_RESULT_DENIED        # SYS_FAILURE_EN 0
        g.param_set("SYS_FAILURE_EN", 1)
        assert g.command(M.MAV_CMD_INJECT_FAILURE, 2, 4, 0) == M.MAV_RESULT_UNSUPPORTED   # mag wrong
        assert g.command(M.MAV_CMD_INJECT_FAILURE, 101, 1, 0) == M.MAV_RESULT_UNSUPPORTED  # motor 0
        assert g.command(M.MAV_CMD_INJECT_FAILURE, 8, 1, 0) == M.MAV_RESULT_UNSUPPORTED   # no such unit
    finally:
        p.close()


def test_mag_off_from_the_mission_file_and_the_mission_completes(tmp_path):
    r, m, out = fly_file(tmp_path, "missions/failure-mag.yaml")
    assert r.returncode == 0, r.stderr
    assert m["completed"] and m["disarmed"]
    assert sorted(int(k) for k in m["reached"]) == list(range(m["items"]))
    assert "Magnetometer lost: continuing without it" in _texts(out / "flight.tlog")
    assert m["estimation"]["yaw_deg"]["max"] < 1.5                  # measured 0.39 deg


def test_a_50_m_gps_jump_is_rejected_and_the_mission_completes(tmp_path):
    r, m, out = fly_file(tmp_path, "missions/failure-gps-jump.yaml")
    assert r.returncode == 0, r.stderr
    assert m["completed"] and m["disarmed"]
    assert sorted(int(k) for k in m["reached"]) == list(range(m["items"]))
    e = m["estimation"]
    assert e["pos_h_m"]["max"] < 0.2 and e["vel_m_s"]["max"] < 0.25    # measured 0.059 m, 0.079 m/s
    assert not [t for t in _texts(out / "flight.tlog") if "reset" in t or "Failsafe" in t]
