"""The SITL pair as a ground station sees it: two real processes, real MAVLink over real UDP on
loopback, free ports, --speed max. Bands are over simulated time (time_boot_ms)."""
import math
import os
import random
import signal
import subprocess
import sys
import time

import pytest

from groundstation.client import Gcs
from groundstation.launcher import free_udp_port
from pymavlink.dialects.v20 import common as mavlink
from tests.sitl_harness import ROOT, run_cli

pytestmark = pytest.mark.slow
M = mavlink


def takeoff_and_wait(g: Gcs, alt=None):
    n = g.count
    assert g.arm() == M.MAV_RESULT_ACCEPTED
    assert g.takeoff(alt) == M.MAV_RESULT_ACCEPTED
    g._wait_after(n, lambda m: m.text.startswith("Takeoff complete"), "STATUSTEXT", 60)


def test_connect_and_handshake(pair):
    g = pair.gcs
    hb = g.heartbeat()
    assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert hb.custom_mode == (4 << 16) | (3 << 24)           # AUTO.LOITER: Hold
    av = g.request(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    need = (M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED)
    assert av.capabilities & need == need and av.flight_sw_version != 0 and av.uid != 0
    assert not av.capabilities & (M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
    assert g.command(520, 1) == M.MAV_RESULT_ACCEPTED
    # PROTOCOL_VERSION is not in pymavlink 2.4.50's dialects: refused at once, never left hanging
    assert g.command(519) == M.MAV_RESULT_UNSUPPORTED
    assert g.command(512, 300) == M.MAV_RESULT_UNSUPPORTED
    t0 = time.monotonic()
    assert g.command(512, 397) == M.MAV_RESULT_UNSUPPORTED     # COMPONENT_METADATA: refused at once
    assert g.command(512, 395) == M.MAV_RESULT_UNSUPPORTED
    assert time.monotonic() - t0 < 2.0
    streams = {"SYS_STATUS", "ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "GPS_RAW_INT",
               "VFR_HUD", "EXTENDED_SYS_STATE", "BATTERY_STATUS", "HOME_POSITION", "MISSION_CURRENT",
               "SERVO_OUTPUT_RAW", "DEBUG_VECT", "HEARTBEAT"}
    seen = {m.get_type() for m in g.collect(streams, 3.0)}
    assert streams <= seen, streams - seen
    st = g.latest["SYS_STATUS"]
    bits = M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_PREARM_CHECK | M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    assert st.onboard_control_sensors_present & bits == bits
    assert st.onboard_control_sensors_health & bits == bits    # ready to arm
    names = {m.name for m in g.collect("DEBUG_VECT", 1.0)}
    assert {"LESO_NED", "LESO_FRD"} <= names


def test_message_interval_and_request(pair):
    g = pair.gcs
    assert g.command(511, M.MAVLINK_MSG_ID_ATTITUDE, 1e6 / 50) == M.MAV_RESULT_ACCEPTED
    g.wait_sim(0.5)
    n = len(g.collect("ATTITUDE", 2.0))
    assert 90 <= n <= 110, n
    assert g.command(511, M.MAVLINK_MSG_ID_ATTITUDE, -1) == M.MAV_RESULT_ACCEPTED
    g.wait_sim(0.5)
    assert len(g.collect("ATTITUDE", 2.0)) == 0
    assert g.command(511, 9999, 1e5) == M.MAV_RESULT_UNSUPPORTED
    assert abs(g.request(M.MAVLINK_MSG_ID_HOME_POSITION).altitude - 488000) < 300   # the EKF's home, mm
    g.mav.request_data_stream_send(1, 1, 0, 10, 1)              # legacy: tolerated
    assert g.command(31000) == M.MAV_RESULT_UNSUPPORTED         # unknown command


def test_takeoff_and_hold_altitude_for_5_s(pair):
    g = pair.gcs
    takeoff_and_wait(g)
    alts = [m.z for m in g.collect("LOCAL_POSITION_NED", 5.0)]
    assert len(alts) >= 45
    assert all(abs(-z - 2.5) < 0.1 for z in alts), (min(alts), max(alts))
    ext = g.latest["EXTENDED_SYS_STATE"]
    assert ext.landed_state == M.MAV_LANDED_STATE_IN_AIR
    assert g.mode == "HOLD" and g.armed


def test_takeoff_to_param7_relative_and_amsl(pair):
    g = pair.gcs
    takeoff_and_wait(g, 4.0)                                    # relative (MAVProxy style)
    g.wait_sim(2.0)
    assert abs(-g.position_ned()[2] - 4.0) < 0.1
    n = g.count
    assert g.takeoff(488.0 + 6.0) == M.MAV_RESULT_ACCEPTED      # AMSL (QGC style)
    g._wait_after(n, lambda m: m.text.startswith("Takeoff complete"), "STATUSTEXT", 60)
    g.wait_sim(2.0)
    assert abs(-g.position_ned()[2] - 6.0) < 0.1


def test_land_and_auto_disarm(pair):
    g = pair.gcs
    takeoff_and_wait(g)
    assert g.land() == M.MAV_RESULT_ACCEPTED
    g.wait_for(lambda m: not (m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), "HEARTBEAT", timeout=60)
    assert pair.true_ned()[2] == 0.0                              # the plant: on the ground
    assert g.latest["EXTENDED_SYS_STATE"].landed_state == M.MAV_LANDED_STATE_ON_GROUND
    assert "Landing detected" in g.statustexts


def test_rtl_from_a_displaced_position(pair):
    g = pair.gcs
    assert g.param_set("RTL_RETURN_ALT", 10.0) == 10.0
    takeoff_and_wait(g)
    home = g.latest["HOME_POSITION"]
    lat = home.latitude * 1e-7 + 20.0 / 111_195.0                 # 20 m north
    lon = home.longitude * 1e-7 + 15.0 / (111_195.0 * math.cos(math.radians(home.latitude * 1e-7)))
    r = g.command_int(192, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, [-1, 1, 0, math.nan],
                      int(lat * 1e7), int(lon * 1e7), 5.0)
    assert r == M.MAV_RESULT_ACCEPTED
    g.wait_for(lambda m: abs(m.x - 20.0) < 0.3 and abs(m.y - 15.0) < 0.3 and abs(m.z + 5.0) < 0.3,
               "LOCAL_POSITION_NED", timeout=60)
    assert g.rtl() == M.MAV_RESULT_ACCEPTED
    g.wait_for(lambda m: m.custom_mode == (4 << 16) | (5 << 24), "HEARTBEAT", timeout=5)   # Return
    g.wait_for(lambda m: not (m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), "HEARTBEAT", timeout=120)
    x, y, z = pair.true_ned()                                     # the plant's truth
    assert math.hypot(x, y) < 0.3 and z == 0.0


def test_arm_while_not_ready_is_denied_with_a_reason(pair_factory):
    p = pair_factory(plant_args=["--gps-warmup", "100000"], ready=False)
    g = p.gcs
    g.wait_sim(1.0)
    assert g.arm() == M.MAV_RESULT_DENIED
    g.wait_text("Preflight Fail", "GPS")
    assert any(t.startswith("Arming denied") for t in g.statustexts)
    assert not g.armed
    st = g.latest["SYS_STATUS"]
    assert not st.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK


def _fuzz(port: int, rng: random.Random, n: int) -> None:
    codec = mavlink.MAVLink(None, srcSystem=250, srcComponent=1)
    s = socket_udp()
    nan = float("nan")
    valid = [
        M.MAVLink_hil_actuator_controls_message(0, [nan] * 16, 129, 1),
        M.MAVLink_hil_actuator_controls_message(0, [5.0] * 16, 129, 1),
        M.MAVLink_command_long_message(1, 1, 400, 0, nan, nan, nan, nan, nan, nan, nan),
        M.MAVLink_command_long_message(1, 1, 22, 0, nan, nan, nan, nan, nan, nan, 1e30),
        M.MAVLink_command_int_message(1, 1, 6, 192, 0, 0, nan, nan, nan, nan, 2**31 - 1, -2**31, nan),
        M.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, 0, nan, nan, nan, 0, 0, 0, 0, 0, 0, nan, 0),
        M.MAVLink_param_set_message(1, 1, b"MPC_XY_CRUISE", nan, 9),
        M.MAVLink_param_set_message(1, 1, b"MPC_XY_CRUISE", 1e9, 9),
        M.MAVLink_mission_count_message(1, 1, 65535, 0),
        M.MAVLink_mission_item_int_message(1, 1, 0, 99, 16, 0, 1, nan, nan, nan, nan, 0, 0, nan, 0),
        M.MAVLink_set_mode_message(1, 1, 0xFFFFFFFF),
        M.MAVLink_hil_sensor_message(0, nan, nan, nan, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x1FFF, 0),
        M.MAVLink_file_transfer_protocol_message(0, 1, 1, [255] * 251),
    ]
    frames = [m.pack(codec) for m in valid]
    for i in range(n):
        kind = i % 4
        if kind == 0:
            data = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300)))
        elif kind == 1:
            f = rng.choice(frames)
            data = f[:rng.randint(1, len(f) - 1)]
        elif kind == 2:
            data = rng.choice(frames)
        else:
            f = bytearray(rng.choice(frames))
            f[rng.randrange(len(f))] ^= 0xFF
            data = bytes(f)
        s.sendto(data, ("127.0.0.1", port))
    s.close()


