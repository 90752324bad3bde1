"""scripts/bench's figures for worlds of several vehicles, printed (never asserted).

For N = 1, 2, 4 and 8 vehicles: one plant (`python -m sitl --vehicles N`) and N flight
controllers at --speed max, every vehicle flying scripts/bench's hover-and-move mission from
--autostart, measured over the first SIM_S simulated seconds (the EKF aligning on the ground,
then take-off and the first moves). Figures from the plant's --stats:

- the lockstep factor: simulated time per wall second of the whole world (its real-time factor);
- wall time per world step, and per vehicle-step (that divided by N): what one vehicle costs;
- the plant's own busy time per vehicle-step (physics, sensors, codec, its share of the I/O),
  the rest being the wait for the slowest flight controller.

Every process is a Python process of its own: on a machine with fewer cores than N + 1 they
take turns, and the factor falls about as 1/N once the cores are full.
"""
from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

from groundstation.bench import HOVER_AND_MOVE
from groundstation.client import Gcs
from groundstation.launcher import Sitl, SitlConfig, free_udp_ports

SIM_S = 20.0
COUNTS = (1, 2, 4, 8)


def world_figures(tmp: Path, n: int, sim_s: float = SIM_S) -> dict:
    """Run a world of n vehicles for sim_s simulated seconds; the plant's figures."""
    mission = tmp / "bench.yaml"
    mission.write_text(HOVER_AND_MOVE)
    stats = tmp / f"world-{n}.json"
    gcs = Gcs("udpin:127.0.0.1:0")             # vehicle 0's telemetry: the world's clock
    cfg = SitlConfig(speed="max", gcs_port=gcs.conn.port.getsockname()[1], api_port=free_udp_ports(n),
                     sim_port=free_udp_ports(n), vehicles=n, autostart=str(mission),
                     plant_args=["--stats", str(stats)])
    log = open(tmp / f"world-{n}.log", "w")
    sitl = Sitl(cfg, log=log)
    try:
        sitl.start_ready(120.0)
        t0 = time.monotonic()
        gcs.wait_for(lambda m: gcs.sim_time >= sim_s, None, timeout=60.0 + 30.0 * n * sim_s / 10.0)
        wall = time.monotonic() - t0
    finally:
        gcs.close()
        sitl.stop()
        log.close()
    s = json.loads(stats.read_text())
    period_us = s["control_period_us"]
    step_wall_us = period_us / s["real_time_factor"]
    return dict(n=n, rtf=s["real_time_factor"], step_wall_us=step_wall_us, vehicle_step_us=step_wall_us / n,
                plant_busy_vehicle_us=s["plant_busy_per_vehicle_step_us"], fc_wait_us=s["fc_wait_per_step_us"],
                retransmits=s["retransmits"], sim_s=s["sim_time_s"], wall_s=wall)


def report(counts=COUNTS, out=sys.stdout) -> list[dict]:
    rows = []
    out.write(f"worlds of several vehicles at --speed max, {SIM_S:g} simulated s each (autostart "
              "hover-and-move on every vehicle):\n")
    out.write("     N   lockstep factor   wall per world step   per vehicle-step   plant busy per "
              "vehicle-step   wait for the slowest FC per step\n")
    with tempfile.TemporaryDirectory() as d:
        for n in counts:
            r = world_figures(Path(d), n)
            rows.append(r)
            out.write(f"  {n:4d}   {r['rtf']:8.2f}x          {r['step_wall_us']:8.0f} us           "
                      f"{r['vehicle_step_us']:6.0f} us          {r['plant_busy_vehicle_us']:6.0f} us"
                      f"                  {r['fc_wait_us']:6.0f} us\n")
            out.flush()
    if rows and rows[0]["n"] == 1:
        base = rows[0]["vehicle_step_us"]
        out.write("  per vehicle-step relative to one vehicle: "
                  + ", ".join(f"N={r['n']} {r['vehicle_step_us'] / base:.2f}" for r in rows) + "\n")
    return rows


def main(argv=None) -> int:
    counts = tuple(int(a) for a in (argv if argv is not None else sys.argv[1:])) or COUNTS
    report(counts)
    return 0


if __name__ == "__main__":
    sys.exit(main())
