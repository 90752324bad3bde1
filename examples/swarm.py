#!/usr/bin/env python3
"""A swarm flight with nothing but pymavlink: three vehicles take off, fly the paper's spiral
(eq. 37) in formation, each phase-shifted by a third of the pattern, and land.

    scripts/sitl-up --vehicles 3 --speed max &        # one world, three flight controllers
    python examples/swarm.py                          # or: python examples/swarm.py --launch

Each vehicle is its own PX4-style instance: system id i + 1, reached on its API port 14540 + i
(QGroundControl sees all three on 14550). The script talks to each over its own port, as a
swarm application does with PX4 SITL's `-i`:

1. wait for the vehicle's heartbeat and for "ready to arm" (SYS_STATUS PREARM_CHECK healthy);
2. set MIS_TRAJ = 2 (timed spline: the items are samples of the spiral, 0.5 s apart, flown
   through a spline with velocity and acceleration fed forward) and MIS_START_T, the same
   simulated time for all three: in one lockstep the vehicles share one clock, so the
   formation holds its phases without any synchronisation over the network;
3. upload take-off, the spiral's samples (each vehicle's shifted in phase) and a landing over
   the mission protocol (MISSION_COUNT, MISSION_REQUEST_INT -> MISSION_ITEM_INT, MISSION_ACK);
4. MAV_CMD_MISSION_START (which arms, as on PX4), then follow MISSION_ITEM_REACHED until the
   mission is complete and the vehicle has landed and disarmed.

The spiral is flown about each vehicle's own home (their homes are 5 m apart on a line east),
so the three climb side by side, each a third of the way round the pattern from the next.
Exits 0 when all three landed, 1 otherwise.
"""
from __future__ import annotations

import argparse
import math
import os
import struct
import subprocess
import sys
import threading
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

M = mavlink
SPIRAL_S = 20.0            # eq. 37 is flown for 20 s ...
SAMPLE_S = 0.5             # ... sampled every 0.5 s
TAKEOFF_M = 1.8
START_T_S = 22.0           # simulated time at which every vehicle starts its timed spiral (they are
                           # ready to arm at about 12 s and need a few seconds to climb to its start)
PATTERN_S = 2.0 * math.pi / 0.3    # eq. 37 repeats after 2 pi / 0.3 s (its slower term)
MISSION_COMPLETE = 5       # MISSION_CURRENT.mission_state


def spiral_enu(t: float, phase_s: float) -> tuple[float, float, float]:
    """Eq. 37 (ENU m) at time t, its horizontal pattern shifted by phase_s seconds."""
    tp = t + phase_s
    return (0.8 * math.cos(0.6 * tp), 0.5 * math.sin(0.3 * tp), TAKEOFF_M + 0.8 * t)


def items(phase_s: float, seconds: float = SPIRAL_S) -> list:
    """Take-off, the spiral's samples, land: MISSION_ITEM_INT fields in MAV_FRAME_LOCAL_NED
    (x north, y east, z down, metres; x and y as 1e-4 m integers)."""
    out = []
    e, n, u = spiral_enu(0.0, phase_s)
    out.append((M.MAV_CMD_NAV_TAKEOFF, 0.0, n, e, -TAKEOFF_M))
    k = 0
    while k * SAMPLE_S <= seconds + 1e-9:
        e, n, u = spiral_enu(k * SAMPLE_S, phase_s)
        hold = 2.0 if (k + 1) * SAMPLE_S > seconds + 1e-9 else SAMPLE_S
        out.append((M.MAV_CMD_NAV_WAYPOINT, hold, n, e, -u))
        k += 1
    out.append((M.MAV_CMD_NAV_LAND, 0.0, n, e, 0.0))
    return out


