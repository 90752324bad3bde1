"""The plant process (`python -m sitl`) over real UDP on loopback, driven by a fake flight
controller written here with pymavlink, exactly as docs/sim-link.md describes the link.

Every plant runs in its own session on a port it picked itself (`--port 0`, read back from its
first stderr line), and the fixture kills its process group whatever happens, so these tests
leave nothing behind and can run side by side.
"""
import json
import math
import os
import queue
import random
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

ROOT = Path(__file__).resolve().parents[1]
PERIOD_US = 2000
HOVER = 1.5 * 9.81 / 4 / 6.0          # iris: normalised per-motor command that balances weight
WAITING = re.compile(r"^sitl: waiting for the flight controller on udp 127\.0\.0\.1:(\d+)$")
STEP_TYPES = ["HIL_STATE_QUATERNION", "LOCAL_POSITION_NED", "HIL_SENSOR"]

pytestmark = pytest.mark.slow


class Plant:
    """One `python -m sitl` process; stderr is collected line by line in a thread."""

    def __init__(self, args, stats_path):
        self.stats_path = stats_path
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "sitl", "--port", "0", *args, "--stats", str(stats_path)],
            cwd=ROOT, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
            text=True, start_new_session=True)
        self.lines: list[str] = []
        self._q: queue.Queue = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self.port = self.addr = None

    def ready(self):
        """Wait for the plant's first line, which names the port it bound."""
        m = self.wait_line(WAITING, timeout=30.0)
        self.port = int(m.group(1))
        self.addr = ("127.0.0.1", self.port)
        return self

    def _read(self):
        try:
            for line in self.proc.stderr:
                self._q.put(line.rstrip("\n"))
        except (ValueError, OSError):       # closed by kill() after a join that timed out
            pass
        self._q.put(None)

    def wait_line(self, pattern, timeout=10.0):
        """The first new stderr line matching pattern (a regex), waiting up to timeout s."""
        pattern = re.compile(pattern) if isinstance(pattern, str) else pattern
        end = time.monotonic() + timeout
        while True:
            try:
                line = self._q.get(timeout=max(0.0, end - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"no stderr line matching {pattern.pattern!r} in {timeout} s; "
                                     f"got {self.lines}") from None
            if line is None:
                raise AssertionError(f"plant exited before {pattern.pattern!r}; stderr: {self.lines}")
            self.lines.append(line)
            m = pattern.search(line)
            if m:
                return m

    def stop(self, sig=signal.SIGTERM, timeout=10.0) -> int:
        self.proc.send_signal(sig)
        return self.wait(timeout)

    def wait(self, timeout=10.0) -> int:
        code = self.proc.wait(timeout=timeout)
        self.drain()
        return code

    def drain(self):
        """Collect the remaining stderr after the process has exited."""
        while True:
            try:
                line = self._q.get(timeout=5.0)
            except queue.Empty:
                return
            if line is None:
                return
            self.lines.append(line)

    def stats(self) -> dict:
        return json.loads(Path(self.stats_path).read_text())

    def kill(self):
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        try:
            self.proc.wait(timeout=10.0)
        finally:
            self._reader.join(5.0)          # to the pipe's end, before closing it under the reader
            if self.proc.stderr:
                self.proc.stderr.close()


@pytest.fixture
def start_plant(tmp_path):
    plants = []

    def start(*args):
        p = Plant([str(a) for a in args], tmp_path / f"stats-{len(plants)}.json")
        plants.append(p)          # before anything can fail, so that teardown kills it
        return p.ready()

    yield start
    for p in plants:
        p.kill()


class Step:
    """One plant datagram, decoded."""

    def __init__(self, raw, msgs):
        self.raw = raw
        self.msgs = msgs
        self.types = [m.get_type() for m in msgs]
        self.by_type = {m.get_type(): m for m in msgs}
        self.sensor = self.by_type.get("HIL_SENSOR")
        self.time_usec = self.sensor.time_usec if self.sensor else None
        self.local = self.by_type.get("LOCAL_POSITION_NED")


class FakeFC:
    """A minimal flight controller: system 1, component 1, an ephemeral UDP socket."""

    def __init__(self, plant_addr):
        self.plant = plant_addr
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.mav = mavlink.MAVLink(None, 1, 1)

    def close(self):
        self.sock.close()

    def pack(self, msg) -> bytes:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def send(self, data: bytes):
        self.sock.sendto(data, self.plant)

    def hello_bytes(self, period_us=PERIOD_US, truth=True) -> bytes:
        """The handshake; with `truth` it also asks for ground truth in every step, as the flight
        controller's truth estimator does (these tests fly on it)."""
        out = (self.pack(mavlink.MAVLink_heartbeat_message(
                   mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 0, 0, 0, 3))
               + self.pack(mavlink.MAVLink_command_long_message(
                   1, 51, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mavlink.MAVLINK_MSG_ID_HIL_SENSOR,
                   period_us, 0, 0, 0, 0, 0)))
        if truth:
            out += self.pack(mavlink.MAVLink_command_long_message(
                1, 51, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,
                period_us, 0, 0, 0, 0, 0))
        return out

    def recv(self, timeout=5.0):
        """(raw datagram, decoded messages) of the next datagram from the plant."""
        self.sock.settimeout(timeout)
        raw, addr = self.sock.recvfrom(65536)
        assert addr == self.plant
        parser = mavlink.MAVLink(None, 1, 1)      # fresh: one datagram, complete frames
        return raw, parser.parse_buffer(raw) or []

    def hello(self, period_us=PERIOD_US, truth=True):
        """Send the handshake; return the COMMAND_ACK of its control period (after the one of the
        truth request, when the period was accepted)."""
        self.send(self.hello_bytes(period_us, truth))
        raw, msgs = self.recv()
        assert [m.get_type() for m in msgs] == ["COMMAND_ACK"], msgs
        if truth and msgs[0].result == mavlink.MAV_RESULT_ACCEPTED:
            _, more = self.recv()
            assert [(m.get_type(), m.result) for m in more] == [("COMMAND_ACK", mavlink.MAV_RESULT_ACCEPTED)]
        return msgs[0]

    def step(self, timeout=5.0) -> Step:
        raw, msgs = self.recv(timeout)
        return Step(raw, msgs)

    def actuator_bytes(self, time_usec, controls=(0.0,) * 4, armed=True, lockstep=True) -> bytes:
        mode = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        return self.pack(mavlink.MAVLink_hil_actuator_controls_message(
            time_usec, list(controls) + [0.0] * (16 - len(controls)), mode, 1 if lockstep else 0))

    def answer(self, time_usec, controls=(0.0,) * 4, armed=True):
        self.send(self.actuator_bytes(time_usec, controls, armed))


@pytest.fixture
def fc_factory():
    fcs = []

    def make(plant):
        fc = FakeFC(plant.addr)
        fcs.append(fc)
        return fc

    yield make
    for fc in fcs:
        fc.close()


def connect(start_plant, fc_factory, *args):
    plant = start_plant(*args)
    fc = fc_factory(plant)
    ack = fc.hello()
    assert (ack.command, ack.result) == (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_RESULT_ACCEPTED)
    assert (ack.target_system, ack.target_component) == (1, 1)
    assert (ack.get_srcSystem(), ack.get_srcComponent()) == (1, 51)
    plant.wait_line(r"^sitl: flight controller at 127\.0\.0\.1:\d+, control period 2000 us$")
    return plant, fc


def fly(fc, n, controls=lambda k, step: (0.0,) * 4, armed=True, first=None, timeout=5.0):
    """Answer n steps; returns the steps received (the first one may be given). A step the
    plant re-sent because this process was slow to answer (0.25 s: a busy machine can
    deschedule it that long) is skipped, as the answer to it is already on its way."""
    steps = []
    step = first or fc.step(timeout)
    for k in range(n):
        steps.append(step)
        fc.answer(step.time_usec, controls(k, step), armed)
        step = fc.step(timeout)
        while None not in (step.time_usec, steps[-1].time_usec) and step.time_usec <= steps[-1].time_usec:
            step = fc.step(timeout)
    steps.append(step)
    return steps


def altitude_hold(target_up_m):
    """A PD altitude loop on the truth (LOCAL_POSITION_NED), as normalised motor commands."""
    def controls(k, step):
        up, v_up = -step.local.z, -step.local.vz
        accel = 6.25 * (target_up_m - up) - 5.0 * v_up          # critically damped, 2.5 rad/s
        u = min(1.0, max(0.0, HOVER + accel * 1.5 / (4 * 6.0)))
        return (u,) * 4
    return controls


# -- handshake --------------------------------------------------------------------------------
def test_without_a_truth_request_a_step_carries_only_the_sensors(start_plant, fc_factory):
    """A flight controller on its EKF gets HIL_SENSOR every step and HIL_GPS at the GPS rate;
    the plant's ground truth goes to observers only (--truth-out)."""
    observer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    observer.bind(("127.0.0.1", 0))
    observer.settimeout(5.0)
    try:
        plant = start_plant("--speed", "max", "--no-noise", "--truth-out",
                            f"udpout:127.0.0.1:{observer.getsockname()[1]}", "--truth-hz", "100")
        fc = fc_factory(plant)
        assert fc.hello(truth=False).result == mavlink.MAV_RESULT_ACCEPTED
        steps = fly(fc, 60)
        assert all(s.types in (["HIL_SENSOR"], ["HIL_GPS", "HIL_SENSOR"]) for s in steps), [s.types for s in steps]
        parser = mavlink.MAVLink(None, 1, 1)
        seen = []
        while len(seen) < 10:
            raw, addr = observer.recvfrom(65536)
            seen += [(m.get_type(), m.get_srcComponent(), getattr(m, "time_usec", None)) for m in parser.parse_buffer(raw) or []]
        hsq = [m for m in seen if m[0] == "HIL_STATE_QUATERNION"]
        assert hsq and all(c == 51 for _, c, _ in seen)
        assert [t for _, _, t in hsq[:3]] == [0, 10_000, 20_000]          # 100 Hz of simulated time
    finally:
        observer.close()


def test_handshake_is_acked_and_step_zero_follows(start_plant, fc_factory):
    plant, fc = connect(start_plant, fc_factory, "--speed", "max", "--no-noise")
    step = fc.step()
    assert step.raw[0] == 0xFD                                    # MAVLink 2
    assert step.types == ["HIL_GPS"] + STEP_TYPES                 # GPS is due at t = 0
    assert all((m.get_srcSystem(), m.get_srcComponent()) == (1, 51) for m in step.msgs)
    s = step.sensor
    assert step.time_usec == 0 and step.by_type["HIL_GPS"].time_usec == 0
    assert step.local.time_boot_ms == 0
    # at rest on the ground at home, motors off
    assert (s.xacc, s.yacc) == (0.0, 0.0) and s.zacc == pytest.approx(-9.81, abs=1e-5)
    assert (s.fields_updated, s.id) == (0x1FFF, 0)
    assert s.pressure_alt == pytest.approx(488.0, abs=1e-3)
    gps = step.by_type["HIL_GPS"]
    assert (gps.fix_type, gps.satellites_visible) == (3, 10)
    assert (gps.lat, gps.lon, gps.alt) == (473977420, 85455940, 488000)
    q = step.by_type["HIL_STATE_QUATERNION"].attitude_quaternion
    # the plant starts facing east (ENU yaw 0): NED heading 90 degrees
    assert q == pytest.approx([math.sqrt(0.5), 0.0, 0.0, math.sqrt(0.5)], abs=1e-6)


@pytest.mark.parametrize("period_us", [2500, 0, -2000, 2000.5, float("nan"), float("inf"), 5e6])
def test_handshake_denied_for_a_bad_period_and_the_plant_keeps_waiting(start_plant, fc_factory, period_us):
    plant = start_plant("--speed", "max")
    fc = fc_factory(plant)
    ack = fc.hello(period_us)
    assert (ack.command, ack.result) == (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAV_RESULT_DENIED)
    plant.wait_line(r"^sitl: refused the flight controller at 127\.0\.0\.1:\d+: control period")
    # still waiting: a good handshake (here from another socket) is accepted and steps start
    other = fc_factory(plant)
    assert other.hello(PERIOD_US).result == mavlink.MAV_RESULT_ACCEPTED     # (its truth request too)
    assert other.step().time_usec == 0


def test_period_must_be_a_multiple_of_the_physics_step(start_plant, fc_factory):
    plant = start_plant("--speed", "max", "--physics-hz", "400")     # 2500 us physics step
    fc = fc_factory(plant)
    assert fc.hello(2000).result == mavlink.MAV_RESULT_DENIED
    assert "not a positive multiple of the 2500 us physics step" in plant.wait_line("refused").string
    assert fc.hello(5000).result == mavlink.MAV_RESULT_ACCEPTED


# -- lockstep ---------------------------------------------------------------------------------
def test_lockstep_time_advances_one_period_per_actuator_message(start_plant, fc_factory):
    plant, fc = connect(start_plant, fc_factory, "--speed", "max", "--no-noise")
    steps = fly(fc, 120)
    assert [s.time_usec for s in steps] == [k * PERIOD_US for k in range(121)]
    for k, s in enumerate(steps):
        assert s.types == (["HIL_GPS"] if k % 50 == 0 else []) + STEP_TYPES, k
        assert all(m.time_usec == s.time_usec for m in s.msgs if m.get_type() != "LOCAL_POSITION_NED")
        assert s.local.time_boot_ms == s.time_usec // 1000
    # without an answer the plant does not advance: the next datagram is step 120 again
    again = fc.step(timeout=2.0)
    assert again.time_usec == steps[-1].time_usec and again.raw == steps[-1].raw


def test_hover_thrust_keeps_altitude(start_plant, fc_factory):
    plant, fc = connect(start_plant, fc_factory, "--speed", "max", "--no-noise")
    climb = fly(fc, 2000, altitude_hold(1.0))                     # 4 s: take off, settle at 1 m
    assert -climb[-1].local.z == pytest.approx(1.0, abs=0.01)
    hover = fly(fc, 500, lambda k, s: (HOVER,) * 4, first=climb[-1])   # 1 s of pure hover thrust
    ups = [-s.local.z for s in hover]
    assert max(ups) - min(ups) < 0.01
    assert abs(hover[-1].sensor.zacc + 9.81) < 0.05                # the IMU feels 1 g in hover


def test_step_messages_agree_in_their_units(start_plant, fc_factory):
    """Ground truth in HIL_STATE_QUATERNION (degE7, mm, cm/s, mG), LOCAL_POSITION_NED (m, m/s),
    HIL_GPS and HIL_SENSOR describe the same state (exact sensors)."""
    from quadcommon.geodesy import Home
    home = Home(47.397742, 8.545594, 488.0)
    plant, fc = connect(start_plant, fc_factory, "--speed", "max", "--no-noise")
    steps = fly(fc, 400, lambda k, s: (0.75, 0.75, 0.75, 0.7))   # climbing and turning
    for s in steps[-100:]:
        hq, lp, hs = s.by_type["HIL_STATE_QUATERNION"], s.local, s.sensor
        assert (hq.vx, hq.vy, hq.vz) == tuple(round(v * 100) for v in (lp.vx, lp.vy, lp.vz))
        assert hq.alt == round((488.0 - lp.z) * 1000)
        north, east, _ = home.to_local(hq.lat * 1e-7, hq.lon * 1e-7, 488.0)
        assert (north, east) == pytest.approx((lp.x, lp.y), abs=0.02)
        assert hq.zacc == round(hs.zacc / 9.80665 * 1000)           # mG, exact sensors
        assert (hq.rollspeed, hq.pitchspeed, hq.yawspeed) == pytest.approx((hs.xgyro, hs.ygyro, hs.zgyro))
        assert hs.pressure_alt == pytest.approx(488.0 - lp.z, abs=1e-3)
    assert steps[-1].local.vz < -0.5 and abs(steps[-1].sensor.zgyro) > 0.01
    gps = steps[350].by_type["HIL_GPS"]                               # t = 0.7 s
    lp = steps[350].local
    assert (gps.vn, gps.ve, gps.vd) == tuple(round(v * 100) for v in (lp.vx, lp.vy, lp.vz))
    assert gps.alt == round((488.0 - lp.z) * 1000) and gps.eph == 1 and gps.epv == 1


def test_disarmed_actuator_messages_apply_no_thrust(start_plant, fc_factory):
    plant, fc = connect(start_plant, fc_factory, "--speed", "max", "--no-noise")
    idle = fly(fc, 250, lambda k, s: (1.0,) * 4, armed=False)
    assert all(s.local.z == 0.0 for s in idle)
    up = fly(fc, 250, lambda k, s: (1.0,) * 4, armed=True, first=idle[-1])
    assert -up[-1].local.z > 0.3


def test_retransmits_after_a_quarter_second_without_an_answer(start_plant, fc_factory):
    plant, fc = connect(start_plant, fc_factory, "--speed", "max")
    steps = fly(fc, 5)
    last = steps[-1]
    t0 = time.monotonic()
    first = fc.step(timeout=2.0)
    t1 = time.monotonic()
    second = fc.step(timeout=2.0)
    t2 = time.monotonic()
    assert first.raw == last.raw and second.raw == last.raw        # the same step, byte for byte
    assert 0.15 < t1 - t0 < 0.6 and 0.15 < t2 - t1 < 0.6          # 0.25 s; this VM can deschedule us ~0.1 s
    fc.answer(last.time_usec)
    assert fc.step().time_usec == last.time_usec + PERIOD_US      # and the lockstep goes on
    assert plant.stop() == 0
    assert plant.stats()["retransmits"] == 2


def test_stale_and_duplicate_actuator_messages_are_ignored(start_plant, fc_factory):
    plant, fc = connect(start_plant, fc_factory, "--speed", "max")
    steps = fly(fc, 10)
    t = steps[-1].time_usec                                      # outstanding: step t
    fc.answer(t - PERIOD_US)                                     # stale: the previous step
    fc.answer(t + PERIOD_US)                                     # from the future
    fc.answer(t - 5 * PERIOD_US)
    fc.send(fc.actuator_bytes(t) + fc.actuator_bytes(t, (1.0,) * 4))  # the second is a duplicate
    nxt = fc.step()
    assert nxt.time_usec == t + PERIOD_US
    fc.answer(t)                                                  # a late duplicate of step t
    fc.answer(t + PERIOD_US)
    assert fc.step().time_usec == t + 2 * PERIOD_US               # advanced once, not twice
    assert plant.stop() == 0
    s = plant.stats()
    assert s["dropped"]["stale"] == 5 and s["steps"] == 12


def test_lockstep_flag_and_unused_channels_do_not_matter(start_plant, fc_factory):
    plant, fc = connect(start_plant, fc_factory, "--speed", "max")
    assert fc.step().time_usec == 0
    fc.send(fc.pack(mavlink.MAVLink_hil_actuator_controls_message(
        0, [0.0] * 4 + [-1.0] * 12, mavlink.MAV_MODE_FLAG_SAFETY_ARMED, 0)))
    assert fc.step().time_usec == PERIOD_US


def garbage(fc: FakeFC, t_usec: int):
    """Datagrams of every bad kind, each named; none of them may move the lockstep."""
    rng = random.Random(42)
    good = fc.actuator_bytes(t_usec, (0.5,) * 4)
    bad_crc = bytearray(good)
    bad_crc[-1] ^= 0xFF
    v1 = mavlink.MAVLink(None, 1, 1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    nan_hello = fc.pack(mavlink.MAVLink_command_long_message(
        1, 51, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, 107, float("nan"), 0, 0, 0, 0, 0))
    return {
        "random bytes": bytes(rng.randrange(256) for _ in range(300)),
        "empty": b"",
        "one marker byte": b"\xfd",
        "truncated frame": good[: len(good) // 2],
        "bad crc": bytes(bad_crc),
        "frame then junk": good[:-3] + b"\x00\x01\x02\x03\x04",
        "huge": bytes(rng.randrange(256) for _ in range(60000)),
        "nan control": fc.actuator_bytes(t_usec, (0.5, float("nan"), 0.5, 0.5)),
        "inf control": fc.actuator_bytes(t_usec, (float("inf"), 0.5, 0.5, 0.5)),
        "control above 1": fc.actuator_bytes(t_usec, (0.5, 0.5, 1.5, 0.5)),
        "negative control": fc.actuator_bytes(t_usec, (0.5, 0.5, 0.5, -0.2)),
        "unexpected message": fc.pack(mavlink.MAVLink_param_request_list_message(1, 51)),
        "unexpected command": fc.pack(mavlink.MAVLink_command_long_message(
            1, 51, 400, 0, 1, 0, 0, 0, 0, 0, 0)),
        "mavlink 1 frame": mavlink.MAVLink_param_request_list_message(1, 51).pack(v1, force_mavlink1=True),
        "unknown message id": bytes([0xFD, 1, 0, 0, 0, 1, 1, 0x39, 0x30, 0x00, 7, 0x12, 0x34]),
        "hello with nan period": nan_hello,
        "hello with another period": fc.hello_bytes(4000, truth=False),
        "time far in the future": fc.actuator_bytes(2 ** 64 - 1, (0.5,) * 4),
    }


@pytest.mark.parametrize("source", ["flight controller", "stranger"])
def test_bad_input_never_crashes_the_plant_or_breaks_the_lockstep(start_plant, fc_factory, source):
    plant, fc = connect(start_plant, fc_factory, "--speed", "max")
    stranger = fc_factory(plant)
    sender = fc if source == "flight controller" else stranger
    step = fc.step()
    expect_t = 0
    denied = 0
    for round_ in range(3):                                       # several steps, each bombarded
        assert step.time_usec == expect_t
        bad = garbage(sender, step.time_usec)
        for name, data in bad.items():
            sender.send(data)
        if source == "stranger":                                  # even a valid answer from elsewhere
            stranger.answer(step.time_usec, (1.0,) * 4)
        fc.answer(step.time_usec, (0.0,) * 4)
        step = fc.step()
        while step.types == ["COMMAND_ACK"]:                      # DENIED answers to the hellos
            assert step.msgs[0].result == mavlink.MAV_RESULT_DENIED
            denied += 1
            step = fc.step()
        expect_t += PERIOD_US
    assert step.time_usec == expect_t
    steps = fly(fc, 20, first=step)
    assert steps[-1].time_usec == expect_t + 20 * PERIOD_US
    assert plant.proc.poll() is None
    assert plant.stop() == 0
    s = plant.stats()
    log = [l for l in plant.lines if not re.match(r"^sitl: (waiting|flight controller at|stopped)", l)]
    if source == "stranger":
        assert s["dropped"]["stranger"] == 3 * (len(bad) + 1)
        assert s["rejected"] == {"invalid": 0, "hello": 0} and s["dropped"]["stale"] == 0
        kinds = [r"dropped a datagram from 127\.0\.0\.1:\d+: not the flight controller"]
    else:
        assert denied == 3 * 2
        assert s["rejected"] == {"invalid": 3 * 4, "hello": 3 * 2}
        assert s["dropped"]["stale"] == 3                         # the one from the far future
        assert s["dropped"]["undecodable"] >= 3 * 7
        assert s["dropped"]["unexpected"] >= 3 * 4              # random bytes hold "frames" too
        assert s["dropped"]["stranger"] == 0
        kinds = ["dropped undecodable input", "dropped unexpected input", "dropped a stale",
                 r"rejected HIL_ACTUATOR_CONTROLS t=0 us: controls\[1\] = nan", "refused the flight controller"]
    # rate-limited: one line per kind (all of this took far less than 5 s)
    assert len(log) == len(kinds), log
    for pattern in kinds:
        assert sum(bool(re.search(pattern, l)) for l in log) == 1, (pattern, log)


def test_the_decoder_never_raises_on_mutated_datagrams():
    """In process, many more cases than the process tests send: random mutations of good
    datagrams give only typed values, and a good datagram afterwards still decodes."""
    from sitl.simlink import Actuators, Decoder, Heartbeat, Hello, InjectFailure, Rejected, TruthRequest
    dec = Decoder()
    fc = FakeFC(("127.0.0.1", 9))
    try:
        seeds = [fc.actuator_bytes(2000, (0.5,) * 4), fc.hello_bytes(), b""]
    finally:
        fc.close()
    rng = random.Random(3)
    for _ in range(5000):
        data = bytearray(rng.choice(seeds) * rng.randrange(1, 3))
        for _ in range(rng.randrange(1, 4)):
            op = rng.randrange(3)
            if op == 0 and data:
                data[rng.randrange(len(data))] = rng.randrange(256)
            elif op == 1 and data:
                del data[rng.randrange(len(data)):]
            else:
                data += bytes(rng.randrange(256) for _ in range(rng.randrange(1, 30)))
        out = dec.decode(bytes(data))
        assert out and all(type(v) in (Actuators, Hello, Heartbeat, Rejected, TruthRequest, InjectFailure) for v in out)
        assert all(0.0 <= c <= 1.0 for v in out if type(v) is Actuators for c in v.controls)
    assert dec.decode(seeds[0]) == [Actuators(2000, (0.5,) * 4, True, True)]


def test_the_first_hello_wins_and_strangers_cannot_take_over(start_plant, fc_factory):
    plant, fc = connect(start_plant, fc_factory, "--speed", "max")
    intruder = fc_factory(plant)
    intruder.send(intruder.hello_bytes())
    step = fc.step()
    fc.send(fc.hello_bytes(truth=False))                          # a repeated hello: re-ACKed
    raw, msgs = fc.recv()
    assert [m.get_type() for m in msgs] == ["COMMAND_ACK"] and msgs[0].result == 0
    fc.answer(step.time_usec)
    assert fc.step().time_usec == PERIOD_US
    assert plant.stop() == 0
    assert plant.stats()["dropped"]["stranger"] == 1


# -- loss, signals, exit codes ---------------------------------------------------------------
def test_flight_controller_loss_exits_3_with_one_line(start_plant, fc_factory):
    plant, fc = connect(start_plant, fc_factory, "--speed", "max", "--fc-timeout", "1.0")
    fly(fc, 3)
    silent_since = time.monotonic()
    code = plant.wait(timeout=10.0)
    elapsed = time.monotonic() - silent_since
    assert code == 3
    assert 0.75 < elapsed < 2.5                                   # 1.0 s, counted from the plant's last send
    assert plant.lines[-1] == ("sitl: error: flight controller lost: no HIL_ACTUATOR_CONTROLS "
                               "for t=0.006 s in 1.0 s")
    assert not any("Traceback" in l for l in plant.lines)
    assert plant.stats()["exit_code"] == 3


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_stops_the_plant_with_exit_0_and_a_summary(start_plant, fc_factory, sig):
    plant, fc = connect(start_plant, fc_factory, "--speed", "max")
    fly(fc, 10)
    assert plant.stop(sig) == 0
    after = plant.lines[plant.lines.index(next(l for l in plant.lines if "flight controller at" in l)) + 1:]
    assert len(after) == 1, after
    assert re.match(rf"^sitl: stopped by {sig.name} at t=0\.020 s after 10 steps, [\d.]+x real time, "
                    r"0 dropped, 0 rejected, \d+ re-sent$", after[0]), after[0]
    s = plant.stats()
    for key in ("steps", "sim_time_s", "wall_s", "real_time_factor", "lateness_p50_ms",
                "lateness_p99_ms", "missed_fraction", "slips", "dropped", "rejected"):
        assert key in s
    assert (s["steps"], s["sim_time_s"], s["exit_code"]) == (10, pytest.approx(0.02), 0)


def test_sigterm_before_any_flight_controller(start_plant):
    plant = start_plant()
    code = plant.stop()
    assert code == 0, plant.lines
    assert plant.lines[-1] == "sitl: stopped by SIGTERM before a flight controller connected"


def test_a_failed_simulation_exits_4_with_one_line(start_plant, fc_factory, tmp_path):
    spin = tmp_path / "spin.yaml"       # lift it off and spin it up: over 200 rad/s after 4 s
    spin.write_text("disturbance:\n  type: step\n  t_s: 0\n  accel: [0, 0, 20, 50, 0, 0]\n")
    plant, fc = connect(start_plant, fc_factory, "--speed", "max", "--disturbance", spin)
    with pytest.raises((socket.timeout, TimeoutError)):
        fly(fc, 5000, timeout=1.0)
    assert plant.wait() == 4
    assert re.match(r"^sitl: error: the simulation stopped at t=\d+\.\d+ s: over_spin \(.+\)$",
                    plant.lines[-1]), plant.lines
    assert plant.stats()["exit_code"] == 4


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "sitl", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=60)


@pytest.mark.parametrize("args,expect", [
    (["--speed", "0"], "--speed"),
    (["--speed", "fast"], "positive number or max"),
    (["--port", "70000"], "port must be in 0..65535"),
    (["--physics-hz", "-5"], "--physics-hz"),
    (["--airframe", "hexa"], "unknown airframe 'hexa'"),
    (["--disturbance", "storm"], "unknown disturbance 'storm'"),
    (["--home", "47.4,8.5"], "home must be LAT,LON,ALT"),
    (["--home", "95,8.5,400"], "latitude"),
    (["--gps-warmup", "-1"], "--gps-warmup"),
    (["--sensors", "bogus"], "unknown sensor profile 'bogus'"),
    (["--fc-timeout", "0"], "--fc-timeout"),
    (["--seed", "x"], "--seed"),
    (["--bogus"], "unrecognized arguments: --bogus"),
])
def test_bad_command_lines_exit_2_with_one_line(args, expect):
    r = _cli(*args)
    assert r.returncode == 2, r
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("sitl: error: ") and expect in lines[0], lines[0]


def test_a_bad_airframe_file_exits_2_naming_the_field(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text((ROOT / "quadcommon" / "airframes" / "iris.yaml").read_text().replace("mass_kg: 1.5", "mass_kg: -1"))
    r = _cli("--airframe", str(bad))
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    assert "mass_kg" in r.stderr and "Traceback" not in r.stderr


def test_port_in_use_exits_1_with_one_line():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        r = _cli("--port", str(port))
    assert r.returncode == 1
    assert r.stderr.strip().splitlines() == [f"sitl: error: cannot open udp 127.0.0.1:{port}: "
                                             "Address already in use"]


# -- determinism and pacing --------------------------------------------------------------------
def _recorded_flight(start_plant, fc_factory, seed):
    plant, fc = connect(start_plant, fc_factory, "--speed", "max", "--seed", seed,
                        "--disturbance", "gusts")

    def wobble(k, step):                                          # open loop: depends on k only
        return tuple(min(1.0, HOVER + 0.15 + 0.05 * math.sin(0.02 * k + i)) for i in range(4))
    steps = fly(fc, 400, wobble)
    assert plant.stop() == 0
    return [s.raw for s in steps]


def test_same_seed_and_inputs_give_byte_identical_datagrams(start_plant, fc_factory):
    a = _recorded_flight(start_plant, fc_factory, 7)
    b = _recorded_flight(start_plant, fc_factory, 7)
    c = _recorded_flight(start_plant, fc_factory, 8)
    assert len(a) == 401 and a == b
    assert a[0] != c[0] and sum(x != y for x, y in zip(a, c)) > 390   # the seed changes the noise


def test_speed_1_keeps_simulated_time_to_wall_time(start_plant, fc_factory):
    plant, fc = connect(start_plant, fc_factory, "--speed", "1")
    first = fc.step()
    t0 = time.monotonic()
    steps = fly(fc, 500, first=first)
    wall = time.monotonic() - t0
    sim = (steps[-1].time_usec - first.time_usec) / 1e6
    assert sim == pytest.approx(1.0)
    # Never ahead of the wall clock; behind it only by what this VM's scheduler costs (it
    # deschedules an idle process for up to ~100 ms now and then, which catch-up absorbs).
    assert 0.98 * sim <= wall <= sim + 0.3
    assert plant.stop() == 0
    s = plant.stats()
    assert s["slips"] == 0 and s["lateness_p50_ms"] < PERIOD_US / 1000
    assert 0.75 <= s["real_time_factor"] <= 1.02


def test_speed_n_runs_n_times_faster(start_plant, fc_factory):
    plant, fc = connect(start_plant, fc_factory, "--speed", "2.5")
    first = fc.step()
    t0 = time.monotonic()
    fly(fc, 625, first=first)                                     # 1.25 simulated s
    wall = time.monotonic() - t0
    assert 0.98 * 0.5 <= wall <= 0.5 + 0.3                        # never ahead; see above