def socket_udp():
    import socket
    return socket.socket(socket.AF_INET, socket.SOCK_DGRAM)


def test_bad_input_on_every_port_leaves_both_processes_flying(pair):
    g = pair.gcs
    takeoff_and_wait(g)
    ports = pair.ports()
    assert {"sim", "fc_sim", "fc_gcs0", "fc_gcs1"} <= set(ports)
    rng = random.Random(1)
    for _ in range(3):
        for port in ports.values():
            _fuzz(port, rng, 400)
        g.wait_sim(0.5)
    # still alive, still heartbeating, still holding, still commandable
    assert pair.sitl.died() is None
    t = g.sim_time
    g.wait_for(lambda m: g.sim_time > t + 1.0, "HEARTBEAT", timeout=10)
    alts = [m.z for m in g.collect("LOCAL_POSITION_NED", 3.0)]
    assert all(abs(-z - 2.5) < 0.1 for z in alts)
    assert g.command(31000) == M.MAV_RESULT_UNSUPPORTED
    assert g.param_get("MPC_XY_CRUISE") == 5.0                    # NaN and 1e9 were refused


def test_plant_killed_mid_flight_gives_a_clear_error(pair):
    g = pair.gcs
    takeoff_and_wait(g)
    pair.sitl.plant.kill()
    t0 = time.monotonic()
    code = pair.sitl.fc.wait(15)
    assert code == 3
    assert time.monotonic() - t0 < 10
    assert "sim link lost: no HIL_SENSOR" in pair.log()