class Vehicle:
    """One instance of the swarm, on its own API port."""

    def __init__(self, instance: int, api_port: int, say):
        self.instance = instance
        self.system = instance + 1
        self.say = say
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{api_port}", source_system=255,
                                               source_component=190, dialect="common")

    def recv(self, types, timeout: float = 10.0, pred=lambda m: True):
        """The next message of `types` from this vehicle's system for which pred holds."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.conn.recv_match(type=types, blocking=True, timeout=0.2)
            if m is not None and m.get_srcSystem() == self.system and pred(m):
                return m
        raise TimeoutError(f"vehicle {self.instance}: no {types} within {timeout:g} s")

    def heartbeat(self) -> None:
        self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)

    def command(self, cmd: int, *params: float) -> int:
        p = list(params) + [math.nan] * (7 - len(params))
        for attempt in range(3):
            self.conn.mav.command_long_send(self.system, 1, cmd, attempt, *p)
            try:
                return self.recv("COMMAND_ACK", 2.0, lambda m: m.command == cmd).result
            except TimeoutError:
                continue
        raise TimeoutError(f"vehicle {self.instance}: no COMMAND_ACK for {cmd}")

    def set_param(self, name: str, value: float, integer: bool) -> None:
        # PX4's INT32 parameters travel byte-wise: the int's four bytes are the float's
        raw = struct.unpack("<f", struct.pack("<i", int(value)))[0] if integer else float(value)
        ptype = M.MAV_PARAM_TYPE_INT32 if integer else M.MAV_PARAM_TYPE_REAL32
        self.conn.mav.param_set_send(self.system, 1, name.encode(), raw, ptype)
        self.recv("PARAM_VALUE", 5.0, lambda m: m.param_id == name)

    def upload(self, mission: list) -> None:
        self.conn.mav.mission_count_send(self.system, 1, len(mission), M.MAV_MISSION_TYPE_MISSION)
        while True:
            m = self.recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], 5.0)
            if m.get_type() == "MISSION_ACK":
                if m.type != M.MAV_MISSION_ACCEPTED:
                    raise RuntimeError(f"vehicle {self.instance} refused the mission ({m.type})")
                return
            cmd, hold, north, east, down = mission[m.seq]
            self.conn.mav.mission_item_int_send(
                self.system, 1, m.seq, M.MAV_FRAME_LOCAL_NED, cmd, 1 if m.seq == 0 else 0, 1,
                hold, 0.0, 0.0, math.nan, int(round(north * 1e4)), int(round(east * 1e4)), down,
                M.MAV_MISSION_TYPE_MISSION)

    def fly(self, phase_s: float, seconds: float = SPIRAL_S, start_t_s: float = START_T_S) -> None:
        self.heartbeat()
        self.recv("HEARTBEAT", 30.0, lambda m: m.get_srcComponent() == 1)
        self.say(f"vehicle {self.instance} (system {self.system}) is up; waiting for it to be ready to arm")
        self.recv("SYS_STATUS", 120.0, lambda m: m.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK)
        self.set_param("MIS_TRAJ", 2, integer=True)
        self.set_param("MIS_START_T", start_t_s, integer=False)
        mission = items(phase_s, seconds)
        self.upload(mission)
        if self.command(M.MAV_CMD_MISSION_START, 0, len(mission) - 1) != M.MAV_RESULT_ACCEPTED:
            raise RuntimeError(f"vehicle {self.instance} refused to start its mission")
        self.say(f"vehicle {self.instance}: {len(mission)} items uploaded, mission started "
                 f"(phase {phase_s:.1f} s of the pattern)")
        reached = 0
        complete = False
        last_hb = time.monotonic()
        while True:
            if time.monotonic() - last_hb > 1.0:         # a ground station heartbeats at 1 Hz
                self.heartbeat()
                last_hb = time.monotonic()
            m = self.recv(["MISSION_ITEM_REACHED", "MISSION_CURRENT", "HEARTBEAT"], 120.0)
            t = m.get_type()
            if t == "MISSION_ITEM_REACHED" and m.seq >= reached:
                reached = m.seq + 1
                if m.seq in (1, len(mission) - 2):
                    self.say(f"vehicle {self.instance}: reached item {m.seq}/{len(mission) - 1}")
            elif t == "MISSION_CURRENT" and m.mission_state == MISSION_COMPLETE:
                complete = True
            elif (t == "HEARTBEAT" and complete and m.get_srcComponent() == 1
                  and not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED):
                self.say(f"vehicle {self.instance}: mission complete, landed and disarmed")
                return


def launch(n: int, speed: str, ports: list[str]):
    """scripts/sitl-up --vehicles n in the background; returns it once every vehicle is up."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    proc = subprocess.Popen([sys.executable, "-m", "groundstation.launcher", "--vehicles", str(n), "--speed", speed,
                             *ports], cwd=root, stdout=subprocess.PIPE, text=True)
    for line in proc.stdout:
        if line.strip() == "READY all":
            return proc
    raise RuntimeError("the launcher exited before the vehicles were up")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--vehicles", type=int, default=3, help="vehicles in the formation (default 3)")
    p.add_argument("--api-port", type=int, default=14540, help="instance 0's API port (default 14540)")
    p.add_argument("--seconds", type=float, default=SPIRAL_S, help="how much of the spiral to fly (default 20 s)")
    p.add_argument("--start-at", type=float, default=START_T_S,
                   help=f"simulated time at which all start the spiral (default {START_T_S:g} s)")
    p.add_argument("--launch", action="store_true", help="start scripts/sitl-up --vehicles N --speed max first")
    p.add_argument("--speed", default="max", help="with --launch (default max)")
    p.add_argument("--gcs-port", type=int, default=14550, help="with --launch (default 14550)")
    p.add_argument("--sim-port", type=int, default=4560, help="with --launch: instance 0's (default 4560)")
    args = p.parse_args(argv)
    lock = threading.Lock()

    def say(text):
        with lock:
            print(text, flush=True)
    ports = ["--gcs-port", str(args.gcs_port), "--api-port", str(args.api_port), "--sim-port", str(args.sim_port)]
    launcher = launch(args.vehicles, args.speed, ports) if args.launch else None
    try:
        swarm = [Vehicle(i, args.api_port + i, say) for i in range(args.vehicles)]
        errors = {}

        def run(v):
            try:
                v.fly(phase_s=v.instance * PATTERN_S / args.vehicles, seconds=args.seconds, start_t_s=args.start_at)
            except Exception as exc:        # noqa: BLE001 - reported below, per vehicle
                errors[v.instance] = exc
        threads = [threading.Thread(target=run, args=(v,), daemon=True) for v in swarm]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        for i, exc in sorted(errors.items()):
            print(f"vehicle {i}: {exc}", file=sys.stderr)
        if not errors:
            print(f"all {args.vehicles} vehicles flew the spiral in formation and landed")
        return 1 if errors else 0
    finally:
        if launcher is not None:
            launcher.terminate()
            launcher.wait(20)


if __name__ == "__main__":
    sys.exit(main())
