"""python -m flightstack: the flight-controller process.

One thread, one select() loop. The sim link drives the clock: every HIL_SENSOR is a tick of
simulated time, answered at once with HIL_ACTUATOR_CONTROLS; telemetry and GCS traffic are
served around it. Wall-clock time is read only here and in the link modules, for what lives at
the process edge: sim-link loss, GCS heartbeat loss, the heartbeat floor, the arming grace.
"""
from __future__ import annotations

import os
import select
import signal
import socket
import sys
import time
from pathlib import Path

from quadcommon.airframe import load_airframe
from quadcommon.config import ConfigError, load_file
from quadcommon.geodesy import DEFAULT_HOME, Home
from flightstack.commander import WallFacts
from flightstack.control.gains import load_preset
from flightstack.core import FlightCore
from flightstack.estimator import TruthEstimator
from flightstack.inputs import GpsFix, TruthSample
from flightstack.events import ACCEPTED, Event, Reply, Result, Severity
from flightstack.mavlink.gcs import GcsServer
from flightstack.mavlink.links import LinkError, parse_url
from flightstack.mavlink.simlink import SensorTick, SimAck, SimLinkCodec
from flightstack.mavlink.mission import MissionManager
from flightstack.modes import Mode
from flightstack.offboard import OffboardStore
from flightstack.params import build_registry

PROG = "flightstack"
HELLO_INTERVAL_S = 1.0
FAST_GAP_S = 0.001         # sensor datagrams closer than this: the plant runs unpaced (--speed max)
SPIN_S = 0.002             # ... then poll for the next one this long before sleeping in select()
EXIT_SIM_LOST = 3


def log(msg: str) -> None:
    sys.stderr.write(f"{PROG}: {msg}\n")
    sys.stderr.flush()