def test_launcher_prints_ready_and_stops_both_on_sigterm():
    gcs, api, sim = free_udp_port(), free_udp_port(), free_udp_port()
    proc = subprocess.Popen([sys.executable, "-m", "groundstation.launcher", "--speed", "max",
                             "--gcs-port", str(gcs), "--api-port", str(api), "--sim-port", str(sim)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        line = proc.stdout.readline().strip()
        assert line == f"READY udp:127.0.0.1:{gcs}"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(15) == 0
        err = proc.stderr.read()
        assert "sitl: stopped by SIGTERM" in err and "flightstack: stopped" in err
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_launcher_exits_non_zero_when_a_process_dies():
    gcs, api, sim = free_udp_port(), free_udp_port(), free_udp_port()
    proc = subprocess.Popen([sys.executable, "-m", "groundstation.launcher", "--speed", "max",
                             "--gcs-port", str(gcs), "--api-port", str(api), "--sim-port", str(sim)],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        assert proc.stdout.readline().startswith("READY")
        out = subprocess.run(["pgrep", "-f", f"sitl --speed max.*--port {sim}"], capture_output=True, text=True)
        pid = int(out.stdout.split()[0])
        os.kill(pid, signal.SIGKILL)
        assert proc.wait(20) != 0
        assert "exited with code" in proc.stderr.read()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


@pytest.mark.parametrize("args,expect", [
    (["-m", "flightstack", "--rate-hz", "0"], "positive"),
    (["-m", "flightstack", "--controller", "lqr"], "invalid choice"),
    (["-m", "flightstack", "--out", "tcp:1.2.3.4:5"], "udpout:HOST:PORT"),
    (["-m", "flightstack", "--airframe", "hexa"], "unknown airframe"),
    (["-m", "flightstack", "--signing-key", "abc"], "64 hex digits"),
    (["-m", "sitl", "--speed", "fast"], "speed"),
    (["-m", "sitl", "--port", "70000"], "port"),
    (["-m", "sitl", "--disturbance", "storm"], "unknown disturbance"),
    (["-m", "groundstation.launcher", "--speed", "-3"], "--speed"),
    (["-m", "groundstation.launcher", "--gcs-port", "x"], "port"),
])
def test_wrong_command_lines_exit_2_with_one_line(args, expect):
    r = run_cli(*args, timeout=30)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [l for l in r.stderr.strip().splitlines() if l]
    assert len(lines) == 1, r.stderr
    assert expect in lines[0] and "Traceback" not in r.stderr


def test_signing_refuses_unsigned_and_badly_signed_commands(pair_factory):
    key = bytes(range(32))
    p = pair_factory(fc_args=["--signing-key", key.hex()])
    g = p.gcs
    with pytest.raises(TimeoutError):
        g.command(400, 1, timeout=1.5, retries=1)               # unsigned: refused
    assert not g.armed
    g.sign(key)
    assert g.arm() == M.MAV_RESULT_ACCEPTED                     # signed with the right key
    # a second ground station with the wrong key, talking to the vehicle's GCS link directly
    wrong = mavlink.MAVLink(None, srcSystem=254, srcComponent=190)
    wrong.signing.secret_key = bytes(32)
    wrong.signing.sign_outgoing = True
    wrong.signing.link_id = 2
    wrong.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    s = socket_udp()
    disarm = M.MAVLink_command_long_message(1, 1, 400, 0, 0, 21196, 0, 0, 0, 0, 0)
    for _ in range(5):
        s.sendto(disarm.pack(wrong), ("127.0.0.1", p.ports()["fc_gcs0"]))
    g.wait_sim(2.0)
    assert g.armed
    # the same path with the right key does reach the vehicle
    right = mavlink.MAVLink(None, srcSystem=254, srcComponent=190)
    right.signing.secret_key = key
    right.signing.sign_outgoing = True
    right.signing.link_id = 3
    right.signing.timestamp = int((time.time() - 1420070400) * 1e5)
    s.sendto(disarm.pack(right), ("127.0.0.1", p.ports()["fc_gcs0"]))
    s.close()
    g.wait_for(lambda m: not (m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), "HEARTBEAT", timeout=5)


def test_gcs_heartbeat_loss_while_armed_triggers_the_configured_action(pair):
    g = pair.gcs
    assert g.param_set("COM_DL_LOSS_T", 1.5) == 1.5            # wall seconds, measured at the edge
    assert g.param_set("NAV_DLL_ACT", 3) == 3                   # land
    takeoff_and_wait(g)
    g.wait_heartbeats_sent(g.heartbeats_sent + 2)   # 1 Hz of wall time: the vehicle has heard us
    g.stop_heartbeats()
    g.wait_text("GCS connection lost", timeout=10)
    g.wait_for(lambda m: m.custom_mode == (4 << 16) | (6 << 24), "HEARTBEAT", timeout=5)   # Land
    g.wait_for(lambda m: not (m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), "HEARTBEAT", timeout=60)


def test_set_mode_message_ping_timesync_and_requested_streams(pair):
    g = pair.gcs
    takeoff_and_wait(g)
    # QGC's way of changing PX4 modes: the SET_MODE message, no ACK, the heartbeat confirms
    g.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, (4 << 16) | (5 << 24))      # Return
    g.wait_for(lambda m: m.custom_mode == (4 << 16) | (5 << 24), "HEARTBEAT", timeout=5)
    g.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, (4 << 16) | (3 << 24))      # Hold
    g.wait_for(lambda m: m.custom_mode == (4 << 16) | (3 << 24), "HEARTBEAT", timeout=5)
    g.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 2 << 16)                    # Altitude
    g.wait_text("not supported", "manual")
    assert g.mode == "HOLD"
    assert g.set_mode("POSCTL") == M.MAV_RESULT_DENIED
    # a stream message on request, at once
    att = g.request(M.MAVLINK_MSG_ID_ATTITUDE)
    assert abs(att.roll) < 0.1
    # PING and TIMESYNC are answered
    n = g.count
    g.mav.ping_send(123456, 7, 0, 0)
    p = g._wait_after(n, lambda m: m.seq == 7, "PING", 5)
    assert p.time_usec == 123456 and p.target_system == 255
    g.mav.timesync_send(0, 99)
    ts = g._wait_after(n, lambda m: m.ts1 == 99, "TIMESYNC", 5)
    assert ts.tc1 > 0
