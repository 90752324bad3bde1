"""A world of several vehicles (`python -m sitl --vehicles N`) over real UDP on loopback, each
vehicle's sim link driven by a fake flight controller of tests/test_plant_process.py (with its
own system id), exactly as docs/sim-link.md describes the link."""
import math
import re
import socket

import pytest
from pymavlink.dialects.v20 import common as mavlink

from quadcommon.geodesy import DEFAULT_HOME, Home
from quadcommon.instances import grid_homes
from tests.test_plant_process import HOVER, PERIOD_US, FakeFC, Plant, _cli

pytestmark = pytest.mark.slow
WAITING_N = re.compile(r"^sitl: waiting for (\d+) flight controllers on udp (.+)$")


class World(Plant):
    """A `python -m sitl --vehicles N --port 0`: every vehicle on a free port of its own,
    read back from the plant's first line."""

    def ready(self):
        m = self.wait_line(WAITING_N, timeout=30.0)
        self.addrs = [("127.0.0.1", int(a.rsplit(":", 1)[1])) for a in m.group(2).split(", ")]
        assert len(self.addrs) == int(m.group(1))
        return self


@pytest.fixture
def start_world(tmp_path):
    worlds, fcs = [], []

    def start(n, *args, hello=True):
        w = World(["--vehicles", str(n), *map(str, args)], tmp_path / f"stats-{len(worlds)}.json")
        worlds.append(w)
        w.ready()
        w.fcs = []
        for i, addr in enumerate(w.addrs):
            fc = FakeFC(addr)
            fc.mav = mavlink.MAVLink(None, i + 1, 1)           # instance i: system i + 1
            fcs.append(fc)
            w.fcs.append(fc)
        if hello:
            for fc in w.fcs:
                assert fc.hello(truth=True).result == mavlink.MAV_RESULT_ACCEPTED
            w.wait_line(r"all \d+ flight controllers connected")
        return w

    yield start
    for w in worlds:
        w.kill()
    for fc in fcs:
        fc.close()


def next_step(fc, after_us=-1, timeout=5.0):
    """The next step datagram later than after_us (COMMAND_ACKs and re-sent steps skipped)."""
    while True:
        s = fc.step(timeout)
        if s.sensor is not None and s.time_usec > after_us:
            return s


def lockstep(world, n, controls=lambda i, k, step: (0.0,) * 4, first=None):
    """Answer n steps on every vehicle; returns each vehicle's steps (first ones may be given)."""
    fcs = world.fcs
    steps = [[s] for s in first] if first else [[next_step(fc)] for fc in fcs]
    for k in range(n):
        for i, fc in enumerate(fcs):
            s = steps[i][-1]
            fc.answer(s.time_usec, controls(i, k, s))
        for i, fc in enumerate(fcs):
            steps[i].append(next_step(fc, steps[i][-1].time_usec))
    return steps


def test_the_world_waits_for_every_vehicle_and_steps_them_together(start_world):
    w = start_world(3, "--speed", "max", "--no-noise", hello=False)
    a, b, c = w.fcs
    assert a.hello().result == c.hello().result == mavlink.MAV_RESULT_ACCEPTED
    for fc in (a, c):                               # two of three: the clock does not start
        with pytest.raises((socket.timeout, TimeoutError)):
            fc.step(timeout=0.4)
    assert b.hello().result == mavlink.MAV_RESULT_ACCEPTED
    steps = lockstep(w, 20)
    assert [[s.time_usec for s in v] for v in steps] == [[k * PERIOD_US for k in range(21)]] * 3
    # vehicles 0 and 2 answer step 20, vehicle 1 does not: nobody gets step 21, and vehicle 1
    # gets its step 20 again
    t = steps[0][-1].time_usec
    a.answer(t)
    c.answer(t)
    for fc in (a, c):
        with pytest.raises((socket.timeout, TimeoutError)):
            fc.step(timeout=0.6)
    again = b.step(timeout=1.0)
    assert again.time_usec == t and again.raw == steps[1][-1].raw
    b.answer(t)
    assert [next_step(fc, t).time_usec for fc in (a, b, c)] == [t + PERIOD_US] * 3
    assert w.stop() == 0
    s = w.stats()
    assert s["vehicle_count"] == 3 and s["steps"] == 21
    assert [v["system_id"] for v in s["vehicles"]] == [1, 2, 3]
    assert s["vehicles"][1]["retransmits"] >= 4 and s["vehicles"][0]["retransmits"] == 0
    assert re.match(r"^sitl: stopped by SIGTERM at t=0\.042 s after 21 steps, 3 vehicles, [\d.]+x real time, "
                    r"0 dropped, 0 rejected, \d+ re-sent, 0 collisions between vehicles, 0 ground impacts$",
                    w.lines[-1]), w.lines[-1]


