"""scripts/bench's lockstep figures and `scripts/bench --profile`: where each step's time goes.

The flight: `missions/spiral.yaml` from --autostart (the EKF in the loop, the flight
controller's default estimator; about 66 s simulated: EKF alignment on the ground, take-off, the
20 s spiral, landing) at --speed max, with a ground station attached (a pymavlink client in this
process that reads all the telemetry the default streams send). The figures:

- the lockstep factor (the plant's --stats: simulated time per wall second from step 0 to exit)
  and its share of the in-process loop with the same EKF and sensors
  (`closedloop.runner.run(sensors="px4-gz", estimator="ekf")`, one process, no sockets);
- a bare ping-pong ceiling measured in the same run: two Python processes bouncing one raw
  datagram on loopback, each polling as the pair does (a non-blocking receive, then
  sched_yield), with nothing else to do; 2 ms divided by its round trip is the factor a pair
  with zero compute and zero codec would reach;
- with --profile, both processes' own phases (quadcommon.profiling: `python -m sitl --profile`
  into its --stats, `python -m flightstack --profile FILE`), per 2 ms step, beside the
  in-process loop's.

Printed, never asserted: the figures depend on the machine and on what else runs on it.
"""
from __future__ import annotations

import json
import os
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

from groundstation.client import Gcs
from groundstation.launcher import Sitl, SitlConfig, free_udp_port

ROOT = Path(__file__).resolve().parents[1]
SPIRAL = ROOT / "missions" / "spiral.yaml"
PERIOD_US = 2000.0

# The plant's and the flight controller's phases, in the order of one step (quadcommon.profiling).
PLANT_PHASES = ("physics", "sensors", "encode", "send", "wait for the flight controller", "decode",
                "handle answer", "truth output", "pacing", "other")
FC_PHASES = ("wait for the plant", "decode", "estimator", "control", "encode", "send", "deferred estimator",
             "telemetry", "GCS handling", "other")


def spiral_flight(tmp: Path, profile: bool = False, tag: str = "spiral", timeout_s: float = 180.0) -> dict:
    """Fly the spiral from --autostart with a ground station attached; the plant's --stats, and
    with `profile` both processes' profiles."""
    gcs = Gcs("udpin:127.0.0.1:0")
    stats, fc_prof = tmp / f"plant-{tag}.json", tmp / f"fc-{tag}.json"
    plant_args = ["--stats", str(stats)] + (["--profile"] if profile else [])
    fc_args = ["--profile", str(fc_prof), "--no-log"] if profile else ["--no-log"]
    cfg = SitlConfig(speed="max", gcs_port=gcs.conn.port.getsockname()[1], api_port=free_udp_port(),
                     sim_port=free_udp_port(), autostart=str(SPIRAL), plant_args=plant_args, fc_args=fc_args)
    log = open(tmp / f"sitl-{tag}.log", "w")
    sitl = Sitl(cfg, log=log)
    try:
        sitl.start_ready(30.0)
        # the ground station reads every frame; this thread looks for the end every 20 ms
        gcs.wait_text("Disarmed after landing", timeout=timeout_s, nap=0.02)
        t_end = gcs.sim_time
    finally:
        gcs.close()
        sitl.stop()
        log.close()
    s = json.loads(stats.read_text())
    out = dict(flight_s=t_end, rtf=s["real_time_factor"], steps=s["steps"], sim_s=s["sim_time_s"],
               plant_busy_us=s["plant_busy_per_step_us"], fc_wait_us=s["fc_wait_per_step_us"],
               cpu_per_step_us=s["cpu_per_step_us"], plant_profile=s.get("profile"))
    if profile:
        out["fc_profile"] = json.loads(fc_prof.read_text())
    return out


def inprocess_ekf_step_us(repeats: int = 3) -> dict:
    """The in-process spiral with the px4-gz sensors and the EKF: wall time per 2 ms step (best
    of `repeats`), and the factor."""
    from closedloop.runner import run
    best = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        tr = run("iris", "smc-aladrc", "spiral", sensors="px4-gz", estimator="ekf")
        wall = time.perf_counter() - t0
        per = wall / len(tr.t) * 1e6
        best = per if best is None else min(best, per)
    return dict(step_us=best, rtf=PERIOD_US / best)


_ECHO = r"""
import os, socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind(("127.0.0.1", 0))
sys.stdout.write(f"{s.getsockname()[1]}\n"); sys.stdout.flush()
buf = bytearray(2048)
recv, send, yld, flag = s.recvfrom_into, s.sendto, os.sched_yield, socket.MSG_DONTWAIT
while True:
    try:
        n, addr = recv(buf, 0, flag)
    except BlockingIOError:
        yld()
        continue
    if n == 1 and buf[0] == 0:
        break
    send(buf[:n], addr)
"""


