"""Parameters and offboard control against the real flight controller over UDP."""
import math
import threading
import time

import pytest

from groundstation.client import Gcs, param_value
from pymavlink.dialects.v20 import common as mavlink
from tests.test_sitl import takeoff_and_wait

pytestmark = pytest.mark.slow
M = mavlink


def fetch_all(g: Gcs, timeout=20.0) -> dict:
    n = g.count
    g.mav.param_request_list_send(1, 1)
    got, count = {}, None
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and (count is None or len(got) < count):
        with g.lock:
            new = g._since(n)
            n = g.count
            if not new:
                g.lock.wait(0.05)
        for m in new:
            if m.get_type() == "PARAM_VALUE":
                count = m.param_count
                got[m.param_index] = m
    return got


def test_list_is_complete_and_consistent(pair):
    g = pair.gcs
    got = fetch_all(g)
    count = next(iter(got.values())).param_count
    assert sorted(got) == list(range(count))
    names = [got[i].param_id for i in range(count)]
    assert len(set(names)) == count and all(len(n) <= 16 for n in names)
    # PX4's types: integers and enums INT32 (byte-wise), everything else REAL32
    types = {m.param_id: m.param_type for m in got.values()}
    assert set(types.values()) == {M.MAV_PARAM_TYPE_REAL32, M.MAV_PARAM_TYPE_INT32}
    for name in ("MIS_TRAJ", "NAV_DLL_ACT", "COM_OBL_RC_ACT", "MC_CASCADE", "BAT_N_CELLS", "COM_LOW_BAT_ACT"):
        assert types[name] == M.MAV_PARAM_TYPE_INT32, name
    for name in ("MIS_TAKEOFF_ALT", "MPC_XY_CRUISE", "ADRC_X_KP", "COM_OF_LOSS_T"):
        assert types[name] == M.MAV_PARAM_TYPE_REAL32, name
    by_name = {m.param_id: m for m in got.values()}
    assert param_value(by_name["NAV_DLL_ACT"]) == 1 and param_value(by_name["BAT_N_CELLS"]) == 4
    assert by_name["BAT_N_CELLS"].param_value < 1e-40          # byte-wise: 4 is a denormal float
    for need in ("MIS_TRAJ", "MIS_TAKEOFF_ALT", "RTL_RETURN_ALT", "MPC_XY_CRUISE", "NAV_DLL_ACT", "COM_OF_LOSS_T",
                 "ADRC_X_KP", "ADRC_X_W0", "ADRC_ROLL_RMAX", "SMC_Z_LAM", "ADAPT_GAMMA", "PID_YAW_D", "MC_CASCADE"):
        assert need in names, need
    kp = got[names.index("ADRC_X_KP")].param_value
    assert math.isclose(kp, 1.5 ** 2, rel_tol=1e-6)          # iris preset: wc 1.5


def test_set_read_back_and_refusals(pair):
    g = pair.gcs
    assert g.param_set("MPC_XY_CRUISE", 3.5) == 3.5
    assert g.param_get("MPC_XY_CRUISE") == 3.5
    # by index
    got = fetch_all(g)
    idx = next(i for i, m in got.items() if m.param_id == "MPC_XY_CRUISE")
    n = g.count
    g.mav.param_request_read_send(1, 1, b"", idx)
    assert g._wait_after(n, lambda m: m.param_index == idx, "PARAM_VALUE", 5).param_value == 3.5
    # out of range, NaN, the wrong type: answered with the old value, and told why
    assert g.param_set("MPC_XY_CRUISE", 500.0) == 3.5
    assert g.param_set("MPC_XY_CRUISE", float("nan")) == 3.5
    g.wait_text("PARAM_SET refused", "MPC_XY_CRUISE")
    # an integer parameter set as a float (MAVSDK's set_param_float on NAV_DLL_ACT) is refused:
    # the answer is the value in force, with its own type
    n = g.count
    g.mav.param_set_send(1, 1, b"NAV_DLL_ACT", 2.0, M.MAV_PARAM_TYPE_REAL32)
    pv = g._wait_after(n, lambda m: m.param_id == "NAV_DLL_ACT", "PARAM_VALUE", 5)
    assert pv.param_type == M.MAV_PARAM_TYPE_INT32 and param_value(pv) == 1
    g.wait_text("NAV_DLL_ACT is INT32, not REAL32")
    assert g.param_set("MPC_XY_CRUISE", 4, ptype=M.MAV_PARAM_TYPE_INT32) == 3.5     # and the other way
    g.wait_text("MPC_XY_CRUISE is REAL32, not INT32")
    # with the right type: set, read back, and range-checked as integers
    assert g.param_set("NAV_DLL_ACT", 2) == 2 and g.param_get("NAV_DLL_ACT") == 2
    assert g.param_set("NAV_DLL_ACT", 9) == 2
    g.wait_text("NAV_DLL_ACT: must be", "got 9")
    assert g.param_set("MIS_TRAJ", -1) == 0
    # an unknown name: no PARAM_VALUE (there is none to give), a STATUSTEXT instead
    n = g.count
    g.mav.param_set_send(1, 1, b"NO_SUCH_PARAM", 1.0, M.MAV_PARAM_TYPE_REAL32)
    g.wait_text("NO_SUCH_PARAM")
    g.wait_sim(0.5)
    assert not [m for m in g._since(n) if m.get_type() == "PARAM_VALUE" and m.param_id == "NO_SUCH_PARAM"]


