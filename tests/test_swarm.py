"""Several vehicles in one world: one plant (`python -m sitl --vehicles 3`), three real flight
controllers with PX4's instance map (`python -m flightstack --instance i`), real MAVLink over
real UDP, at --speed max, as a swarm application sees them. Bands over simulated time, against
the plant's ground truth."""
import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from groundstation.fly import fly
from groundstation.launcher import free_udp_ports
from pymavlink.dialects.v20 import common as mavlink
from quadcommon.missionfile import load_mission
from tests.sitl_harness import ROOT, Fleet, run_cli

pytestmark = pytest.mark.slow
M = mavlink
PERIOD_US = 2000

SHORT = """name: short
trajectory: waypoints
frame: local
takeoff_alt_m: 1.5
items:
  - {pos: [1, 1, 2], hold_s: 2, accept_m: 0.3}
  - {type: land}
"""


# These flights are about the world and its lockstep, not about the EKF's alignment: its wait for
# 10 s of healthy GPS before it is ready (EKF2_REQ_GPS_H) is cut to 2 s.
QUICK_EKF = "EKF2_REQ_GPS_H: 2\n"


@pytest.fixture
def fleet_factory(tmp_path):
    made = []
    params = tmp_path / "quick-ekf.yaml"
    params.write_text(QUICK_EKF)

    def make(n=3, **kw):
        f = Fleet(n, params=str(params), **kw)
        made.append(f)
        return f

    yield make
    for f in made:
        f.close()