class FlightController:
    def __init__(self, args):
        self.args = args
        af = load_airframe(args.airframe)
        gains = load_preset(args.gains or af.name)
        self.registry = build_registry(gains, args.controller)
        self.params_path = Path(args.params) if args.params else None
        if self.params_path is not None and self.params_path.exists():
            self.registry.load(load_file(self.params_path))
        home = Home(*args.home) if args.home else Home(*DEFAULT_HOME)
        est = TruthEstimator(args.truth_noise_pos, args.truth_noise_att, args.seed)
        self.core = FlightCore(af, gains, self.registry, args.rate_hz, home, est)
        self.period_us = int(round(1e6 / args.rate_hz))
        if abs(self.period_us * args.rate_hz - 1e6) > 1e-3:
            raise ValueError(f"control rate {args.rate_hz:g} Hz must give a whole number of microseconds")
        outs = args.out or ["udpout:127.0.0.1:14550", "udpout:127.0.0.1:14540"]
        key = bytes.fromhex(args.signing_key) if args.signing_key else None
        self.gcs = GcsServer(self.core, outs, key)
        self.gcs.on_param_storage = self.param_storage
        self.gcs.on_param_changed = self.save_params
        self.gcs.on_rejected = self.rejected
        self._rejected_logged = 0
        self.mission = MissionManager(self.gcs)
        self.offboard = OffboardStore(self.registry)
        self.core.commander.providers[Mode.OFFBOARD] = self.offboard
        self.gcs.offboard = self.offboard
        self.autostart = Autostart(self, args.autostart) if args.autostart else None
        self.sim = SimLinkCodec()
        kind, host, port = parse_url(args.sim if args.sim.startswith("udp") else "udpout:" + args.sim)
        self.plant_addr = (socket.gethostbyname(host), port)
        self.sim_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sim_sock.bind(("127.0.0.1" if host in ("127.0.0.1", "localhost") else "0.0.0.0", 0))
        self.sim_sock.setblocking(False)
        self.connected = False
        self.last_sim_wall = 0.0
        self.last_hello = -1e9
        self.last_tick_us = -1
        self.last_act = b""
        self.arm_wall = None
        self.stop = False
        self.exit_code = 0
        self.stale_ticks = 0
        self.fast = False
        self.rejected_sim = 0

    # -- parameters on disk (the process edge does the file I/O) --------------------------
    def save_params(self) -> None:
        if self.params_path is None:
            return
        tmp = self.params_path.with_suffix(self.params_path.suffix + ".tmp")
        tmp.write_text(self.registry.to_yaml())
        os.replace(tmp, self.params_path)

    def param_storage(self, op: int) -> Reply:
        """MAV_CMD_PREFLIGHT_STORAGE param1: 0 read from file, 1 write to file, 2 defaults."""
        if op == 2:
            self.registry.reset_defaults()
            self.save_params()
            return ACCEPTED
        if self.params_path is None:
            return Reply(Result.FAILED, "No parameter file: start the flight controller with --params FILE")
        try:
            if op == 1:
                self.save_params()
            elif op == 0:
                if self.params_path.exists():
                    self.registry.load(load_file(self.params_path))
            else:
                return Reply(Result.DENIED, f"Preflight storage: unknown param1 {op}")
        except (OSError, ConfigError) as exc:
            return Reply(Result.FAILED, f"Parameter storage failed: {exc}")
        return ACCEPTED

    def rejected(self, msg_type: str, exc: Exception) -> None:
        """A GCS message we could not act on: one log line each, for the first few."""
        self._rejected_logged += 1
        if self._rejected_logged <= 20:
            log(f"rejected {msg_type}: {type(exc).__name__}: {exc}")

    # -- the sim link --------------------------------------------------------------------
    def hello(self, now: float) -> None:
        self.last_hello = now
        try:
            self.sim_sock.sendto(self.sim.hello(self.period_us), self.plant_addr)
        except OSError:
            pass        # the plant is not up yet; try again in a second

    def on_sim(self, now: float) -> None:
        while True:
            try:
                data, addr = self.sim_sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except ConnectionRefusedError:
                continue      # ICMP from a hello sent before the plant was up
            self._datagram(data, addr, now)

    def _datagram(self, data: bytes, addr, now: float) -> None:
        if addr != self.plant_addr:
            self.rejected_sim += 1
            return
        for v in self.sim.decode(data):
            if isinstance(v, SensorTick):
                self.on_tick(v.time_us, now)
            elif isinstance(v, TruthSample):
                self.core.on_truth(v)
            elif isinstance(v, GpsFix):
                self.core.on_gps(v)
            elif isinstance(v, SimAck) and v.command == 511 and v.result != 0:
                log(f"error: the plant refused a control period of {self.period_us} us "
                    "(it must be a whole number of physics steps)")
                self.exit_code = EXIT_SIM_LOST
                self.stop = True

    def on_tick(self, time_us: int, now: float) -> None:
        if not self.connected:
            self.connected = True
            log(f"plant connected; control at {self.args.rate_hz:g} Hz")
        self.fast = now - self.last_sim_wall < FAST_GAP_S
        self.last_sim_wall = now
        if time_us == self.last_tick_us:
            self.sim_sock.sendto(self.last_act, self.plant_addr)    # the plant re-sent: answer again
            return
        if time_us < self.last_tick_us:
            self.stale_ticks += 1
            return
        self.core.wall = WallFacts(self.gcs.gcs_lost(now),
                                   0.0 if self.arm_wall is None else now - self.arm_wall)
        if self.autostart is not None:
            self.autostart.before_tick(time_us)
        out = self.core.tick(time_us)
        self.last_act = self.sim.actuators(time_us, out.controls, out.armed)
        self.last_tick_us = time_us
        self.sim_sock.sendto(self.last_act, self.plant_addr)
        # everything below happens while the plant integrates the next step
        self.track_arming(now)
        self.mission.after_tick()
        self.gcs.on_tick(now)

    def track_arming(self, now: float) -> None:
        armed = self.core.commander.armed
        if armed and self.arm_wall is None:
            self.arm_wall = now
        elif not armed:
            self.arm_wall = None

    # -- the loop ------------------------------------------------------------------------
    def run(self) -> int:
        links = ", ".join(f"{l.url} (from port {l.sock.getsockname()[1]})" for l in self.gcs.links)
        log(f"waiting for the plant on udp {self.plant_addr[0]}:{self.plant_addr[1]} "
            f"(sim link from port {self.sim_sock.getsockname()[1]}); GCS links: {links}")
        gcs_socks = {link.sock: link for link in self.gcs.links}
        socks = [self.sim_sock] + list(gcs_socks)
        sim_timeout = self.args.sim_timeout
        while not self.stop:
            now = time.monotonic()
            if not self.connected and now - self.last_hello >= HELLO_INTERVAL_S:
                self.hello(now)
            if self.connected and now - self.last_sim_wall > sim_timeout:
                log(f"error: sim link lost: no HIL_SENSOR for {sim_timeout:g} s "
                    f"(last at t={self.last_tick_us / 1e6:.3f} s)")
                return EXIT_SIM_LOST
            self.gcs.heartbeat_floor(now)
            spun = self.fast and self.spin(now)
            timeout = 0.0 if spun or self.gcs.params.streams else 0.1
            try:
                ready, _, _ = select.select(socks, [], [], timeout)
            except InterruptedError:
                continue
            now = time.monotonic()
            for s in ready:
                if s is self.sim_sock:
                    self.on_sim(now)
                else:
                    self.gcs.poll(gcs_socks[s], now)
                    self.track_arming(now)
            if self.gcs.params.streams:
                self.gcs.flush_params(now)
            self.mission.poll(now)
            self.offboard_watch(now)
        return self.exit_code

    def spin(self, now: float) -> bool:
        """At --speed max, poll the sim socket (yielding the CPU between polls) instead of going
        to sleep: the plant answers within microseconds, and waking a sleeping process costs
        more than that on these machines. Returns True if a datagram was handled."""
        sock = self.sim_sock
        end = now + SPIN_S
        while True:
            try:
                data, addr = sock.recvfrom(65535)
            except BlockingIOError:
                if time.monotonic() > end:
                    self.fast = False
                    return False
                os.sched_yield()
                continue
            except ConnectionRefusedError:
                continue
            self._datagram(data, addr, time.monotonic())
            return True

    def offboard_watch(self, now: float) -> None:
        """Offboard freshness is measured here, in wall time; losing the stream means hold."""
        fresh = self.offboard.update_fresh(now)
        cmd = self.core.commander
        if not fresh and cmd.mode == Mode.OFFBOARD and cmd.armed and self.core.state is not None:
            loss = self.registry.get("COM_OF_LOSS_T")
            cmd.say(f"Failsafe: offboard setpoints lost for {loss:g} s, holding", Severity.CRITICAL)
            cmd.set_mode(self.core.time_us * 1e-6, self.core.state, Mode.HOLD)

    def summary(self) -> str:
        c = self.core
        return (f"stopped at t={c.time_us / 1e6:.3f} s after {c.ticks} ticks; armed={c.commander.armed}; "
                f"bad frames: sim {self.sim.codec.bad_frames}, gcs {self.gcs.codec.bad_frames}; "
                f"rejected: sim {self.rejected_sim + c.rejected_inputs}, gcs {self.gcs.rejected}")

    def close(self) -> None:
        self.sim_sock.close()
        self.gcs.close()