def test_values_persist_across_restart(pair_factory, tmp_path):
    path = tmp_path / "params.yaml"
    p = pair_factory(fc_args=["--params", str(path)])
    assert p.gcs.param_set("MIS_TAKEOFF_ALT", 4.25) == 4.25
    assert p.gcs.param_set("NAV_DLL_ACT", 3) == 3
    text = path.read_text()
    assert "MIS_TAKEOFF_ALT: 4.25" in text
    assert "NAV_DLL_ACT: 3 " in text                     # an integer stays an integer in the file
    assert p.gcs.command(245, 1) == M.MAV_RESULT_ACCEPTED          # PREFLIGHT_STORAGE: write
    p.close()
    q = pair_factory(fc_args=["--params", str(path)])
    assert q.gcs.param_get("MIS_TAKEOFF_ALT") == 4.25
    assert q.gcs.param_get("NAV_DLL_ACT") == 3 and q.gcs.param_types["NAV_DLL_ACT"] == M.MAV_PARAM_TYPE_INT32
    assert q.gcs.command(245, 2) == M.MAV_RESULT_ACCEPTED          # defaults
    assert q.gcs.param_get("MIS_TAKEOFF_ALT") == 2.5
    assert "MIS_TAKEOFF_ALT" not in path.read_text()


def test_a_bad_parameter_file_is_refused_with_its_line(tmp_path):
    from tests.sitl_harness import run_cli
    path = tmp_path / "params.yaml"
    path.write_text("MPC_XY_CRUISE: 3\nMIS_TRAJ: 7\n")
    r = run_cli("-m", "flightstack", "--params", str(path), timeout=30)
    assert r.returncode == 2
    assert f"{path}:2: MIS_TRAJ: must be in [0, 2]" in r.stderr.strip()


class Offboard:
    """Streams a position setpoint (NED) at 20 Hz of wall time, as MAVSDK does."""

    def __init__(self, g: Gcs, target):
        self.g, self.target = g, list(target)
        self.stop = threading.Event()
        self.sent = threading.Event()       # the first setpoint is out
        self.th = threading.Thread(target=self._run, daemon=True)
        self.th.start()

    def _run(self):
        while not self.stop.is_set():
            self.g.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000,
                                                          *self.target, 0, 0, 0, 0, 0, 0, 0, 0)
            self.sent.set()
            time.sleep(0.05)

    def close(self):
        self.stop.set()
        self.th.join()


def _jump_time(g: Gcs, sp: Offboard, east_m: float) -> float:
    """Simulated seconds until the vehicle covers 90 % of a jump of the setpoint east_m east,
    from the first POSITION_TARGET_LOCAL_NED that shows the new setpoint to the estimate that
    reaches it, both by their own stamps (the setpoint thread sends at 20 Hz of wall time, up
    to a second simulated after the target changes, and this thread wakes late too)."""
    goal = g.position_ned()[1] + east_m
    n = g.count
    sp.target[1] = goal
    target = g._wait_after(n, lambda m: abs(m.y - goal) < 1e-3, "POSITION_TARGET_LOCAL_NED", 60)
    hit = g._wait_after(n, lambda m: m.time_boot_ms > target.time_boot_ms and abs(m.y - goal) < 0.1 * abs(east_m),
                        "LOCAL_POSITION_NED", 60)
    return (hit.time_boot_ms - target.time_boot_ms) / 1000.0