def test_another_period_or_a_taken_system_id_is_refused_with_a_reason(start_world):
    w = start_world(2, "--speed", "max", hello=False)
    a, b = w.fcs
    assert a.hello(truth=False).result == mavlink.MAV_RESULT_ACCEPTED
    ack = b.hello(4000, truth=False)                              # not the world's period
    assert (ack.result, ack.result_param2) == (mavlink.MAV_RESULT_DENIED, 1)
    assert "the control period is already 2000 us" in w.wait_line(r"vehicle 1: refused").string
    b.mav = mavlink.MAVLink(None, 1, 1)                           # vehicle 0's system id
    ack = b.hello(truth=False)
    assert (ack.result, ack.result_param2) == (mavlink.MAV_RESULT_DENIED, 2)
    b.mav = mavlink.MAVLink(None, 2, 1)
    assert b.hello(truth=False).result == mavlink.MAV_RESULT_ACCEPTED
    w.wait_line(r"^sitl: vehicle 1: flight controller at 127\.0\.0\.1:\d+ \(system 2\), control period 2000 us$")
    assert next_step(a).time_usec == next_step(b).time_usec == 0
    assert w.stop() == 0
    assert w.stats()["rejected"]["hello"] == 2


def test_each_vehicle_has_its_system_id_home_and_noise_and_vehicle_0_is_a_single_vehicle(start_world, tmp_path):
    def wobble(i, k, step):                                       # open loop: depends on k only
        return tuple(min(1.0, HOVER + 0.15 + 0.05 * math.sin(0.02 * k + j)) for j in range(4))
    w = start_world(3, "--speed", "max", "--seed", 7, "--disturbance", "gusts")
    steps = lockstep(w, 300, wobble)
    assert w.stop() == 0
    first = [v[0] for v in steps]
    for i, s in enumerate(first):
        assert {(m.get_srcSystem(), m.get_srcComponent()) for m in s.msgs} == {(i + 1, 51)}
    homes = grid_homes(Home(*DEFAULT_HOME), 3, 5.0)
    for v, h in zip(steps, homes):
        gps = next(s for s in v if "HIL_GPS" in s.types).by_type["HIL_GPS"]      # after its 110 ms delay
        north, east, _ = homes[0].to_local(gps.lat * 1e-7, gps.lon * 1e-7, 488.0)
        exact = homes[0].to_local(h.lat_deg, h.lon_deg, h.alt_m)
        assert math.hypot(north - exact[0], east - exact[1]) < 3.0          # px4-gz GPS noise: ~1 m
    assert round(homes[1].lon_deg * 1e7) - round(homes[0].lon_deg * 1e7) == 664   # 5 m east here
    # their own noise: the same commands, other sensor readings
    gyro = [[(s.sensor.xgyro, s.sensor.ygyro) for s in v[:50]] for v in steps]
    assert gyro[0] != gyro[1] != gyro[2] != gyro[0]
    # vehicle 0 is exactly the single-vehicle plant with the same inputs
    from tests.test_plant_process import fly
    one = Plant(["--speed", "max", "--seed", "7", "--disturbance", "gusts"], tmp_path / "one.json").ready()
    try:
        fc = FakeFC(one.addr)
        try:
            assert fc.hello().result == mavlink.MAV_RESULT_ACCEPTED
            alone = fly(fc, 300, lambda k, s: wobble(0, k, s))
        finally:
            fc.close()
    finally:
        one.kill()
    assert [s.raw for s in alone] == [s.raw for s in steps[0]]