class Autostart:
    """--autostart MISSION: load a mission file at start, then arm and fly it with no ground
    station, at a fixed simulated time, so CI flights are the same every run."""
    START_T_S = 1.0

    def __init__(self, fc: "FlightController", path: str):
        from quadcommon.missionfile import load_mission
        self.fc = fc
        self.plan = load_mission(path)
        reg = fc.registry
        for name, value in self.plan.params.items():
            why = reg.set(name, value)
            if why:
                raise ConfigError(f"{path}: params: {why}")
        reg.set("MIS_TRAJ", self.plan.mis_traj)
        self.started = False
        self.loaded = False
        self.path = path

    def before_tick(self, time_us: int) -> None:
        if self.started:
            return
        core = self.fc.core
        if not self.loaded:
            self.fc.mission._commit(tuple(self.plan.items))
            self.loaded = True
            log(f"autostart: {len(self.plan.items)} items from {self.path}; arming at t={self.START_T_S:g} s")
        if time_us * 1e-6 < self.START_T_S or not core.readiness().gps_fix:
            return
        self.started = True
        r = self.fc.mission.start(0.0)
        if not r.ok:
            log(f"autostart: mission start refused: {r.reason}")
            core.events.append(Event(Severity.CRITICAL, f"Autostart failed: {r.reason}"))


def main(args) -> int:
    try:
        fc = FlightController(args)
    except (ConfigError, LinkError, ValueError, OSError) as exc:
        log(f"error: {exc}")
        return 2

    def _stop(signum, frame):
        fc.stop = True

    signal.signal(signal.SIGTERM, _stop)
    signal.signal(signal.SIGINT, _stop)
    try:
        code = fc.run()
    finally:
        fc.close()
    log(fc.summary())
    return code