def test_a_live_gain_change_takes_effect_in_flight_without_a_bump(pair):
    g = pair.gcs
    takeoff_and_wait(g)
    sp = Offboard(g, g.position_ned())
    try:
        assert sp.sent.wait(5.0)
        assert g.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED   # freshness is current at once
        fast = _jump_time(g, sp, 6.0)
        g.wait_sim(2.0)
        before = [m.y for m in g.collect("LOCAL_POSITION_NED", 2.0)]
        n = g.count
        # Table 2's r: the east channel's pre-filter acceleration bound, 2 -> 0.3 m/s^2
        assert math.isclose(g.param_set("ADRC_X_TDR", 0.3), 0.3, rel_tol=1e-6)
        east = [m.y for m in g._since(n) + g.collect("LOCAL_POSITION_NED", 2.0) if m.get_type() == "LOCAL_POSITION_NED"]
        # no bump in the channel whose gain changed: it holds its point within centimetres, as it
        # did before (measured: 10-11 mm against 5-11 mm before; 33 mm once on a loaded machine,
        # still settling from the jump). A bump from a reset filter or observer would be the
        # size of the jump, metres. (Twice the deviation before, the old band, failed on that
        # loaded run: the two windows' settling differs by more than the EKF's wander.)
        dev = lambda ys: max(abs(y - sp.target[1]) for y in ys)
        assert dev(east) < 0.08, (dev(before), dev(east))
        slow = _jump_time(g, sp, -6.0)
    finally:
        sp.close()
    assert slow > 2.0 * fast, (fast, slow)                     # measured 2.8 s and 7.0 s


def test_offboard_needs_fresh_setpoints_tracks_them_and_holds_on_loss(pair):
    g = pair.gcs
    takeoff_and_wait(g)
    assert g.set_mode("OFFBOARD") == M.MAV_RESULT_TEMPORARILY_REJECTED
    sp = Offboard(g, [3.0, -2.0, -4.0])                 # NED, at 20 Hz of wall time like MAVSDK
    target = sp.target
    try:
        assert sp.sent.wait(5.0)
        assert g.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED
        g.wait_for(lambda m: math.dist((m.x, m.y, m.z), target) < 0.05, "LOCAL_POSITION_NED", timeout=30)
        ptn = g.wait_for(lambda m: True, "POSITION_TARGET_LOCAL_NED", timeout=5)
        assert math.dist((ptn.x, ptn.y, ptn.z), target) < 1e-3
        target[1] = 2.0                                  # the stream moves: the vehicle follows
        g.wait_for(lambda m: math.dist((m.x, m.y, m.z), target) < 0.05, "LOCAL_POSITION_NED", timeout=30)
    finally:
        sp.close()
    g.wait_text("offboard setpoints lost")
    g.wait_for(lambda m: m.custom_mode == (4 << 16) | (3 << 24), "HEARTBEAT", timeout=5)
    held = g.position_ned()
    alts = [m for m in g.collect("LOCAL_POSITION_NED", 3.0)]
    assert all(math.dist((m.x, m.y, m.z), held) < 0.1 for m in alts)


def test_offboard_rejects_bad_setpoints_and_says_which_message(pair):
    g = pair.gcs
    takeoff_and_wait(g)
    g.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_GLOBAL, 0b110111111000, 1, 1, 1,
                                             0, 0, 0, 0, 0, 0, 0, 0)
    g.wait_text("Offboard setpoint rejected", "frame 0 not supported")
    assert g.set_mode("OFFBOARD") == M.MAV_RESULT_TEMPORARILY_REJECTED
    g.clear_texts()
    # a bad SET_ATTITUDE_TARGET (thrust above 1, then no unit quaternion): refused, and the
    # mode switch says it was this message and why
    g.mav.set_attitude_target_send(0, 1, 1, 0, [1, 0, 0, 0], 0, 0, 0, 1.5)
    assert g.set_mode("OFFBOARD") == M.MAV_RESULT_TEMPORARILY_REJECTED
    g.wait_text("Offboard is currently not available", "SET_ATTITUDE_TARGET: thrust 1.5 is not in [0, 1]")
    g.clear_texts()
    g.mav.set_attitude_target_send(0, 1, 1, 0, [0, 0, 0, 0], 0, 0, 0, 0.5)
    assert g.set_mode("OFFBOARD") == M.MAV_RESULT_TEMPORARILY_REJECTED
    g.wait_text("Offboard is currently not available", "not a unit quaternion")


