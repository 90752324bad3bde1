"""python -m flightstack: the flight-controller process.

One thread, one select() loop. The sim link drives the clock: every HIL_SENSOR is a tick of
simulated time, answered at once with HIL_ACTUATOR_CONTROLS; telemetry and GCS traffic are
served around it. Wall-clock time is read only here and in the link modules, for what lives at
the process edge: sim-link loss, GCS heartbeat loss, offboard setpoint loss, the heartbeat floor,
the arming grace. The parts: flightstack/simport.py (the sim link's socket), paramfile.py (the
parameter file), autostart.py (--autostart), mavlink/gcs.py (the GCS links), core.py (the tick).
"""
from __future__ import annotations

import json
import select
import signal
import sys
import time

from quadcommon.airframe import load_airframe
from quadcommon.config import ConfigError
from quadcommon.geodesy import DEFAULT_HOME, Home
from flightstack.autostart import Autostart
from flightstack.commander import WallFacts
from flightstack.control.gains import load_preset
from flightstack.core import FlightCore, ekf_params
from flightstack.estimator import make_estimator
from flightstack.events import PlantRequest
from flightstack.flightlog import FlightLogs, default_folder
from flightstack.inputs import GpsFix, TruthSample
from flightstack.mavlink.gcs import GcsServer
from flightstack.mavlink.links import LinkError
from flightstack.mavlink.simlink import DENIED_SYSTEM_ID, SensorTick, SimAck
from flightstack.paramfile import ParamFile
from flightstack.params import build_registry
from flightstack.simport import SimPort
from quadcommon.profiling import Profile

PROG = "flightstack"
EXIT_BAD_ARGS = 2
EXIT_SIM_LOST = 3
FIRST_TICK_MAX_US = 3_600_000_000   # the lockstep starts at t = 0; a first step later than this is not believed
BAD_TICK_LOG_INTERVAL_S = 5.0
SERVE_S = 0.001                     # at --speed max, the GCS side is served this often (wall time)


def log(msg: str) -> None:
    sys.stderr.write(f"{PROG}: {msg}\n")
    sys.stderr.flush()