def clocks(fleet) -> list[int]:
    """Every flight controller's simulated time (us) with the world stopped: the plant is
    frozen (SIGSTOP) while each one answers a TIMESYNC (tc1 = its clock in ns)."""
    fleet.sitl.plant.send_signal(signal.SIGSTOP)
    try:
        time.sleep(0.2)                           # whatever was in flight has arrived
        out = []
        for k, g in enumerate(fleet.gcs):
            ts1 = 1000 + k
            with g.lock:
                n = g.count
            g.mav.timesync_send(0, ts1)
            out.append(g._wait_after(n, lambda m: m.ts1 == ts1, "TIMESYNC", 5.0).tc1 // 1000)
        return out
    finally:
        fleet.sitl.plant.send_signal(signal.SIGCONT)


def airborne(truth, system, above_m=0.5):
    ts = [s.t_s for s in truth.track(system).samples if -s.pos_ned_m[2] > above_m]
    return (min(ts), max(ts)) if ts else None


def test_three_vehicles_fly_their_missions_at_once_in_one_lockstep(fleet_factory, tmp_path):
    f = fleet_factory(3)
    assert f.heartbeats >= {1, 2, 3}                          # all three on the one GCS port
    assert {m.get_srcSystem() for g in f.gcs for m in [g.heartbeat()]} == {1, 2, 3}
    path = tmp_path / "short.yaml"
    path.write_text(SHORT)
    plan = load_mission(path)
    results, errors = {}, {}

    def run(i):
        try:
            results[i] = fly(f.gcs[i], plan, quiet=True, timeout_s=240.0)
        except Exception as exc:                 # noqa: BLE001 - reported by the test below
            errors[i] = exc
    threads = [threading.Thread(target=run, args=(i,), daemon=True) for i in range(3)]
    for t in threads:
        t.start()
    # while they fly: the three clocks, each time the world is stopped, at most one step apart
    spreads = []
    deadline = time.monotonic() + 120.0
    while len(spreads) < 4 and time.monotonic() < deadline and any(t.is_alive() for t in threads):
        time.sleep(0.7)
        c = clocks(f)
        spreads.append(max(c) - min(c))
        assert min(c) > 0
    for t in threads:
        t.join(240.0)
    assert not errors, errors
    print("clock spreads (us):", spreads)
    assert len(spreads) == 4 and max(spreads) <= PERIOD_US, spreads
    for i in range(3):
        r = results[i]
        assert r["complete"] and r["disarmed"] and sorted(r["reached"]) == [0, 1, 2], r
    # they flew at the same time: their airborne intervals (true altitude above 0.5 m) overlap
    # by most of the flight (measured: 9.4 of 10.3 s)
    spans = [airborne(f.truth, s) for s in (1, 2, 3)]
    assert all(spans), spans
    overlap = min(b for _, b in spans) - max(a for a, _ in spans)
    assert overlap > 0.5 * min(b - a for a, b in spans), spans
    # each flew its own mission about its own home: up to the 2 m waypoint, 1 m east and north
    for s in (1, 2, 3):
        top = max(-x.pos_ned_m[2] for x in f.truth.track(s).samples)
        assert 1.8 < top < 2.3
        assert all(d > 4.0 for _, d in f.truth.track(s).min_dist)      # homes 5 m apart
    # per-vehicle failure injection: GPS off on vehicle 2 (system 2) only. Each vehicle's
    # GPS_RAW_INT carries the time of the last fix it received: vehicle 2's stops there, the
    # others' go on at 10 Hz.
    g1, g2, g3 = f.gcs
    assert g2.param_set("SYS_FAILURE_EN", 1) == 1
    t_off = g2.sim_time
    assert g2.command(M.MAV_CMD_INJECT_FAILURE, 4, 1, 0) == M.MAV_RESULT_ACCEPTED    # gps, off
    g2.wait_sim(0.5)
    fixes = {k: [m.time_usec for m in g.collect("GPS_RAW_INT", 3.0)] for k, g in enumerate(f.gcs)}
    log = f.log()
    # the plant's time of the injection, however long the command took to get there
    at = re.search(r"sitl: vehicle 1: failure injected at t=([\d.]+) s: gps off", log)
    assert at and len(re.findall(r"failure injected", log)) == 1, log
    t_inj = float(at.group(1))
    assert t_off <= t_inj < t_off + 2.0, (t_off, t_inj)
    assert len(fixes[1]) > 10 and max(fixes[1]) <= t_inj * 1e6, (t_inj, fixes[1][-3:])
    for k in (0, 2):
        assert len(set(fixes[k])) > 10 and max(fixes[k]) > (t_inj + 1.0) * 1e6, fixes[k][-3:]   # 5 Hz


def _autostart_truth(fleet_factory, tmp_path, speed, seed=7):
    path = tmp_path / "shorter.yaml"
    path.write_text(SHORT.replace("hold_s: 2", "hold_s: 0.5"))
    f = fleet_factory(3, speed=speed, autostart=str(path), disturbance="gusts", seed=seed, ready=False)
    try:
        for g in f.gcs:
            g.wait_text("Disarmed after landing", timeout=180)
        time.sleep(0.3)
        return {s: {x.t_s: x for x in f.truth.track(s).samples} for s in (1, 2, 3)}
    finally:
        f.close()


def test_a_swarm_flight_with_autostart_is_bit_identical_run_to_run_and_at_another_speed(fleet_factory, tmp_path):
    a = _autostart_truth(fleet_factory, tmp_path, "max")
    b = _autostart_truth(fleet_factory, tmp_path, "2")
    for s in (1, 2, 3):
        end = min(max(a[s]), max(b[s]))           # each run stops a moment after its landings
        ka, kb = {t for t in a[s] if t <= end}, {t for t in b[s] if t <= end}
        common = ka & kb
        assert len(common) > 0.99 * max(len(ka), len(kb)) and len(common) > 500
        assert all(a[s][t] == b[s][t] for t in common)            # the same flight, bit for bit
    # ... and the vehicles are not copies of each other: each has its own sensors and gusts
    t = [k for k in set(a[1]) & set(a[2]) if a[1][k].pos_ned_m[2] < -0.3 and a[2][k].pos_ned_m[2] < -0.3]
    assert len(t) > 200 and sum(a[1][k].pos_ned_m != a[2][k].pos_ned_m for k in t) > 0.99 * len(t)
    assert max(-x.pos_ned_m[2] for x in a[3].values()) > 1.8     # and they flew


@pytest.mark.parametrize("args,expect", [
    (["-m", "groundstation.launcher", "--vehicles", "0"], "the number of vehicles must be 1..10, got 0"),
    (["-m", "groundstation.launcher", "--vehicles", "11"], "the number of vehicles must be 1..10, got 11"),
    (["-m", "groundstation.launcher", "--vehicles", "3", "--system-ids", "1,2,2"], "system id 2 is given twice"),
    (["-m", "groundstation.launcher", "--vehicles", "2", "--system-ids", "1,251"], "must be 1..250"),
    (["-m", "groundstation.launcher", "--vehicles", "3", "--api-port", "4559"],
     "the API ports 4559..4561 and the sim ports 4560..4562 clash (port 4560)"),
    (["-m", "groundstation.launcher", "--vehicles", "3", "--gcs-port", "14541"],
     "the GCS port 14541..14541 and the API ports 14540..14542 clash"),
    (["-m", "groundstation.launcher", "--vehicles", "2", "--failures", "2:missions/hover.yaml"], "no vehicle 2"),
    (["-m", "groundstation.launcher", "--system-ids", "1"], "for a world of several vehicles"),
    (["-m", "flightstack", "--instance", "10"], "the instance must be 0..9, got 10"),
    (["-m", "flightstack", "--instance", "-1"], "the instance must be 0..9, got -1"),
    (["-m", "flightstack", "--system-id", "0"], "the system id must be 1..250, got 0"),
    (["-m", "flightstack", "--system-id", "255"], "the system id must be 1..250, got 255"),
    (["-m", "flightstack", "--instance", "2", "--sim", "udp:127.0.0.1:14542"], "sim link's port 14542"),
])
def test_bad_swarm_command_lines_exit_2_with_one_line(args, expect):
    r = run_cli(*args, timeout=30)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and expect in lines[0], lines


def _plant(n, sim):
    return subprocess.Popen([sys.executable, "-m", "sitl", "--vehicles", str(n), "--port", str(sim), "--speed",
                             "max"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _fc(*args):
    return subprocess.Popen([sys.executable, "-m", "flightstack", "--no-log", *args], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)


def test_a_second_flight_controller_with_a_taken_system_id_is_refused_and_exits_2():
    sim, gcs = free_udp_ports(2), free_udp_ports(3)
    outs = lambda i: ["--out", f"udpout:127.0.0.1:{gcs}", "--out", f"udpout:127.0.0.1:{gcs + 1 + i}"]  # noqa: E731
    procs = [_plant(2, sim)]
    plant_err = []

    def claimed(vehicle):                   # the plant's lines, up to the one of vehicle's claim
        import select
        end = time.monotonic() + 60.0
        while time.monotonic() < end:
            if select.select([procs[0].stderr], [], [], 0.5)[0]:
                line = procs[0].stderr.readline()
                plant_err.append(line)
                if line.startswith(f"sitl: vehicle {vehicle}: flight controller at"):
                    return
        raise AssertionError(f"vehicle {vehicle} was not claimed: {plant_err}")
    try:
        procs.append(_fc("--instance", "0", "--sim", f"udp:127.0.0.1:{sim}", *outs(0)))
        claimed(0)                          # first: the second one is the duplicate
        procs.append(_fc("--instance", "1", "--system-id", "1", "--sim", f"udp:127.0.0.1:{sim + 1}", *outs(1)))
        assert procs[2].wait(60) == 2
        err = procs[2].stderr.read()
        assert "flightstack: error: the plant refused system id 1: another vehicle's flight controller has it" in err
        assert procs[0].poll() is None and procs[1].poll() is None          # the others carry on
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            p.wait(15)
    plant_err = "".join(plant_err) + procs[0].stderr.read()
    assert re.search(r"vehicle 1: refused the flight controller at 127\.0\.0\.1:\d+: system id 1 is already "
                     r"vehicle 0's flight controller's", plant_err), plant_err


def test_launcher_prints_a_ready_line_per_vehicle_and_stops_them_all_or_names_the_one_that_died():
    def launch():
        gcs, api, sim = free_udp_ports(1), free_udp_ports(3), free_udp_ports(3)
        proc = subprocess.Popen([sys.executable, "-m", "groundstation.launcher", "--vehicles", "3", "--speed", "max",
                                 "--gcs-port", str(gcs), "--api-port", str(api), "--sim-port", str(sim)],
                                cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True)
        lines = [proc.stdout.readline().strip() for _ in range(4)]
        want = [f"READY vehicle {i} sysid {i + 1} gcs udp:127.0.0.1:{gcs} api udp:127.0.0.1:{api + i}"
                for i in range(3)] + ["READY all"]
        if lines != want:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
            assert lines == want, proc.stderr.read()
        return proc, sim

    proc, _ = launch()
    try:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(20) == 0
        err = proc.stderr.read()
        assert "sitl: stopped by SIGTERM" in err and err.count("flightstack: stopped") == 3, err
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    proc, sim = launch()
    try:
        out = subprocess.run(["pgrep", "-f", f"flightstack --instance 1 --system-id 2 --sim udp:127.0.0.1:{sim + 1}"],
                             capture_output=True, text=True)
        os.kill(int(out.stdout.split()[0]), signal.SIGKILL)
        assert proc.wait(20) == 1
        err = proc.stderr.read()
        assert "sitl-up: error: flightstack instance 1 (system id 2) exited with code -9" in err, err
        assert err.count("flightstack: stopped") == 2 and "sitl: stopped by SIGTERM" in err, err
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_fly_flies_one_mission_per_vehicle_at_once_and_plots_their_paths(tmp_path):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    # holds longer than scripts/fly's 3 s --settle, so that each has a tracking window
    a.write_text(SHORT.replace("hold_s: 2", "hold_s: 5"))
    b.write_text(SHORT.replace("hold_s: 2", "hold_s: 5").replace("name: short", "name: other")
                 .replace("[1, 1, 2]", "[-1, 2, 2.5]"))
    out = tmp_path / "out"
    r = run_cli("-m", "groundstation.fly", str(a), str(b), "--launch", "--speed", "max", "--quiet",
                "--out", str(out), timeout=300)
    assert r.returncode == 0, r.stderr
    import json
    summary = json.loads((out / "summary.json").read_text())
    assert [(v["vehicle"], v["system_id"], v["completed"]) for v in summary] == [(0, 1, True), (1, 2, True)]
    assert summary[1]["origin_enu_m"][0] == pytest.approx(5.0, abs=1e-6)     # the second home, 5 m east
    for k, top in ((0, 2.0), (1, 2.5)):
        m = json.loads((out / f"vehicle-{k}" / "metrics.json").read_text())
        assert m["completed"] and m["disarmed"]
        rows = (out / f"vehicle-{k}" / "telemetry.csv").read_text().splitlines()
        header = rows[0].split(",")
        z = [float(line.split(",")[header.index("z_true_m")]) for line in rows[1:]
             if line.split(",")[header.index("z_true_m")]]
        assert abs(max(z) - top) < 0.3                        # each flew its own mission
        assert (out / f"vehicle-{k}" / "flight.tlog").stat().st_size > 10000
    assert (out / "paths.png").stat().st_size > 10000
    assert "[vehicle 0 (short)] short: tracking RMSE" in r.stdout
    assert "[vehicle 1 (other)] other: tracking RMSE" in r.stdout


def test_fly_refuses_missions_that_name_different_worlds(tmp_path):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text(SHORT + "disturbance: {type: wind, velocity_m_s: [2, 0, 0]}\n")
    b.write_text(SHORT + "disturbance: gusts\n")
    r = run_cli("-m", "groundstation.fly", str(a), str(b), "--launch", timeout=30)
    assert r.returncode == 2 and "the missions name different disturbances" in r.stderr, r.stderr


def test_the_swarm_example_flies_three_vehicles_in_formation_with_pymavlink_only():
    gcs, api, sim = free_udp_ports(1), free_udp_ports(3), free_udp_ports(3)
    r = subprocess.run([sys.executable, "examples/swarm.py", "--launch", "--seconds", "2", "--start-at", "17",
                        "--gcs-port", str(gcs),
                        "--api-port", str(api), "--sim-port", str(sim)], cwd=ROOT, capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    for i in range(3):
        assert f"vehicle {i}: mission complete, landed and disarmed" in r.stdout
    assert "all 3 vehicles flew the spiral in formation and landed" in r.stdout
    imports = {line.split()[1].split(".")[0] for line in (ROOT / "examples/swarm.py").read_text().splitlines()
               if line.startswith(("import ", "from "))}
    assert imports <= {"__future__", "argparse", "math", "os", "struct", "subprocess", "sys", "threading", "time",
                       "pymavlink"}, imports


def test_free_port_blocks_stay_clear_of_the_ephemeral_range_and_of_each_other_and_never_run_out():
    # the processes bind their own sockets to port 0 after the ports were chosen: a chosen port
    # from the kernel's ephemeral range could be taken by one of them before its owner binds it
    from groundstation import launcher
    blocks = [range(b, b + 3) for b in (launcher.free_udp_ports(3) for _ in range(200))]
    ports = [p for b in blocks for p in b] + [launcher.free_udp_port() for _ in range(50)]
    assert len(set(ports)) == len(ports)                     # no two hand-outs overlap
    floor = launcher._ephemeral_floor()
    if floor > 16003:
        assert max(ports) < floor
    for _ in range(20000):                   # a long sweep, two ports a run: never runs out
        launcher.free_udp_port()