def _send(g: Gcs, frame: int, mask: int, pos=(0, 0, 0), vel=(0, 0, 0), yaw=0.0):
    g.mav.set_position_target_local_ned_send(0, 1, 1, frame, mask, *pos, *vel, 0, 0, 0, yaw, 0)


def test_offboard_body_and_offset_frames_follow_the_heading(pair):
    """BODY_NED velocity (MAVSDK's set_velocity_body) is forward/right/down of the heading;
    BODY_OFFSET_NED and LOCAL_OFFSET_NED positions are relative to the vehicle."""
    g = pair.gcs
    takeoff_and_wait(g)
    here = g.position_ned()
    pos_yaw = 0b100111111000                     # position and yaw
    vel_yaw = 0b100111000111                     # velocity and yaw
    east = math.pi / 2
    cmd = {"frame": M.MAV_FRAME_LOCAL_NED, "mask": pos_yaw, "pos": here, "vel": (0, 0, 0)}
    stop = threading.Event()
    sent = threading.Event()                     # the first setpoint is out
    lock = threading.Lock()                      # one setpoint at a time, of the cmd in force

    def run():                                   # 20 Hz of wall time, as MAVSDK streams
        while not stop.is_set():
            with lock:
                if cmd["frame"] is not None:
                    _send(g, cmd["frame"], cmd["mask"], cmd["pos"], cmd["vel"], east)
                    sent.set()
            time.sleep(0.05)

    def set_cmd(**kw):
        with lock:
            cmd.update(kw)

    def offset(frame, d):
        """One setpoint in an offset frame; the stream goes on at the target it gave."""
        with lock:
            cmd["frame"] = None                  # no setpoint of the old target after this
        n = g.count
        _send(g, frame, pos_yaw, d, yaw=east)
        t = g._wait_after(n, lambda m: abs(m.x - cmd["pos"][0]) > 0.5 or abs(m.y - cmd["pos"][1]) > 0.5
                          or abs(m.z - cmd["pos"][2]) > 0.5, "POSITION_TARGET_LOCAL_NED", 5)
        set_cmd(frame=M.MAV_FRAME_LOCAL_NED, pos=(t.x, t.y, t.z))
        return t

    th = threading.Thread(target=run, daemon=True)
    th.start()
    try:
        assert sent.wait(5.0)                    # setpoints flowing: the mode switch is allowed
        assert g.set_mode("OFFBOARD") == M.MAV_RESULT_ACCEPTED
        g.wait_for(lambda m: abs(m.yaw - east) < 0.02, "ATTITUDE", timeout=30)
        g.wait_sim(2.0)
        # heading east, 1 m/s forward and 0.5 m/s right: east 1 m/s and south 0.5 m/s
        set_cmd(frame=M.MAV_FRAME_BODY_NED, mask=vel_yaw, vel=(1.0, 0.5, 0.0))
        g.wait_sim(3.0)
        v = g.collect("LOCAL_POSITION_NED", 2.0)
        vn = sum(m.vx for m in v) / len(v)
        ve = sum(m.vy for m in v) / len(v)
        assert abs(ve - 1.0) < 0.05 and abs(vn + 0.5) < 0.05, (vn, ve)
        set_cmd(frame=M.MAV_FRAME_LOCAL_NED, mask=pos_yaw, pos=g.position_ned())
        g.wait_sim(3.0)
        # 2 m forward of the vehicle (BODY_OFFSET_NED): 2 m east of it
        start = g.position_ned()
        t = offset(M.MAV_FRAME_BODY_OFFSET_NED, (2.0, 0.0, 0.0))
        assert math.dist((t.x, t.y, t.z), (start[0], start[1] + 2.0, start[2])) < 0.1, (t, start)
        g.wait_for(lambda m: math.dist((m.x, m.y, m.z), (t.x, t.y, t.z)) < 0.05, "LOCAL_POSITION_NED", 30)
        # 1 m up and 1 m north of it (LOCAL_OFFSET_NED)
        start = g.position_ned()
        t = offset(M.MAV_FRAME_LOCAL_OFFSET_NED, (1.0, 0.0, -1.0))
        assert math.dist((t.x, t.y, t.z), (start[0] + 1.0, start[1], start[2] - 1.0)) < 0.1, (t, start)
        g.wait_for(lambda m: math.dist((m.x, m.y, m.z), (t.x, t.y, t.z)) < 0.05, "LOCAL_POSITION_NED", 30)
        assert "OFFBOARD" == g.mode
    finally:
        stop.set()
        th.join()
