"""The pair's own code in one process, without the sockets in between: `python -m closedloop.bench_pair`.

The plant's vehicle (`sitl.app.Vehicle`: sensors, codec, physics) and the flight controller
(`flightstack.app.FlightController`: decode, EKF, control, encode, telemetry to a sink socket)
take turns in one loop, handing each other the very bytes they would send: the datagram of
step k goes to `FlightController.on_values`, its answer into the plant's receive buffer and
`Vehicle.handle`, then the physics. The flight is the spiral from --autostart, on the EKF, as
scripts/bench's lockstep figure flies it.

So the wall time per step is what the two processes' code costs with no waiting, no wake-ups
and no loopback: against the in-process loop (closedloop.runner, which skips the codec, the
flight controller's process edge and its telemetry) it names the cost of the MAVLink edge and
the process shells; against the real pair's step, the cost of handing each step across two
processes. One core, CPU-bound: the figure is far steadier under other load than the pair's.
Printed, not asserted. `--cprofile` prints the hottest functions instead.
"""
from __future__ import annotations

import socket
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPIRAL = ROOT / "missions" / "spiral.yaml"


def build(sim_s: float = 66.0):
    import sitl.__main__ as plant_main
    from flightstack.__main__ import parse as fc_parse
    from flightstack.app import FlightController
    from sitl.app import Clock, RateLimitedLog, Vehicle

    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)      # the telemetry goes here, unread
    sink.bind(("127.0.0.1", 0))
    port = sink.getsockname()[1]
    opts = plant_main.options(plant_main.build_parser().parse_args(["--port", "0"]))
    log = RateLimitedLog(open("/dev/null", "w"))
    clock = Clock(opts.physics_hz)
    v = Vehicle(0, opts.vehicles()[0], opts, clock, log, False)
    fc = FlightController(fc_parse(["--autostart", str(SPIRAL), "--no-log", "--sim", "udp:127.0.0.1:9",
                                    "--out", f"udpout:127.0.0.1:{port}", "--out", f"udpout:127.0.0.1:{port}"]))
    return v, fc, sink


def fly(v, fc, steps: int) -> float:
    """`steps` lockstep steps; returns the wall time (s)."""
    from sitl.simlink import Hello
    period_us, substeps = 2000, 2
    v.fc_addr = fc_addr = ("127.0.0.1", 1)
    v.clock.claim(v, Hello(2000.0, 1, 1), substeps)
    v.start(period_us)
    answers: list = []
    fc.sim.send = answers.append                 # the flight controller's answer, captured
    decode, on_values, monotonic = fc.sim.codec.decode, fc.on_values, time.monotonic
    buf = v._buf
    t0 = time.perf_counter()
    for k in range(steps):
        t_us = k * period_us
        v.prepare(t_us, t_us * 1e-6)
        on_values(decode(v.datagram), monotonic())
        data = answers[-1]
        answers.clear()
        n = len(data)
        buf[:n] = data
        cmd = v.handle(n, fc_addr, t_us)
        step = v.plant.step
        for _ in range(substeps):
            step(cmd)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    steps = 33000                                # the spiral mission: about 66 s simulated
    v, fc, sink = build()
    if "--cprofile" in argv:
        import cProfile
        import pstats
        pr = cProfile.Profile()
        pr.enable()
        fly(v, fc, steps)
        pr.disable()
        pstats.Stats(pr).sort_stats("tottime").print_stats(35)
        return 0
    wall = fly(v, fc, steps)
    print(f"the pair's code in one process (spiral, EKF, telemetry to a sink): {wall / steps * 1e6:.1f} us "
          f"per 2 ms step, {steps * 0.002 / wall:.1f}x real time; armed {fc.core.commander.armed}, "
          f"t={fc.core.time_us / 1e6:.1f} s")
    sink.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