class FlightController:
    def __init__(self, args):
        self.args = args
        af = load_airframe(args.airframe)
        gains = load_preset(args.gains or af.name)
        self.registry = build_registry(gains, args.controller)
        self.paramfile = ParamFile(self.registry, args.params)
        home = Home(*args.home) if args.home else Home(*DEFAULT_HOME)
        # The EKF's delayed-horizon work waits until the tick's answer is sent (on_tick)
        est = make_estimator(args.estimator, ekf_params(self.registry), home, af.gravity_m_s2,
                             args.truth_noise_pos, args.truth_noise_att, args.seed, defer=True)
        self.core = FlightCore(af, gains, self.registry, args.rate_hz, home, est)
        period_us = int(round(1e6 / args.rate_hz))
        if abs(period_us * args.rate_hz - 1e6) > 1e-3:
            raise ValueError(f"control rate {args.rate_hz:g} Hz must give a whole number of microseconds")
        outs = args.out or ["udpout:127.0.0.1:14550", "udpout:127.0.0.1:14540"]
        key = bytes.fromhex(args.signing_key) if args.signing_key else None
        self.system_id = args.system_id
        self.flight_logs = None if args.no_log else FlightLogs(args.log_dir or default_folder())
        self.gcs = GcsServer(self.core, outs, key, storage=self.paramfile, log=log, flight_logs=self.flight_logs,
                             log_epoch_us=int(time.time() * 1e6), system_id=self.system_id)
        self.autostart = None
        if args.autostart:
            from quadcommon.missionfile import load_mission
            self.autostart = Autostart(self.core, load_mission(args.autostart), args.autostart)
        self.sim = SimPort(args.sim, period_us, truth=est.wants_truth,
                           system_id=self.system_id)
        self.last_tick_us = -1
        self.last_act = b""
        self.arm_wall: float | None = None
        self.stop = False
        self.exit_code = 0
        self.stale_ticks = 0                # HIL_SENSORs dropped: not the step the lockstep owes us
        self._bad_tick_logged = -1e9
        self._select = select.select        # an attribute, so that --profile can time the waits
        self.profile: Profile | None = None

    # -- the sim link --------------------------------------------------------------------
    def on_values(self, values, now: float) -> None:
        core = self.core
        for v in values:
            kind = type(v)
            if kind is SensorTick:
                core.on_imu(v.imu)
                self.on_tick(v.time_us, now)
            elif kind is TruthSample:
                core.on_truth(v)
            elif kind is GpsFix:
                core.on_gps(v)
            elif kind is SimAck and v.command == 511 and v.result != 0:
                if self.sim.connected:
                    # Once the lockstep runs, the handshake is over: a refusal now is not the
                    # plant's answer to us (it never changes its mind), so it stops nothing.
                    self.sim.ignored_acks += 1
                    continue
                if v.reason == DENIED_SYSTEM_ID:
                    log(f"error: the plant refused system id {self.system_id}: another vehicle's flight "
                        "controller has it, and a ground station would merge the two (give each its own "
                        "--instance or --system-id)")
                    self.exit_code = EXIT_BAD_ARGS
                else:
                    log(f"error: the plant at udp {self.sim.plant_addr[0]}:{self.sim.plant_addr[1]} refused "
                        f"our handshake (control period {self.sim.period_us} us: it must be a whole number "
                        "of physics steps, and the same for every vehicle of the world; or the ground "
                        "truth); its log says why")
                    self.exit_code = EXIT_SIM_LOST
                self.stop = True
            elif kind is SimAck and v.command == 420 and v.result != 0:
                log("the plant refused a failure injection (see its log)")

    def on_tick(self, time_us: int, now: float) -> None:
        sim = self.sim
        if time_us == self.last_tick_us:
            sim.tick_heard(now)
            sim.send(self.last_act)         # the plant re-sent: answer again, without a new tick
            return
        if not self._next_step(time_us, now):
            return
        if not sim.connected:
            log(f"plant connected; control at {self.args.rate_hz:g} Hz")
            if self.profile is not None:
                self.profile.start()        # from the first step, as the plant counts
        sim.tick_heard(now)
        core = self.core
        fresh = core.offboard.update_fresh(now)
        # the wall-time facts feed the navigator only (core.tick makes its own when it is due)
        wall = (WallFacts(self.gcs.gcs_lost(now), 0.0 if self.arm_wall is None else now - self.arm_wall, fresh)
                if core.sched.due("navigator") else None)
        out = core.tick(time_us, wall)
        self.last_act = sim.codec.actuators(time_us, out.controls, out.armed)
        self.last_tick_us = time_us
        sim.send(self.last_act)
        # everything below happens while the plant integrates the next step
        core.after_answer()
        if self.autostart is not None:
            self.autostart.before_tick(time_us + sim.period_us)
        self.track_arming(now)
        events = self.core.take_events()
        for ev in events:
            if type(ev) is PlantRequest:
                f = ev.failure
                sim.send(sim.codec.inject_failure(int(f.unit), int(f.kind), f.instance))
        self.gcs.on_tick(now, events)

    def _next_step(self, time_us: int, now: float) -> bool:
        """Whether a HIL_SENSOR time is the step the lockstep owes us: one period after the last,
        or for the first a multiple of the period (0, unless the first was lost and re-sent
        later). Simulated time cannot jump: anything else (a forged 2^62 us, a stale step) is
        dropped and counted, so the plant re-sends the step it really is at."""
        period = self.sim.period_us
        if self.last_tick_us >= 0:
            ok = time_us == self.last_tick_us + period
        else:
            ok = 0 <= time_us <= FIRST_TICK_MAX_US and time_us % period == 0
        if not ok:
            self.stale_ticks += 1
            if now - self._bad_tick_logged >= BAD_TICK_LOG_INTERVAL_S:
                self._bad_tick_logged = now
                want = self.last_tick_us + period if self.last_tick_us >= 0 else 0
                log(f"dropped HIL_SENSOR for t={time_us} us: expected t={want} us "
                    f"({self.stale_ticks} dropped so far)")
        return ok

    def track_arming(self, now: float) -> None:
        armed = self.core.commander.armed
        if armed and self.arm_wall is None:
            self.arm_wall = now
        elif not armed:
            self.arm_wall = None

    # -- the loop ------------------------------------------------------------------------
    def run(self) -> int:
        sim = self.sim
        links = ", ".join(f"{l.url} (from port {l.sock.getsockname()[1]})" for l in self.gcs.links)
        if self.flight_logs is not None:
            log(f"flight logs in {self.flight_logs.folder}")
        who = "" if self.args.instance is None else f"instance {self.args.instance}, "
        if who or self.system_id != 1:
            log(f"{who}system id {self.system_id}")
        log(f"waiting for the plant on udp {sim.plant_addr[0]}:{sim.plant_addr[1]} "
            f"(sim link from port {sim.local_port}); GCS links: {links}")
        gcs_socks = {link.sock: link for link in self.gcs.links}
        socks = [sim.sock] + list(gcs_socks)
        if getattr(self.args, "profile", None):
            self._instrument()
        select_ = self._select
        sim_timeout = self.args.sim_timeout
        connect_timeout = self.args.connect_timeout
        started = time.monotonic()
        serve_at = 0.0                      # the wall time of the next round of the GCS side
        while not self.stop:
            now = time.monotonic()
            if now < serve_at and sim.fast:
                # At --speed max, between two ticks the next HIL_SENSOR is a few tens of
                # microseconds away: take it first, and serve the GCS links and the link timers
                # (a select() and a few checks, ~10 us) once per SERVE_S of wall time rather than
                # after every tick. Each tick's own telemetry still goes out in on_tick.
                values = sim.spin(now)
                if values is not None:
                    self.on_values(values, time.monotonic())
                    continue
            serve_at = now + SERVE_S
            if sim.hello_due(now):
                sim.hello(now)
            if not sim.connected and connect_timeout and now - started > connect_timeout:
                log(f"error: no HIL_SENSOR from the plant at udp {sim.plant_addr[0]}:{sim.plant_addr[1]} "
                    f"in {connect_timeout:g} s: it is not running, or it serves another flight controller")
                return EXIT_SIM_LOST
            if sim.lost(now, sim_timeout):
                log(f"error: sim link lost: no HIL_SENSOR for {sim_timeout:g} s "
                    f"(last at t={self.last_tick_us / 1e6:.3f} s)")
                return EXIT_SIM_LOST
            self.gcs.heartbeat_floor(now)
            spun = False
            if sim.fast:
                values = sim.spin(now)
                if values is not None:
                    self.on_values(values, time.monotonic())
                    spun = True
            timeout = 0.0 if spun or self.gcs.params.streams or self.gcs.logproto.busy else 0.1
            try:
                ready, _, _ = select_(socks, [], [], timeout)
            except InterruptedError:
                continue
            now = time.monotonic()
            for s in ready:
                if s is sim.sock:
                    for values in sim.receive():
                        self.on_values(values, time.monotonic())
                else:
                    self.gcs.poll(gcs_socks[s], now)
                    self.track_arming(now)
            if self.gcs.params.streams:
                self.gcs.flush_params(now)
            if self.gcs.logproto.busy:
                self.gcs.flush_logs(now)
            self.gcs.mission.poll(now)
        return self.exit_code

    def _instrument(self) -> None:
        """--profile FILE: shadow the loop's parts with timed wrappers (quadcommon.profiling),
        so that a run without it executes none of this. On the critical path, between the
        plant's datagram and our answer: decode, estimator, control, encode, send; after the
        answer, while the plant integrates: the deferred estimator (the EKF's horizon), telemetry
        (streams, events, parameter lists); around
        the ticks: GCS handling and waiting (polling and select)."""
        prof = self.profile = Profile(time.perf_counter)
        core, sim, gcs = self.core, self.sim, self.gcs
        prof.patch(sim.codec, "decode", "decode")
        for name in ("on_imu", "on_gps", "on_truth"):
            prof.patch(core, name, "estimator")
        prof.patch(core, "tick", "control")
        prof.patch(sim.codec, "actuators", "encode")
        prof.patch(sim, "send", "send")
        prof.patch(core, "after_answer", "deferred estimator")
        prof.patch(gcs, "on_tick", "telemetry")
        for name in ("poll", "flush_params", "flush_logs", "heartbeat_floor"):
            prof.patch(gcs, name, "GCS handling")
        prof.patch(gcs.mission, "poll", "GCS handling")
        prof.patch(sim, "spin", "wait for the plant")
        prof.patch(self, "_select", "wait for the plant")

    def write_profile(self, path: str) -> None:
        data = dict(self.profile.report(self.core.ticks), process="flightstack", sim_time_s=self.core.time_us * 1e-6)
        try:
            with open(path, "w", encoding="utf-8") as f:
                json.dump(data, f, indent=2)
                f.write("\n")
        except OSError as exc:
            log(f"error: cannot write the profile to {path}: {exc.strerror or exc}")

    def summary(self) -> str:
        c = self.core
        return (f"stopped at t={c.time_us / 1e6:.3f} s after {c.ticks} ticks; armed={c.commander.armed}; "
                f"bad frames: sim {self.sim.codec.codec.bad_frames}, gcs {self.gcs.codec.bad_frames}; "
                f"rejected: sim {self.sim.strangers + c.rejected_inputs + self.stale_ticks + self.sim.ignored_acks}, "
                f"gcs {self.gcs.rejected + self.gcs.codec.refused_signature}; "
                f"irregular ticks {c.irregular_ticks}")

    def close(self) -> None:
        self.sim.close()
        self.gcs.close()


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
        if fc.profile is not None:
            fc.write_profile(args.profile)
    log(fc.summary())
    return code