def ping_pong(rounds: int = 20000, size: int = 80) -> dict:
    """Round trip of one raw `size`-byte datagram between two Python processes on loopback,
    both polling as the pair does (non-blocking receive, sched_yield when empty); the median
    over batches of 1000, and the ceiling it gives a 2 ms step."""
    child = subprocess.Popen([sys.executable, "-c", _ECHO], stdout=subprocess.PIPE, text=True)
    try:
        port = int(child.stdout.readline())
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        peer = ("127.0.0.1", port)
        data, buf = bytes(size), bytearray(2048)
        recv, send, yld, flag, clock = s.recvfrom_into, s.sendto, os.sched_yield, socket.MSG_DONTWAIT, time.perf_counter
        batches = []
        for b in range(rounds // 1000 + 1):
            t0 = clock()
            for _ in range(1000):
                send(data, peer)
                while True:
                    try:
                        recv(buf, 0, flag)
                        break
                    except BlockingIOError:
                        yld()
            if b:                       # the first batch warms up
                batches.append((clock() - t0) / 1000 * 1e6)
        send(b"\0", peer)
        s.close()
    finally:
        try:
            child.wait(timeout=5)
        except subprocess.TimeoutExpired:
            child.kill()
    rtt = statistics.median(batches)
    return dict(rtt_us=rtt, ceiling=PERIOD_US / rtt)


def _row(name: str, a: float | None, b: float | None = None, c: str = "") -> str:
    fa = f"{a:8.1f}" if a is not None else " " * 8
    fb = f"{b:8.1f}" if b is not None else " " * 8
    return f"  {name:34s} {fa}   {fb}   {c}"


def print_profile(flight: dict, inproc: dict, ekf_us: float | None = None, out=sys.stdout) -> None:
    """The two processes' phases per 2 ms step, beside the in-process loop's total."""
    pp = flight["plant_profile"]["per_step_us"]
    fp = flight["fc_profile"]["per_step_us"]
    step_us = PERIOD_US / flight["rtf"]
    w = out.write
    w(f"per 2 ms step, us of wall time ({flight['steps']} steps, {flight['sim_s']:.1f} s simulated; "
      f"the pair's step: {step_us:.0f} us, the in-process loop's: {inproc['step_us']:.0f} us)\n")
    w(f"  {'plant (python -m sitl)':34s} {'us':>8s}\n")
    for k in PLANT_PHASES + tuple(k for k in pp if k not in PLANT_PHASES):
        if k in pp:
            w(_row(k, pp[k]) + "\n")
    w(_row("total", sum(pp.values())) + "\n")
    w(f"  {'flight controller (flightstack)':34s} {'us':>8s}\n")
    for k in FC_PHASES + tuple(k for k in fp if k not in FC_PHASES):
        if k in fp:
            w(_row(k, fp[k]) + "\n")
    w(_row("total", sum(fp.values())) + "\n")
    plant_work = sum(v for k, v in pp.items() if k not in ("wait for the flight controller", "pacing"))
    fc_critical = sum(fp.get(k, 0.0) for k in ("decode", "estimator", "control", "encode", "send"))
    fc_after = sum(fp.get(k, 0.0) for k in ("deferred estimator", "telemetry", "GCS handling", "other"))
    handoff = pp.get("wait for the flight controller", 0.0) - fc_critical
    w("  what a step is made of:\n")
    w(f"    the plant's own work (physics, sensors, codec, syscalls)      {plant_work:7.1f} us\n")
    w(f"    the flight controller's, from datagram to answer               {fc_critical:7.1f} us\n")
    w(f"    the flight controller's after its answer (EKF horizon, telemetry, GCS, loop) {fc_after:6.1f} us "
      "(overlaps the plant's physics)\n")
    w(f"    the plant's wait less the controller's answer time: hand-offs   {handoff:7.1f} us "
      "(two wake-ups, the loopback, and any\n"
      "      telemetry the flight controller had not finished when the next step came)\n")
    if ekf_us is not None:
        w(f"    of the controller's answer time, the EKF alone (closedloop.bench_ekf)  {ekf_us:5.1f} us\n")
    w(f"    the in-process loop does the physics, sensors, EKF and control of a step in "
      f"{inproc['step_us']:.1f} us\n")
    pw = flight["plant_profile"]
    fw = flight["fc_profile"]
    d = pw.get("step_us")
    if d:
        w(f"  the steps' wall time (the plant's exchanges): median {d['p50']:.0f} us, p90 {d['p90']:.0f}, "
          f"p99 {d['p99']:.0f}, p99.9 {d['p99.9']:.0f}, longest {d['max']:.0f}; mean {d['mean']:.1f} us, of which "
          f"{d['slowest_1pct_of_mean']:.1f} us is the slowest 1 % of steps' excess\n")
    w(f"  (wrapped calls per step: plant {pw['wrapped_calls'] / max(pw['steps'], 1):.1f}, flight controller "
      f"{fw['wrapped_calls'] / max(fw['steps'], 1):.1f}; about 0.3 us each is the profiler's own cost)\n")


def main(argv=None) -> int:
    import tempfile
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        inproc = inprocess_ekf_step_us()
        flight = spiral_flight(tmp, profile=True)
        print(f"spiral at --speed max, EKF, ground station attached, profiled: {flight['rtf']:.1f}x")
        print_profile(flight, inproc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
