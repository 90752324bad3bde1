"""Issue 9 ("hostile input, in depth") over the real pair: the red team's findings replayed
against the two processes over UDP, one test per hole, each of which failed before its fix.
Most share one pair (module fixture) to keep the suite short; the pair is stopped whatever
happens. In process: tests/test_hostile.py."""
import math
import os
import select
import signal
import socket
import struct
import subprocess
import sys
import time

import pytest

from flightstack.control.gains import load_preset
from flightstack.params import build_registry
from groundstation.client import Gcs
from groundstation.launcher import free_udp_port
from groundstation.missionclient import MissionError, download, upload
from pymavlink.dialects.v20 import common as mavlink
from quadcommon import mission as mi
from quadcommon.geodesy import DEFAULT_HOME
from tests.sitl_harness import ROOT, LossyProxy, Pair, run_cli

pytestmark = pytest.mark.slow
M = mavlink
LAT, LON, ALT = DEFAULT_HOME


def f32(v: float) -> float:
    return struct.unpack("<f", struct.pack("<f", v))[0]


@pytest.fixture(scope="module")
def rig():
    """One pair at --speed max with a second ground station behind a proxy that loses 40 % of
    the datagrams each way (and duplicates and reorders some)."""
    lossy = Gcs("udpin:127.0.0.1:0")
    proxy = LossyProxy(("127.0.0.1", lossy.conn.port.getsockname()[1]), drop=0.4, dup=0.05, reorder=0.05, seed=9)
    pair = None
    try:
        pair = Pair(extra_out=[f"udpout:127.0.0.1:{proxy.vehicle_port}"])
        yield pair, lossy, proxy
    finally:
        if pair is not None:
            pair.close()
        proxy.close()
        lossy.close()


def alive(pair):
    g = pair.gcs
    assert pair.sitl.died() is None, pair.log()
    t = g.sim_time
    g.wait_for(lambda m: g.sim_time > t + 1.0, "HEARTBEAT", timeout=10)
    assert "Traceback" not in pair.log()


# -- item 1 ------------------------------------------------------------------------------------
def test_set_home_and_reposition_out_of_range_are_denied_in_flight(rig):
    pair, _, _ = rig
    g = pair.gcs
    n = g.count
    assert g.arm() == M.MAV_RESULT_ACCEPTED
    assert g.takeoff(2.5) == M.MAV_RESULT_ACCEPTED
    g._wait_after(n, lambda m: m.text.startswith("Takeoff complete"), "STATUSTEXT", 60)
    home = g.request(M.MAVLINK_MSG_ID_HOME_POSITION).altitude       # (the estimate's at arming)
    assert abs(home - round(ALT * 1000)) < 500
    # the red team's kill: accepted, then the next HOME_POSITION could not be encoded (exit 1)
    assert g.command(179, 0, 0, 0, 0, LAT, LON, 2.2e6) == M.MAV_RESULT_DENIED
    assert g.command_int(179, M.MAV_FRAME_GLOBAL_INT, (0, 0, 0, 0), int(LAT * 1e7), int(LON * 1e7),
                         2.2e6) == M.MAV_RESULT_DENIED
    assert g.request(M.MAVLINK_MSG_ID_HOME_POSITION).altitude == home          # unchanged
    # ... and a climb towards 1e30 m
    assert g.command(192, -1, 1, 0, math.nan, LAT, LON, 1e30) == M.MAV_RESULT_DENIED
    alts = [-m.z for m in g.collect("LOCAL_POSITION_NED", 2.0)]
    assert alts and all(abs(a - 2.5) < 0.1 for a in alts), alts
    alive(pair)
    assert g.land() == M.MAV_RESULT_ACCEPTED
    g.wait_for(lambda m: not (m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), "HEARTBEAT", timeout=60)


# -- item 5 ------------------------------------------------------------------------------------
def _socket():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    return s


def _got_anything(socks, seconds):
    """The sockets that received at least one datagram within `seconds` of wall time."""
    got = set()
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        r, _, _ = select.select(socks, [], [], 0.05)
        for s in r:
            while True:
                try:
                    s.recv(65535)
                    got.add(s)
                except BlockingIOError:
                    break
    return got