def _gps_times(steps):
    return [s.time_usec for s in steps if "HIL_GPS" in s.types]


def test_failures_apply_to_their_vehicle_only(start_world, tmp_path):
    gps_off = tmp_path / "gps-off.yaml"
    gps_off.write_text("failures:\n  - {t_s: 0.2, unit: gps, type: 'off'}\n")
    args = ("--speed", "max", "--seed", 3)

    def run(*extra):
        w = start_world(3, *args, *extra)
        steps = lockstep(w, 400)
        assert w.stop() == 0
        return w, steps
    _, plain = run()
    w, failed = run("--failures", f"1:{gps_off}")
    assert any(re.match(r"^sitl: vehicle 1: failure injected at t=0\.20\d s: gps off$", l) for l in w.lines), w.lines
    assert _gps_times(failed[1]) and max(_gps_times(failed[1])) < 200_000       # none after 0.2 s
    assert max(_gps_times(plain[1])) > 700_000
    for i in (0, 2):                                  # the others: the same bytes as without it
        assert [s.raw for s in failed[i]] == [s.raw for s in plain[i]]
    # MAV_CMD_INJECT_FAILURE over vehicle 2's sim link: vehicle 2 only
    w = start_world(3, *args)
    fc2 = w.fcs[2]
    first = lockstep(w, 10)
    fc2.send(fc2.pack(mavlink.MAVLink_command_long_message(
        1, 51, mavlink.MAV_CMD_INJECT_FAILURE, 0, 4, 1, 0, 0, 0, 0, 0)))      # gps off
    steps = lockstep(w, 300, first=[v[-1] for v in first])
    ack = [s for s in steps[2] if s.types == ["COMMAND_ACK"]]
    assert w.stop() == 0
    assert any(re.match(r"^sitl: vehicle 2: failure injected at t=0\.02\d s: gps off$", l) for l in w.lines)
    assert not _gps_times([s for s in steps[2] if s.time_usec and s.time_usec > 200_000])
    assert max(_gps_times(steps[0])) > 500_000 and max(_gps_times(steps[1])) > 500_000
    assert len(ack) <= 1


def test_a_silent_flight_controller_fails_the_world_naming_it(start_world):
    w = start_world(3, "--speed", "max", "--fc-timeout", "1.0")
    steps = lockstep(w, 3)
    for i in (0, 2):                                   # vehicle 1's flight controller has died
        w.fcs[i].answer(steps[i][-1].time_usec)
    assert w.wait(timeout=10.0) == 3
    assert w.lines[-1] == (f"sitl: error: flight controller lost: vehicle 1 (system 2) on udp "
                           f"127.0.0.1:{w.addrs[1][1]}: no HIL_ACTUATOR_CONTROLS for t=0.006 s in 1.0 s")
    assert w.stats()["exit_code"] == 3


