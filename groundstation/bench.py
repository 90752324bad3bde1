"""scripts/bench: speed figures, printed (never asserted: they depend on the machine).

In process: control step cost per cascade, plant step cost, real-time factor of the spiral,
the EKF's cost per control tick, and the in-process spiral with the sensors and the EKF.
End to end over UDP and MAVLink (groundstation/bench_profile.py): the lockstep factor of the
spiral mission with the EKF in the loop and a ground station attached, its share of the
in-process loop with the EKF, and a bare ping-pong ceiling measured in the same run; pacing
lateness at --speed 1, the time to upload a 500-item mission, and the wall time of `scripts/fly
missions/spiral.yaml --launch --speed max`. Then worlds of 1, 2, 4 and 8 vehicles
(groundstation/bench_multi.py): the lockstep factor and the cost of one vehicle-step, so that
the scaling shows.
Sweeps (closedloop/bench_sweep.py; alone with --sweep): runs per core-hour in process, the pool's
and Ray's overhead per run against a bare serial loop, the wall time of sweeps/robustness.yaml.
A summary against issue 10's targets closes the run.

`--profile` flies the spiral with both processes profiled and prints where each step's time
goes; `--soak` runs the 30-minute soak (groundstation/bench_soak.py, a few minutes).
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from closedloop import bench as inprocess
from quadcommon.cli import Parser
from groundstation.client import Gcs
from groundstation.launcher import Sitl, SitlConfig, free_udp_port
from groundstation.missionclient import upload
from quadcommon import mission as mi

ROOT = Path(__file__).resolve().parents[1]
HOVER_AND_MOVE = """# scripts/bench's flight: 20 s of hover and moves
name: bench
trajectory: waypoints
takeoff_alt_m: 2
items:
  - {pos: [0, 0, 2], hold_s: 3}
  - {pos: [5, 0, 2], hold_s: 3, accept_m: 0.3}
  - {pos: [5, 5, 3], hold_s: 3, accept_m: 0.3}
  - {pos: [0, 0, 2], hold_s: 2, accept_m: 0.3}