def test_only_valid_mavlink_makes_a_peer_and_the_peer_table_is_bounded(rig):
    pair, _, _ = rig
    vehicle = ("127.0.0.1", pair.ports()["fc_gcs0"])
    hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3)
    one = _socket()
    many = [_socket() for _ in range(40)]
    try:
        one.sendto(b"\x00", vehicle)                      # 1 byte bought 5,611 datagrams (399 kB)
        assert not _got_anything([one], 1.5)
        for k, s in enumerate(many):
            s.sendto(hb.pack(M.MAVLink(None, srcSystem=200, srcComponent=k + 1)), vehicle)
        time.sleep(0.3)
        _got_anything(many, 0.2)                          # drain what came before the table settled
        got = _got_anything(many, 1.0)
        assert 1 <= len(got) <= 16, len(got)              # the newest 16 of the 40 are served
        alive(pair)                                       # and the configured link still is
    finally:
        one.close()
        for s in many:
            s.close()


# -- item 8 ------------------------------------------------------------------------------------
def test_every_documented_bound_can_be_set_over_param_set(rig):
    pair, _, _ = rig
    g = pair.gcs
    reg = build_registry(load_preset("iris"), "smc-aladrc")
    try:
        for d in reg.defs:
            for bound in (d.lo, d.hi):                    # MOT_IDLE 0.3 and 0.01 for ADRC_*_B0 were refused
                assert g.param_set(d.name, bound) == f32(bound), (d.name, bound)
    finally:
        for d in reg.defs:
            g.param_set(d.name, d.default)
    assert not [t for t in g.statustexts if "PARAM_SET refused" in t]


# -- item 6 ------------------------------------------------------------------------------------
def test_an_abandoned_upload_is_discarded_and_never_spliced(rig):
    pair, _, _ = rig
    g = pair.gcs
    old = [mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, 0, 0.5, 0, math.nan, float(k), 0.0, -3.0)
           for k in range(3)]
    upload(g, old)

    def item(seq, x):
        return M.MAVLink_mission_item_int_message(1, 1, seq, mi.FRAME_LOCAL_NED, mi.NAV_WAYPOINT, 0, 1, 0, 0.5,
                                                  0, math.nan, int(x * 1e4), 0, -3.0, 0)
    n = g.count
    g.mav.mission_count_send(1, 1, 300, 0)                # the first upload: items 0..149, then gone
    for seq in range(150):
        g._wait_after(n, lambda m, s=seq: m.seq == s, "MISSION_REQUEST_INT", 5)
        g.mav.send(item(seq, 100.0))
    ack = g._wait_after(n, lambda m: True, "MISSION_ACK", 15)
    assert ack.type == M.MAV_MISSION_OPERATION_CANCELLED
    for seq in range(150, 300):                           # the second one, whose MISSION_COUNT was lost
        g.mav.send(item(seq, 200.0))
    g.wait_sim(1.0)
    assert [it.x for it in download(g)] == [0.0, 1.0, 2.0]
    assert g.wait_text("Mission upload timed out waiting for item 150")


# -- item 9 ------------------------------------------------------------------------------------
def test_an_upload_completes_through_40_percent_loss(rig):
    pair, lossy, proxy = rig
    n = 20          # with the old 1.5 s limit one upload in four got through; now 997 in 1000
    items = [mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, 0, 0.5, 0, math.nan, float(k), 1.0, -4.0)
             for k in range(n)]
    lossy.wait_heartbeat(20)
    upload(lossy, items, retries=10)                      # patient with a lost MISSION_COUNT (0.4 each try)
    assert [it.x for it in download(pair.gcs)] == [float(k) for k in range(n)]
    assert proxy.counts["dropped"] > 20