def test_collisions_ground_impacts_and_distances_reach_the_truth_output(start_world, tmp_path):
    observer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    observer.bind(("127.0.0.1", 0))
    observer.settimeout(5.0)
    homes = tmp_path / "homes.yaml"
    homes.write_text("homes:\n  - {east_m: 0}\n  - {east_m: 0.5}\n  - {east_m: 6, north_m: 8}\n")
    try:
        w = start_world(3, "--speed", "max", "--no-noise", "--homes", homes, "--truth-out",
                        f"udpout:127.0.0.1:{observer.getsockname()[1]}", "--truth-hz", "500")
        assert any("warning: the homes of vehicles 0 and 1 are 0.50 m apart, closer than 1.77 m" in l
                   for l in w.lines), w.lines

        def hop(i, k, step):                 # vehicle 2: full thrust for 0.5 s, then motors off
            return (1.0,) * 4 if i == 2 and k < 250 else (0.0,) * 4
        lockstep(w, 1000, hop)
        assert w.stop() == 0
        s = w.stats()
        assert s["collisions"]["between_vehicles"] == 1                   # 0 and 1, from t = 0 on
        assert s["collisions"]["ground_impacts"] == 1 and s["vehicles"][2]["ground_impacts"] == 1
        assert s["vehicles"][0]["closest_m"] == pytest.approx(0.5, abs=1e-6)
        assert s["vehicles"][2]["closest_m"] == pytest.approx(math.hypot(5.5, 8.0), abs=1e-3)
        assert any(re.match(r"^sitl: collision at t=0\.000 s: vehicle 0 \(system 1\) and vehicle 1 \(system 2\), "
                            r"0\.50 m apart", l) for l in w.lines)
        impact = next(l for l in w.lines if "ground impact" in l)
        speed = float(re.search(r"at ([\d.]+) m/s", impact).group(1))
        assert 4.0 < speed < 6.0, impact          # from about 1.3 m: sqrt(2 g h) = 5 m/s
        parser = mavlink.MAVLink(None)
        seen = []
        while not any(m[0] == "STATUSTEXT" and "Ground impact" in m[2] for m in seen):
            raw, _ = observer.recvfrom(65536)
            for m in parser.parse_buffer(raw) or []:
                seen.append((m.get_type(), m.get_srcSystem(),
                             m.text if m.get_type() == "STATUSTEXT" else getattr(m, "value", None)))
        texts = [(sys_, t) for kind, sys_, t in seen if kind == "STATUSTEXT"]
        assert texts[:2] == [(1, "Collision: vehicles 0 and 1, 0.50 m apart"),
                             (2, "Collision: vehicles 0 and 1, 0.50 m apart")]
        assert texts[-1][0] == 3 and texts[-1][1].startswith("Ground impact at ")
        dist = {sys_: v for kind, sys_, v in seen if kind == "NAMED_VALUE_FLOAT"}
        assert dist[1] == pytest.approx(0.5, abs=1e-6) and dist[2] == pytest.approx(0.5, abs=1e-6)
        assert {sys_ for kind, sys_, _ in seen if kind == "LOCAL_POSITION_NED"} == {1, 2, 3}
    finally:
        observer.close()


def test_the_same_world_at_another_speed_sends_the_same_bytes(start_world):
    def wobble(i, k, step):
        return tuple(min(1.0, HOVER + 0.1 + 0.05 * math.sin(0.03 * k + i + j)) for j in range(4))
    runs = []
    for speed in ("max", "4"):
        w = start_world(2, "--speed", speed, "--seed", 5, "--disturbance", "gusts")
        runs.append([[s.raw for s in v] for v in lockstep(w, 250, wobble)])
        assert w.stop() == 0
    assert runs[0] == runs[1]


@pytest.mark.parametrize("args,expect", [
    (["--vehicles", "0"], "the number of vehicles must be 1..10, got 0"),
    (["--vehicles", "11"], "the number of vehicles must be 1..10, got 11"),
    (["--vehicles", "3", "--port", "65534"], "--port 65534 + 2 is beyond 65535"),
    (["--vehicles", "2", "--failures", "2:missions/hover.yaml"], "there is no vehicle 2 in a world of 2"),
    (["--homes", "missions/hover.yaml"], "--homes is for a world of several vehicles"),
])
def test_bad_world_command_lines_exit_2_with_one_line(args, expect):
    r = _cli(*args)
    assert r.returncode == 2, r
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sitl: error: ") and expect in lines[0], lines


def test_a_homes_file_with_too_few_homes_exits_2_naming_it(tmp_path):
    homes = tmp_path / "homes.yaml"
    homes.write_text("homes:\n  - {lat_deg: 47.3977, lon_deg: 8.5456}\n  - {east_m: 3, alt_m: 2}\n")
    r = _cli("--vehicles", "2", "--homes", str(homes))
    assert r.returncode == 2 and "homes.yaml:3: homes[1].alt_m: an offset entry takes up_m" in r.stderr, r.stderr
    homes.write_text("homes:\n  - {east_m: 0}\n")
    r = _cli("--vehicles", "2", "--homes", str(homes))
    assert r.returncode == 2 and "homes.yaml:2: homes: lists 1 homes for 2 vehicles" in r.stderr, r.stderr