"""


def _pair(tmp: Path, speed: str, **kw):
    gcs = Gcs("udpin:127.0.0.1:0")
    stats = tmp / f"plant-{speed}.json"
    cfg = SitlConfig(speed=speed, gcs_port=gcs.conn.port.getsockname()[1], api_port=free_udp_port(),
                     sim_port=free_udp_port(), plant_args=["--stats", str(stats)], **kw)
    log = open(tmp / f"sitl-{speed}.log", "w")
    sitl = Sitl(cfg, log=log)
    try:
        sitl.start_ready(30.0)
        gcs.wait_heartbeat(10.0)
    except BaseException:
        gcs.close()
        sitl.stop()     # a pair that did not come up must not outlive the benchmark
        raise
    return sitl, gcs, stats


def pacing_at_speed_1(tmp: Path, seconds: float = 8.0) -> dict:
    sitl, gcs, stats = _pair(tmp, "1")
    try:
        gcs.arm()
        gcs.takeoff()
        time.sleep(seconds)
    finally:
        gcs.close()
        sitl.stop()
    s = json.loads(stats.read_text())
    return dict(p50_ms=s["lateness_p50_ms"], p99_ms=s["lateness_p99_ms"], missed=s["missed_fraction"],
                rtf=s["real_time_factor"], slips=s["slips"])


def bare_sleep_loop(seconds: float = 4.0, period_s: float = 0.002) -> dict:
    """The machine's own pacing floor: a loop that only waits in select() for 2 ms deadlines,
    with no simulation and no link. The --speed 1 figures cannot be better than this."""
    import select
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    n = int(seconds / period_s)
    late = []
    w0 = time.monotonic()
    for k in range(n):
        deadline = w0 + k * period_s
        while True:
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                break
            select.select([s], [], [], remaining)
        late.append(time.monotonic() - deadline)
    s.close()
    late.sort()
    return dict(p50_ms=late[n // 2] * 1e3, p99_ms=late[int(n * 0.99)] * 1e3,
                missed=sum(x > period_s for x in late) / n)


def upload_500(tmp: Path) -> float:
    sitl, gcs, _ = _pair(tmp, "max")
    items = [mi.MissionItem(mi.NAV_WAYPOINT, mi.FRAME_LOCAL_NED, 0.1, 0.5, 0.0, math.nan, float(k % 20),
                            float(k // 20), -5.0) for k in range(500)]
    try:
        t0 = time.perf_counter()
        upload(gcs, items)
        return time.perf_counter() - t0
    finally:
        gcs.close()
        sitl.stop()


def fly_spiral_wall(tmp: Path) -> float:
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "groundstation.fly", "missions/spiral.yaml", "--launch", "--speed",
                        "max", "--quiet", "--no-plots", "--out", str(tmp / "fly")], cwd=ROOT,
                       capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"scripts/fly failed: {r.stderr.strip()}")
    return wall


def build_parser() -> Parser:
    p = Parser(prog="scripts/bench", description="Print speed figures: in process, then end to end over "
               "UDP and MAVLink with the two real processes (about a minute). Nothing is asserted.")
    p.add_argument("--in-process", action="store_true",
                   help="only the in-process figures (a few seconds; no processes started)")
    p.add_argument("--sweep", action="store_true",
                   help="only the sweep figures (closedloop/bench_sweep.py: runs per core-hour, the pool's and "
                        "Ray's overhead per run, the robustness study's wall time; under a minute)")
    p.add_argument("--robustness", action="store_true",
                   help="the sweep figures, and fly sweeps/robustness.yaml for its wall time (implies --sweep; "
                        "tens of minutes)")
    p.add_argument("--lossy", action="store_true",
                   help="instead: mission uploads of 10, 100 and 500 items through 10, 20 and 40 %% loss, "
                        "3 of each (groundstation/bench_lossy.py; about 20 minutes)")
    p.add_argument("--fuzz", action="store_true",
                   help="instead: the large fuzz campaign, 200,000 hostile frames against a running pair "
                        "(groundstation/fuzz.py; about a minute)")
    p.add_argument("--vehicles", action="store_true",
                   help="only the figures of worlds of 1, 2, 4 and 8 vehicles (a few minutes)")
    p.add_argument("--profile", action="store_true",
                   help="instead: fly the spiral with both processes profiled and print where each 2 ms "
                        "step's time goes, beside the in-process loop (groundstation/bench_profile.py; "
                        "under a minute)")
    p.add_argument("--soak", action="store_true",
                   help="instead: 30 minutes simulated at --speed max with a ground station attached; the "
                        "real-time factor of the first and last tenth and both processes' RSS growth "
                        "(groundstation/bench_soak.py; 1800 s / the lockstep factor of wall time)")
    p.add_argument("--no-vehicles", action="store_true",
                   help="leave out the worlds of several vehicles (they take a few minutes)")
    return p


def fuzz_campaign(tmp: Path, frames: int = 200_000, seed: int = 1) -> dict:
    """The large campaign: frames of every message type with hostile values, then the checks of
    tests/test_fuzz.py (alive, heartbeating, never armed)."""
    from groundstation import fuzz
    sitl, gcs, _ = _pair(tmp, "max")
    try:
        grams, n = fuzz.build(seed, frames)
        stats = fuzz.campaign(("127.0.0.1", _gcs_port(tmp, "max", 1)), grams)
        alive = sitl.died() is None
        t = gcs.sim_time
        gcs.wait_for(lambda m: gcs.sim_time > t + 1.0, "HEARTBEAT", timeout=10)
        return dict(frames=n, wall_s=stats["wall_s"], alive=alive, armed=gcs.armed)
    finally:
        gcs.close()
        sitl.stop()


def _gcs_port(tmp: Path, speed: str, index: int) -> int:
    """The port the flight controller's GCS link `index` sends from (from its start-up line)."""
    import re
    text = (tmp / f"sitl-{speed}.log").read_text()
    return int(re.findall(r"\(from port (\d+)\)", text)[index])


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.lossy:
        from groundstation import bench_lossy
        return bench_lossy.main([])
    if args.fuzz:
        with tempfile.TemporaryDirectory() as d:
            f = fuzz_campaign(Path(d))
        print(f"fuzz campaign: {f['frames']} hostile frames in {f['wall_s']:.1f} s; pair alive: {f['alive']}, "
              f"armed: {f['armed']}")
        return 0 if f["alive"] and not f["armed"] else 1
    if args.vehicles:
        from groundstation import bench_multi
        bench_multi.report()
        return 0
    from closedloop import bench_sweep
    if args.sweep or args.robustness:
        bench_sweep.report(args.robustness)
        return 0
    from groundstation import bench_profile as bp
    if args.soak:
        from groundstation import bench_soak
        bench_soak.report()
        return 0
    if args.profile:
        with tempfile.TemporaryDirectory() as d:
            inproc = bp.inprocess_ekf_step_us()
            ping = bp.ping_pong()
            flight = bp.spiral_flight(Path(d), profile=True)
        print(f"spiral mission at --speed max, EKF, ground station attached, both processes profiled: "
              f"{flight['rtf']:.1f}x real time (the profile costs a little; ping-pong ceiling "
              f"{ping['ceiling']:.0f}x, round trip {ping['rtt_us']:.1f} us)")
        bp.print_profile(flight, inproc)
        return 0
    out = inprocess.report()
    from closedloop import bench_ekf
    ekf = bench_ekf.main()
    inproc = bp.inprocess_ekf_step_us()
    print(f"  in-process spiral with the px4-gz sensors and the EKF: {inproc['step_us']:.1f} us per 2 ms step, "
          f"{inproc['rtf']:.1f}x real time")
    if args.in_process:
        return 0
    bench_sweep.report()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        print("end to end: two processes, MAVLink over UDP on loopback, lockstep")
        ping = bp.ping_pong()
        print(f"  bare ping-pong, raw datagrams between two Python processes polling as the pair does: round "
              f"trip {ping['rtt_us']:.1f} us, a ceiling of {ping['ceiling']:.0f}x with zero compute")
        ls = bp.spiral_flight(tmp)
        ratio = ls["rtf"] / inproc["rtf"]
        print(f"  spiral mission from autostart, EKF, ground station attached ({ls['flight_s']:.1f} s simulated) at "
              f"--speed max: {ls['rtf']:.1f}x real time ({ratio * 100:.0f} % of the in-process loop with the EKF); "
              f"per 2 ms step the plant is busy {ls['plant_busy_us']:.0f} us and waits {ls['fc_wait_us']:.0f} us "
              "for the flight controller")
        pc = pacing_at_speed_1(tmp)
        print(f"  --speed 1: control-tick lateness p50 {pc['p50_ms']:.3f} ms, p99 {pc['p99_ms']:.3f} ms, "
              f"missed {pc['missed'] * 100:.2f} % of ticks (later than one period), {pc['slips']} re-anchors, "
              f"{pc['rtf']:.3f}x real time")
        base = bare_sleep_loop()
        print(f"  (this machine's floor: a bare select() loop on 2 ms deadlines, no simulation: p50 "
              f"{base['p50_ms']:.3f} ms, p99 {base['p99_ms']:.3f} ms, missed {base['missed'] * 100:.2f} %)")
        up = upload_500(tmp)
        print(f"  mission upload, 500 items over loopback: {up:.2f} s")
        fw = fly_spiral_wall(tmp)
        print(f"  scripts/fly missions/spiral.yaml --launch --speed max (--quiet --no-plots): {fw:.1f} s wall, "
              "start to exit")
    if not args.no_vehicles:
        from groundstation import bench_multi
        bench_multi.report()
    load = os.getloadavg()
    print(f"summary (issue 10's targets; load average {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} on "
          f"{os.cpu_count()} cores):")
    rows = [("lockstep factor, spiral, EKF, ground station attached", f"{ls['rtf']:.1f}x", ">= 20x (goal 30x)"),
            ("... as a share of the in-process loop with the EKF", f"{ratio * 100:.0f} %", ">= 40 %"),
            ("ping-pong ceiling (raw datagrams), same run", f"{ping['ceiling']:.0f}x", "reference"),
            ("EKF per control tick, all fusion amortised", f"{ekf['ekf_all_fusion_us']:.1f} us", "<= 30 us"),
            ("soak: first and last tenth, RSS growth", "scripts/bench --soak", "within 10 %, < 10 MB"),
            ("scripts/fly missions/spiral.yaml --launch --speed max", f"{fw:.1f} s", "<= 4 s")]
    for name, got, target in rows:
        print(f"  {name:58s} {got:>22s}   {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