# -- item 2 ------------------------------------------------------------------------------------
def test_a_forged_signed_packet_does_not_lock_out_the_ground_station(pair_factory):
    key = bytes(range(32))
    p = pair_factory(fc_args=["--signing-key", key.hex()])
    g = p.gcs
    g.sign(key)
    # wrong key, a timestamp a year ahead, the real ground station's link id, system, component
    forger = M.MAVLink(None, srcSystem=255, srcComponent=190)
    forger.signing.secret_key = bytes(32)
    forger.signing.sign_outgoing = True
    forger.signing.link_id = g.mav.signing.link_id
    forger.signing.timestamp = g.mav.signing.timestamp + 365 * 86400 * 100_000
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        hb = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3)
        for port in (p.ports()["fc_gcs0"], p.ports()["fc_gcs1"]):
            s.sendto(hb.pack(forger), ("127.0.0.1", port))
    finally:
        s.close()
    assert g.arm() == M.MAV_RESULT_ACCEPTED               # timed out before the fix: ignored for good
    time.sleep(2.0)                                       # still obeyed later
    assert g.command(520) == M.MAV_RESULT_ACCEPTED
    assert g.disarm(force=True) == M.MAV_RESULT_ACCEPTED


# -- item 4 ------------------------------------------------------------------------------------
def test_a_parameter_set_back_to_its_default_restarts_and_a_stale_tmp_is_removed(pair_factory, tmp_path):
    path = tmp_path / "params.yaml"
    p = pair_factory(params=str(path))
    assert p.gcs.param_set("MPC_XY_CRUISE", 3.0) == 3.0
    assert "MPC_XY_CRUISE" in path.read_text()
    assert p.gcs.param_set("MPC_XY_CRUISE", 5.0) == 5.0  # the default: a file of comments only
    assert "MPC_XY_CRUISE" not in path.read_text()
    p.close()
    tmp = tmp_path / "params.yaml.tmp"
    tmp.write_text("MPC_XY_CRUISE: 7\n")                 # what a kill mid-write leaves
    p2 = pair_factory(params=str(path))                  # exit 2 ("empty") before the fix
    assert p2.gcs.param_get("MPC_XY_CRUISE") == 5.0
    assert not tmp.exists()


def test_a_parameter_file_in_a_missing_folder_is_refused_at_start():
    r = run_cli("-m", "flightstack", "--params", "/no/such/dir/p.yaml", timeout=30)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "/no/such/dir/p.yaml" in lines[0] and "folder /no/such/dir does not exist" in lines[0]


