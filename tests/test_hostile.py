"""Issue 9 ("hostile input, in depth"), in process: the flight controller's GCS edge with its real
sockets on loopback but no processes, fed the red team's findings one by one. Each test failed
before its fix. The same holes over the real pair: tests/test_hostile_sitl.py; the files:
tests/test_hostile_files.py; the fuzz campaign: tests/test_fuzz.py."""
import math
import socket
import time

import pytest

from flightstack.control.gains import load_preset
from groundstation.launcher import free_udp_port
from flightstack.core import FlightCore
from flightstack.inputs import TruthSample
from flightstack.mavlink.codec import Codec, mavlink as M
from flightstack.mavlink.gcs import GcsServer
from flightstack.mavlink.links import MAX_PEERS, PEER_TIMEOUT_S, PeerTable
from flightstack.params import build_registry, f32
from quadcommon.airframe import load_airframe
from quadcommon.geodesy import DEFAULT_HOME, Home

KEY = bytes(range(32))
HOME_LAT, HOME_LON, HOME_ALT = DEFAULT_HOME


def signing_now() -> int:
    return int((time.time() - 1420070400) * 1e5)


def endpoint(system=255, component=190, key=None, link_id=1, timestamp=None):
    mav = M.MAVLink(None, srcSystem=system, srcComponent=component)
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = link_id
        mav.signing.timestamp = signing_now() if timestamp is None else timestamp
    return mav


