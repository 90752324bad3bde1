"""`scripts/bench --soak`: no decay over a long run (issue 10, point 5).

30 minutes of simulated time at --speed max with a ground station attached (a pymavlink client
in this process reading every default stream): the pair flies a square of waypoints with long
holds from --autostart, on the EKF, for the whole half hour. Every half wall second this
process samples the simulated time (the telemetry's time_boot_ms) and both processes' resident
set size (VmRSS in /proc). The figures:

- the real-time factor of the first and of the last tenth of the simulated time, and their
  ratio (the target: within 10 %);
- each process's RSS growth (target: < 10 MB each), from the end of the first tenth (start-up,
  imports and the first allocations of every code path are done by then) to the end, and from
  its first sample after the lockstep started.

It takes 1800 s / the lockstep factor of wall time: about two minutes at 15x. Printed, never
asserted.
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

from groundstation.client import Gcs
from groundstation.launcher import Sitl, SitlConfig, free_udp_port

SOAK_S = 1800.0
SAMPLE_S = 0.5


def soak_mission(duration_s: float = SOAK_S) -> str:
    """A square at 3 m, a hold at each corner, repeated until duration_s is covered (the
    battery made large enough for it: its failsafe is not what is measured)."""
    corners = [(0, 0, 3), (6, 0, 3), (6, 6, 3), (0, 6, 3)]
    hold = 50.0
    n = int(duration_s / (hold + 3.0)) + 2
    items = "\n".join(f"  - {{pos: [{corners[k % 4][0]}, {corners[k % 4][1]}, {corners[k % 4][2]}], "
                      f"hold_s: {hold:g}, accept_m: 0.3}}" for k in range(n))
    return ("# scripts/bench --soak: a square with long holds for half an hour\n"
            "name: soak\ntrajectory: waypoints\ntakeoff_alt_m: 3\n"
            "params: {BAT_CAPACITY: 100000}\n"
            f"items:\n{items}\n")


def rss_mb(pid: int) -> float | None:
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def soak(tmp: Path, duration_s: float = SOAK_S, out=sys.stdout) -> dict:
    mission = tmp / "soak.yaml"
    mission.write_text(soak_mission(duration_s))
    gcs = Gcs("udpin:127.0.0.1:0")
    cfg = SitlConfig(speed="max", gcs_port=gcs.conn.port.getsockname()[1], api_port=free_udp_port(),
                     sim_port=free_udp_port(), autostart=str(mission), fc_args=["--no-log"],
                     plant_args=["--stats", str(tmp / "soak-plant.json")])
    log = open(tmp / "soak.log", "w")
    sitl = Sitl(cfg, log=log)
    samples = []                        # (wall s, sim s, plant RSS MB, flight controller RSS MB)
    try:
        sitl.start_ready(30.0)
        plant, fc = sitl.plant.pid, sitl.fc.pid
        next_report = 0.0
        while True:
            why = sitl.died()
            if why:
                raise RuntimeError(f"the pair died during the soak: {why}")
            t = gcs.sim_time
            samples.append((time.monotonic(), t, rss_mb(plant), rss_mb(fc)))
            if t >= next_report:
                rate = ""
                if next_report > 0.0:
                    a = _at(samples, next_report - duration_s / 10.0)
                    rate = f", {(t - a[1]) / (samples[-1][0] - a[0]):.1f}x over the last tenth"
                out.write(f"  soak: t={t:7.1f} s simulated{rate}, RSS plant {samples[-1][2]:.1f} MB, flight "
                          f"controller {samples[-1][3]:.1f} MB, load average {os.getloadavg()[0]:.1f}\n")
                out.flush()
                next_report += duration_s / 10.0
            if t >= duration_s:
                break
            time.sleep(SAMPLE_S)
    finally:
        gcs.close()
        sitl.stop()
        log.close()
    return figures(samples, duration_s)


def _at(samples, sim_s: float):
    """The first sample at or after simulated time sim_s."""
    return next(s for s in samples if s[1] >= sim_s)


def figures(samples, duration_s: float) -> dict:
    tenth = duration_s / 10.0
    live = [s for s in samples if s[1] > 0.0]
    a0, a1 = live[0], _at(live, tenth)
    b0, b1 = _at(live, duration_s - tenth), live[-1]
    first = (a1[1] - a0[1]) / (a1[0] - a0[0])
    last = (b1[1] - b0[1]) / (b1[0] - b0[0])
    tenths = []
    for k in range(10):
        p, q = _at(live, k * tenth) if k else a0, (_at(live, (k + 1) * tenth) if k < 9 else b1)
        tenths.append((q[1] - p[1]) / (q[0] - p[0]))
    return dict(first_rtf=first, last_rtf=last, ratio=last / first, tenths=tenths, sim_s=b1[1], wall_s=b1[0] - a0[0],
                plant_rss_mb=(a0[2], a1[2], b1[2]), fc_rss_mb=(a0[3], a1[3], b1[3]),
                plant_growth_mb=b1[2] - a1[2], fc_growth_mb=b1[3] - a1[3],
                plant_growth_all_mb=b1[2] - a0[2], fc_growth_all_mb=b1[3] - a0[3])


def report(duration_s: float = SOAK_S, out=sys.stdout) -> dict:
    out.write(f"soak: {duration_s / 60:g} minutes simulated at --speed max, EKF, ground station attached\n")
    with tempfile.TemporaryDirectory() as d:
        f = soak(Path(d), duration_s, out)
    out.write(f"  real-time factor, first tenth {f['first_rtf']:.1f}x, last tenth {f['last_rtf']:.1f}x: "
              f"last / first = {f['ratio']:.3f} (target within 10 %); {f['sim_s']:.0f} s simulated in "
              f"{f['wall_s']:.0f} s of wall time\n")
    out.write("  every tenth: " + ", ".join(f"{x:.1f}x" for x in f["tenths"]) + "\n")
    for name, key in (("plant", "plant"), ("flight controller", "fc")):
        r0, r1, r2 = f[f"{key}_rss_mb"]
        out.write(f"  RSS {name}: {r0:.1f} MB at the start, {r1:.1f} MB after the first tenth, {r2:.1f} MB at "
                  f"the end: +{f[key + '_growth_mb']:.1f} MB after the first tenth, "
                  f"+{f[key + '_growth_all_mb']:.1f} MB in all (target < 10 MB)\n")
    return f


if __name__ == "__main__":
    report(float(sys.argv[1]) if len(sys.argv) > 1 else SOAK_S)