# -- item 7 ------------------------------------------------------------------------------------
class FakePlant:
    """A socket where the plant would be: answers the flight controller's handshake and sends
    HIL_SENSOR steps of its choosing (pymavlink, as sitl would)."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(10.0)
        self.port = self.sock.getsockname()[1]
        self.mav = M.MAVLink(None, 1, 51)
        self.fc = None

    def recv(self):
        data, self.fc = self.sock.recvfrom(65535)
        return M.MAVLink(None).parse_buffer(data) or []

    def send(self, *msgs):
        self.sock.sendto(b"".join(m.pack(self.mav) for m in msgs), self.fc)

    def sensor(self, t_us):
        return M.MAVLink_hil_sensor_message(t_us, 0, 0, -9.81, 0, 0, 0, 0.2, 0, 0.4, 955.0, 0, 488.0, 20.0,
                                            0x1FFF, 0)

    def step(self, t_us, timeout=5.0):
        """Send HIL_SENSOR(t_us); the time_usec of the actuator message that answers it within
        `timeout` s of wall time, or None."""
        self.send(self.sensor(t_us))
        end = time.monotonic() + timeout
        while True:             # one read at least, however late this process got back to it
            try:
                self.sock.settimeout(max(0.01, end - time.monotonic()))
                for m in self.recv():
                    if m.get_type() == "HIL_ACTUATOR_CONTROLS":
                        return m.time_usec
            except socket.timeout:
                return None
            if time.monotonic() >= end:
                return None

    def close(self):
        self.sock.close()


def _fc(sim_port, *args):
    gcs_port = free_udp_port()
    cmd = [sys.executable, "-m", "flightstack", "--sim", f"udp:127.0.0.1:{sim_port}",
           "--out", f"udpout:127.0.0.1:{gcs_port}", "--out", f"udpout:127.0.0.1:{free_udp_port()}", *args]
    return subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True), gcs_port


def _stop(proc):
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(10)


def test_the_flight_controller_survives_a_forged_refusal_and_a_time_jump_mid_flight():
    plant = FakePlant()
    fc, gcs_port = _fc(plant.port)
    gcs = Gcs(gcs_port)
    try:
        assert any(m.get_type() == "COMMAND_LONG" for m in plant.recv())       # the handshake
        plant.send(M.MAVLink_command_ack_message(511, 0, 0, 0, 1, 1))
        for k in range(50):
            assert plant.step(k * 2000) == k * 2000
        # mid-flight: a refusal of the handshake (the flight controller exited, "refused a
        # control period"), and HIL_SENSOR at 2^62 us (time_boot_ms could not be encoded)
        plant.send(M.MAVLink_command_ack_message(511, M.MAV_RESULT_DENIED, 0, 0, 1, 1))
        assert plant.step(2 ** 62, timeout=1.0) is None                      # dropped, not answered
        assert plant.step(49 * 2000) == 49 * 2000                             # a re-sent step: re-answered
        for k in range(50, 400):
            assert plant.step(k * 2000) == k * 2000
        end = time.monotonic() + 5.0                      # its GCS link lives on: streams up to now
        while (gcs.latest.get("SERVO_OUTPUT_RAW") is None or gcs.latest["SERVO_OUTPUT_RAW"].time_usec < 600_000) \
                and time.monotonic() < end:
            time.sleep(0.05)
        assert gcs.latest["SERVO_OUTPUT_RAW"].time_usec >= 600_000
        assert fc.poll() is None
    finally:
        gcs.close()
        _stop(fc)
        plant.close()
    err = fc.stderr.read()
    assert "dropped HIL_SENSOR for t=4611686018427387904 us: expected t=100000 us" in err, err
    assert "Traceback" not in err and "refused" not in err, err


def test_the_flight_controller_gives_up_on_a_plant_that_never_answers():
    silent = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    silent.bind(("127.0.0.1", 0))                         # a plant claimed by someone else: silent
    fc, _ = _fc(silent.getsockname()[1], "--connect-timeout", "2")
    try:
        code = fc.wait(20)                                # waited for ever before the fix
    finally:
        _stop(fc)
        silent.close()
    err = fc.stderr.read()
    assert code == 3, err
    assert "error: no HIL_SENSOR from the plant at udp 127.0.0.1:" in err and "in 2 s" in err, err


def test_a_strangers_handshake_cannot_claim_the_plant_for_good():
    port = free_udp_port()
    plant = subprocess.Popen([sys.executable, "-m", "sitl", "--speed", "max", "--port", str(port),
                              "--fc-timeout", "1"], cwd=ROOT, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True, start_new_session=True)
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fc = None
    gcs = None
    try:
        me = M.MAVLink(None, 1, 1)
        hello = (M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 0, 3).pack(me)
                 + M.MAVLink_command_long_message(1, 51, 511, 0, 107, 2000, 0, 0, 0, 0, 0).pack(me))
        stranger.settimeout(0.2)
        for _ in range(100):                              # until the plant is up and answers
            stranger.sendto(hello, ("127.0.0.1", port))
            try:
                stranger.recvfrom(65535)
                break
            except (socket.timeout, ConnectionRefusedError):
                pass
        else:
            pytest.fail("the plant did not answer the handshake")
        # the stranger claimed the plant and never answers step 0; the real flight controller
        # comes up after it (before the fix: the plant exited 3 and the FC waited for ever)
        fc, gcs_port = _fc(port, "--connect-timeout", "20")
        gcs = Gcs(gcs_port)
        gcs.wait_for(lambda m: m.time_boot_ms >= 2000, "ATTITUDE", timeout=30)
        assert plant.poll() is None and fc.poll() is None
    finally:
        if gcs is not None:
            gcs.close()
        if fc is not None:
            _stop(fc)
        _stop(plant)
        stranger.close()
    err = plant.stderr.read()
    assert "did not answer step 0 in 1 s; waiting for a handshake again" in err, err
    assert "Traceback" not in err