class Vehicle:
    """A FlightCore behind a real GcsServer on one udpin link; `client` talks to it over UDP."""

    def __init__(self, key=None):
        af, g = load_airframe("iris"), load_preset("iris")
        self.core = FlightCore(af, g, build_registry(g, "smc-aladrc"), 500.0, Home(*DEFAULT_HOME))
        self.lines = []
        self.gcs = GcsServer(self.core, [f"udpin:127.0.0.1:{free_udp_port()}"], key, log=self.lines.append)
        self.link = self.gcs.links[0]
        self.port = self.link.sock.getsockname()[1]
        self.sent = []                                   # (addr, bytes) of everything sent
        self.link.send_to = lambda addr, data: self.sent.append((addr, data)) if data else None
        self.client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.client.bind(("127.0.0.1", 0))
        self.addr = self.client.getsockname()
        self.mav = endpoint()
        self.now = 100.0

    def close(self):
        self.client.close()
        self.gcs.close()

    def send_raw(self, data: bytes, sock=None):
        (sock or self.client).sendto(data, ("127.0.0.1", self.port))
        deadline = time.monotonic() + 2.0
        before = self.link.received
        while self.link.received == before and time.monotonic() < deadline:
            self.gcs.poll(self.link, self.now)
            time.sleep(0.001)
        assert self.link.received > before, "the datagram did not arrive"

    def send(self, msg, mav=None, sock=None):
        self.send_raw(msg.pack(mav or self.mav), sock)

    def received(self, addr=None):
        """Messages sent so far (to addr, if given), decoded."""
        parser = M.MAVLink(None)
        out = []
        for a, data in self.sent:
            if addr is None or a == addr:
                out += parser.parse_buffer(data) or []
        return out

    def ack(self, command):
        acks = [m for m in self.received(self.addr) if m.get_type() == "COMMAND_ACK" and m.command == command]
        assert acks, f"no COMMAND_ACK for {command}"
        return acks[-1].result

    def command_long(self, command, *params):
        p = list(params) + [math.nan] * (7 - len(params))
        self.send(M.MAVLink_command_long_message(1, 1, command, 0, *p))
        return self.ack(command)

    def command_int(self, command, frame, x, y, z, *params):
        p = list(params) + [math.nan] * (4 - len(params))
        self.send(M.MAVLink_command_int_message(1, 1, frame, command, 0, 0, *p, x, y, z))
        return self.ack(command)

    def at_rest(self):
        """A state estimate at home, on the ground (as the plant's first truth sample)."""
        self.core.on_truth(TruthSample(0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
        self.core.tick(0)
        self.gcs.on_tick(self.now)


@pytest.fixture
def vehicle():
    v = Vehicle()
    yield v
    v.close()


# -- item 1: values that later must fit a narrower MAVLink field ------------------------------
@pytest.mark.parametrize("how", ["COMMAND_LONG", "COMMAND_INT"])
def test_set_home_far_above_the_altitude_band_is_denied_and_home_position_still_encodes(vehicle, how):
    v = vehicle
    v.at_rest()
    if how == "COMMAND_LONG":
        result = v.command_long(179, 0, 0, 0, 0, HOME_LAT, HOME_LON, 2.2e6)
    else:
        result = v.command_int(179, M.MAV_FRAME_GLOBAL, int(HOME_LAT * 1e7), int(HOME_LON * 1e7), 2.2e6, 0)
    assert result == M.MAV_RESULT_DENIED
    v.gcs.on_tick(v.now)                                     # raised struct.error before the fix
    assert v.command_long(512, M.MAVLINK_MSG_ID_HOME_POSITION) == M.MAV_RESULT_ACCEPTED
    hp = [m for m in v.received(v.addr) if m.get_type() == "HOME_POSITION"][-1]
    assert hp.altitude == round(HOME_ALT * 1000)
    # in the band, and inside the local box: accepted
    assert v.command_long(179, 0, 0, 0, 0, HOME_LAT + 0.001, HOME_LON, HOME_ALT + 10) == M.MAV_RESULT_ACCEPTED
    for lat, lon, alt in [(91, HOME_LON, HOME_ALT), (HOME_LAT, 181, HOME_ALT), (HOME_LAT, HOME_LON, -2000),
                          (HOME_LAT + 1.0, HOME_LON, HOME_ALT)]:          # 111 km away: outside the box
        assert v.command_long(179, 0, 0, 0, 0, lat, lon, alt) == M.MAV_RESULT_DENIED, (lat, lon, alt)


def test_reposition_to_1e30_m_is_denied(vehicle):
    v = vehicle
    v.at_rest()
    assert v.command_long(192, -1, 1, 0, math.nan, HOME_LAT, HOME_LON, 1e30) == M.MAV_RESULT_DENIED
    assert v.command_int(192, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, int(HOME_LAT * 1e7), int(HOME_LON * 1e7),
                         1e30, -1, 1) == M.MAV_RESULT_DENIED
    texts = [m.text for m in v.received() if m.get_type() == "STATUSTEXT"]
    assert any("Reposition denied: altitude 1e+30 m AMSL" in t for t in texts), texts
    # in range it goes on to the commander, which wants the vehicle flying
    assert v.command_long(192, -1, 1, 0, math.nan, HOME_LAT, HOME_LON, HOME_ALT + 5) == M.MAV_RESULT_TEMPORARILY_REJECTED


def test_an_unencodable_value_drops_that_message_logs_once_and_keeps_the_rest(vehicle):
    v = vehicle
    v.at_rest()
    v.core.commander.set_home((0.0, 0.0, 3e6))          # past every check: only the encoder is left
    for k in range(3):
        v.core.tick((k + 1) * 2000)
        v.gcs.on_tick(v.now + k)                         # raised struct.error before the fix
    assert v.gcs.encode_errors >= 1
    assert len([l for l in v.lines if "HOME_POSITION" in l]) == 1, v.lines    # rate-limited
    assert "HOME_POSITION" in v.lines[0] and "does not fit" in v.lines[0]
    assert v.command_long(512, M.MAVLINK_MSG_ID_HOME_POSITION) == M.MAV_RESULT_FAILED
    assert v.command_long(512, M.MAVLINK_MSG_ID_ATTITUDE) == M.MAV_RESULT_ACCEPTED


def test_time_boot_ms_wraps_modulo_2_32(vehicle):
    v = vehicle
    v.at_rest()
    v.send(heartbeat())                                    # a peer of the link
    t_us = 2 ** 62
    v.core.tick(t_us)                                      # 146,000 years: wraps, never overflows
    v.sent.clear()
    v.gcs.on_tick(v.now)
    att = [m for m in v.received() if m.get_type() == "ATTITUDE"]
    assert att and att[-1].time_boot_ms == (t_us // 1000) % 2 ** 32
    assert not v.lines


def test_offboard_setpoints_and_mission_items_outside_the_box_are_refused(vehicle):
    v = vehicle
    v.at_rest()
    mask_pos = 0b0000_1111_1111_1000                         # position only
    v.send(M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask_pos,
                                                            1e30, 0, -2, 0, 0, 0, 0, 0, 0, 0, 0))
    assert v.core.offboard.count == 0 and v.gcs.rejected == 1
    mask_vel = 0b0000_1111_1100_0111                         # velocity only
    v.send(M.MAVLink_set_position_target_local_ned_message(0, 1, 1, M.MAV_FRAME_LOCAL_NED, mask_vel,
                                                            0, 0, 0, 1e6, 0, 0, 0, 0, 0, 0, 0))
    assert v.core.offboard.count == 0 and v.gcs.rejected == 2
    v.send(M.MAVLink_mission_count_message(1, 1, 1, 0))
    v.send(M.MAVLink_mission_item_int_message(1, 1, 0, M.MAV_FRAME_LOCAL_NED, 16, 0, 1, 0, 0, 0, math.nan,
                                              int(20_000 * 1e4), 0, -5.0, 0))
    acks = [m for m in v.received(v.addr) if m.get_type() == "MISSION_ACK"]
    assert acks[-1].type == M.MAV_MISSION_INVALID_PARAM5_X
    assert v.core.mission.items == ()


# -- item 2: signing lockout -----------------------------------------------------------------
def heartbeat():
    return M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE, 3)


def test_a_forged_packet_with_a_future_timestamp_cannot_lock_out_the_real_ground_station():
    codec = Codec()
    codec.set_signing(KEY)
    real = endpoint(key=KEY)
    assert len(codec.decode(heartbeat().pack(real))) == 1
    # wrong key, a timestamp a year ahead, the real ground station's link id, system, component
    forged = endpoint(key=bytes(32), timestamp=signing_now() + 365 * 86400 * 100_000)
    assert codec.decode(heartbeat().pack(forged)) == []
    for _ in range(3):                                   # before the fix: refused for good
        assert len(codec.decode(heartbeat().pack(real))) == 1
    assert codec.signatures.counts == {"good": 4, "unsigned": 0, "bad_signature": 1, "replayed": 0, "stale": 0}


def test_signing_rules_replay_stale_streams_unsigned_and_allow_unsigned():
    codec = Codec()
    codec.set_signing(KEY)
    real = endpoint(key=KEY)
    frame = heartbeat().pack(real)
    assert len(codec.decode(frame)) == 1
    assert codec.decode(frame) == []                                   # the same timestamp: a replay
    old = endpoint(key=KEY, link_id=7, timestamp=signing_now() - 2 * 6_000_000)
    assert codec.decode(heartbeat().pack(old)) == []                   # a new stream 2 min behind
    fresh = endpoint(key=KEY, link_id=7, timestamp=signing_now() - 3_000_000)
    assert len(codec.decode(heartbeat().pack(fresh))) == 1             # 30 s behind: accepted
    assert codec.decode(heartbeat().pack(endpoint())) == []            # unsigned
    assert codec.decode(heartbeat().pack(endpoint(), force_mavlink1=True)) == []
    # an accepted timestamp ahead of ours moves ours up (the vehicle signs with it)
    ahead = signing_now() + 500_000_000
    assert len(codec.decode(heartbeat().pack(endpoint(key=KEY, link_id=9, timestamp=ahead)))) == 1
    assert codec.mav.signing.timestamp >= ahead
    lax = Codec()
    lax.set_signing(KEY, allow_unsigned=True)
    assert len(lax.decode(heartbeat().pack(endpoint()))) == 1
    assert len(lax.decode(heartbeat().pack(endpoint(key=bytes(32))))) == 1


def test_the_vehicle_keeps_obeying_its_signed_ground_station_after_a_forgery():
    v = Vehicle(key=KEY)
    try:
        v.at_rest()
        v.mav = endpoint(key=KEY)
        forged = endpoint(key=bytes(32), timestamp=signing_now() + 10 ** 12)
        v.send(heartbeat(), mav=forged)
        v.send(heartbeat())
        assert v.gcs.last_gcs_heartbeat == v.now                     # heard, so no GCS-loss failsafe
        assert v.command_long(520) == M.MAV_RESULT_ACCEPTED
    finally:
        v.close()


# -- item 5: reflection and the peer table -----------------------------------------------------
def test_one_byte_or_garbage_buys_no_telemetry(vehicle):
    v = vehicle
    v.at_rest()
    v.send_raw(b"\x00")
    v.send_raw(b"\xfd" + bytes(40))
    assert v.addr not in v.link.peers
    v.sent.clear()
    v.gcs.on_tick(v.now)
    v.gcs.heartbeat_floor(v.now + 5.0)
    assert not v.received(v.addr)
    v.send(heartbeat())                                    # a valid frame: now it is a peer
    assert v.addr in v.link.peers
    v.gcs.heartbeat_floor(v.now + 10.0)
    assert v.received(v.addr)


def test_with_signing_only_a_correctly_signed_frame_makes_a_peer():
    v = Vehicle(key=KEY)
    try:
        v.send(heartbeat())                                # valid MAVLink, unsigned
        v.send(heartbeat(), mav=endpoint(key=bytes(32)))   # signed with the wrong key
        assert len(v.link.peers) == 0
        v.send(heartbeat(), mav=endpoint(key=KEY))
        assert v.addr in v.link.peers
    finally:
        v.close()


def test_the_peer_table_is_bounded_and_evicts_the_oldest_idle_peer():
    t = PeerTable()
    for k in range(MAX_PEERS):
        t.heard(("127.0.0.1", 1000 + k), now=1.0 + 0.1 * k)
    t.heard(("127.0.0.1", 1000), now=3.0)                # the first one is active again
    t.heard(("127.0.0.1", 9999), now=3.1)                # full: the one idle longest goes
    assert len(t) == MAX_PEERS and t.evicted == 1
    assert ("127.0.0.1", 1000) in t and ("127.0.0.1", 1001) not in t and ("127.0.0.1", 9999) in t
    assert t.addresses(3.1 + PEER_TIMEOUT_S + 0.1) == []    # all forgotten after the timeout


def test_many_senders_never_push_out_the_configured_link(vehicle):
    v = vehicle
    v.at_rest()
    dest = ("127.0.0.1", 9)                               # as udpout: the configured destination
    v.link.dest = dest
    socks = []
    try:
        for k in range(40):
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
            v.send(heartbeat(), sock=s)
        assert len(v.link.peers) == MAX_PEERS
        assert v.link.targets(v.now)[0] == dest and len(v.link.targets(v.now)) == MAX_PEERS + 1
    finally:
        for s in socks:
            s.close()


# -- item 8: documented bounds, as REAL32 ---------------------------------------------------------
def test_every_documented_bound_can_be_set_as_real32():
    g = load_preset("iris")
    reg = build_registry(g, "smc-aladrc")
    for d in reg.defs:
        for bound in (d.lo, d.hi):
            assert reg.set(d.name, f32(bound)) is None, d.name       # MOT_IDLE 0.3 was refused
            v = reg.get(d.name)
            assert d.lo <= v <= d.hi and f32(v) == f32(bound), (d.name, bound, v)


# -- item 4: the parameter file ----------------------------------------------------------------
def test_the_parameter_file_comments_only_means_defaults_stale_tmp_and_missing_folder(tmp_path):
    from flightstack.paramfile import ParamFile
    from quadcommon.config import ConfigError
    path = tmp_path / "p.yaml"
    reg = build_registry(load_preset("iris"), "smc-aladrc")
    pf = ParamFile(reg, path)
    assert reg.set("MPC_XY_CRUISE", 3.0) is None and pf.save() is None
    assert reg.set("MPC_XY_CRUISE", 5.0) is None and pf.save() is None     # back to the default
    assert "MPC_XY_CRUISE" not in path.read_text() and path.read_text().startswith("#")
    (tmp_path / "p.yaml.tmp").write_text("MPC_XY_CRUISE: 9\n")           # left by a kill mid-write
    again = build_registry(load_preset("iris"), "smc-aladrc")
    ParamFile(again, path)                                               # refused as empty before
    assert again.get("MPC_XY_CRUISE") == 5.0 and not (tmp_path / "p.yaml.tmp").exists()
    with pytest.raises(ConfigError, match="folder .*/no/such does not exist"):
        ParamFile(again, tmp_path / "no" / "such" / "p.yaml")
