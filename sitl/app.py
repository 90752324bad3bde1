"""The plant process (`python -m sitl`): the simulated vehicle behind the sim link of
docs/sim-link.md, in lockstep with one flight controller over UDP on loopback.

    wait for the handshake -> loop { build step k's datagram; wait for its wall-clock deadline;
    send it; wait for HIL_ACTUATOR_CONTROLS(t_k) (re-sending every 0.25 s); step the physics }

This is a process edge: it turns every problem into a counted drop, a rate-limited log line or
an exit code with a one-line reason. The physics (`sitl.plant`), the sensors (`sitl.sensors`),
the codec (`sitl.simlink`) and the pacing (`sitl.pacing`) stay free of it. Besides the pacer, only
the link timers here (re-send, flight-controller loss) read the wall clock.

The flight controller is the first sender of an acceptable handshake (a refused one does not
claim the plant); from then on everything from any other address is dropped. The claim is a
lease until the lockstep runs: a claimant that does not answer step 0 within --fc-timeout loses
it, and the plant waits for a handshake again instead of exiting, so a stranger's handshake
that arrives first cannot stop the plant or lock the real flight controller out. Once step 0 is
answered the peers are fixed for good. At --speed max the
plant polls for each answer for up to SPIN_S, yielding the CPU between polls, instead of going to
sleep: on this class of machine waking a sleeping process costs more than the flight controller
needs to answer (measured: 30 to 40 % more simulated time per wall second).

Exit codes: 0 stopped by SIGINT/SIGTERM, 1 cannot open the socket, 3 flight controller lost,
4 the simulation failed (non-finite state, divergence, over-spin).
"""
from __future__ import annotations

import json
import math
import os
import signal
import socket
import struct
import sys
import time
from dataclasses import dataclass
from typing import TextIO

from quadcommon.airframe import Airframe
from quadcommon.geodesy import DEFAULT_HOME, Home
from sitl.disturbances import Disturbance
from sitl.pacing import Pacer
from sitl.plant import Plant, Status
from sitl.sensor_profile import SensorProfile, load_profile
from sitl.sensors import Sensors
from quadcommon import failures as fl
from sitl.simlink import (CMD_INJECT_FAILURE, CMD_SET_MESSAGE_INTERVAL, INVALID, RESULT_ACCEPTED,
                          RESULT_DENIED, RESULT_UNSUPPORTED, UNDECODABLE, UNEXPECTED, Actuators,
                          Decoder, Encoder, Hello, InjectFailure, Rejected, TruthRequest)

EXIT_STOPPED = 0
EXIT_SOCKET = 1
EXIT_FC_LOST = 3
EXIT_SIM_FAILED = 4

RETRANSMIT_S = 0.25            # wall time without the matching actuator message before a re-send
WAIT_TICK_S = 0.02             # the link timers' resolution while waiting for the flight controller
SPIN_S = 0.002                 # at --speed max, poll this long for an answer before sleeping
LOG_INTERVAL_S = 5.0           # at most one log line per kind in this much wall time
MAX_PERIOD_US = 1_000_000      # a control period above 1 s is certainly a mistake
RECV_BUFFER_BYTES = 65536      # a UDP datagram's maximum
ZERO_MOTORS = (0.0, 0.0, 0.0, 0.0)
_DONTWAIT = socket.MSG_DONTWAIT
_SIGNALS = (signal.SIGINT, signal.SIGTERM)

STALE = "stale"                # an actuator message for another step than the one outstanding
STRANGER = "stranger"          # anything from an address other than the flight controller's
DROP_KINDS = (STRANGER, UNDECODABLE, UNEXPECTED, STALE)

STATUS_TEXT = {
    Status.NAN_VALUE: "a state became non-finite",
    Status.DIVERGED: "the vehicle left the +-10 km box",
    Status.OVER_SPIN: "a body rate exceeded 200 rad/s",
}


@dataclass(frozen=True)
class Options:
    """Everything the plant process needs, already parsed and checked (see sitl.__main__)."""
    airframe: Airframe
    disturbance: Disturbance
    seed: int = 0
    port: int = 4560
    physics_hz: float = 1000.0
    speed: float | None = 1.0          # simulated s per wall s; None = as fast as possible
    home: Home = Home(*DEFAULT_HOME)
    gps_warmup_s: float = 0.0
    sensors: SensorProfile = load_profile("px4-gz")
    fc_timeout_s: float = 5.0
    stats_path: str | None = None
    host: str = "127.0.0.1"
    truth_out: tuple[tuple[str, int], ...] = ()      # observers of the ground truth (udp)
    truth_hz: float = 50.0
    failures: tuple[fl.Scheduled, ...] = ()          # failures to inject at simulated times


class _Stop(Exception):
    """Raised from the signal handler so that a blocking wait (select, recv) ends at once."""


class _FcLost(Exception):
    pass


class _ClaimLapsed(Exception):
    """The address that handshook did not answer step 0 in time: it was not a flight controller."""


class RateLimitedLog:
    """One-line messages on a stream, at most one per kind per interval (wall time); the next
    line of a kind says how many were held back."""

    def __init__(self, stream: TextIO, interval_s: float = LOG_INTERVAL_S, clock=time.monotonic):
        self.stream = stream
        self.interval_s = interval_s
        self.clock = clock
        self._last: dict[str, float] = {}
        self._held: dict[str, int] = {}

    def line(self, text: str) -> None:
        try:
            self.stream.write(f"sitl: {text}\n")
            self.stream.flush()
        except (OSError, ValueError):   # a closed stderr must not stop the simulation
            pass

    def limited(self, kind: str, text: str) -> None:
        now = self.clock()
        last = self._last.get(kind)
        if last is not None and now - last < self.interval_s:
            self._held[kind] = self._held.get(kind, 0) + 1
            return
        held = self._held.pop(kind, 0)
        self._last[kind] = now
        self.line(text + (f" ({held} more like it not shown)" if held else ""))


def check_period(period_us: float, physics_hz: float) -> tuple[int, str | None]:
    """(physics steps per control period, None) if the period is acceptable, else (0, why)."""
    if not math.isfinite(period_us) or period_us <= 0.0 or period_us != int(period_us):
        return 0, f"control period {period_us!r} us is not a positive whole number of microseconds"
    if period_us > MAX_PERIOD_US:
        return 0, f"control period {period_us:.0f} us is longer than {MAX_PERIOD_US} us"
    n = period_us * physics_hz / 1e6
    steps = round(n)
    if steps < 1 or abs(n - steps) > 1e-9 * steps:
        return 0, (f"control period {period_us:.0f} us is not a positive multiple of the "
                   f"{1e6 / physics_hz:g} us physics step")
    return steps, None


def _addr(a) -> str:
    return f"{a[0]}:{a[1]}"


class PlantProcess:
    """The process's state: socket, plant, codec, pacer, counters."""

    def __init__(self, opts: Options, err: TextIO = sys.stderr):
        self.opts = opts
        self.log = RateLimitedLog(err)
        self.plant = Plant(opts.airframe, opts.disturbance, opts.physics_hz, ground=True)
        self.sensors: Sensors | None = None   # built at the handshake, which sets the IMU period
        self.encoder = Encoder()
        self.decoder = Decoder()
        self.dropped = {k: 0 for k in DROP_KINDS}
        self.rejected = {INVALID: 0, "hello": 0}
        self.lapsed_claims = 0              # handshakes whose sender never answered step 0
        self.retransmits = 0
        self.fc_wait_s = 0.0                # wall time spent waiting for actuator messages
        self.spin_s = SPIN_S if opts.speed is None else 0.0
        self.steps = 0                      # control steps completed (actuators applied)
        self.period_us = 0
        self.substeps = 0
        self.fc_addr = None
        self.truth_to_fc = False            # the flight controller flies on ground truth
        self.failures = fl.Schedule(opts.failures)
        self.pacer: Pacer | None = None
        self.sock: socket.socket | None = None
        self._buf = bytearray(RECV_BUFFER_BYTES)
        self._view = memoryview(self._buf)
        self._wall0 = time.monotonic()
        self._cpu0 = time.process_time()

    # -- the process ------------------------------------------------------------------------
    def run(self) -> int:
        previous = {s: signal.signal(s, self._on_signal) for s in _SIGNALS}
        code, reason = EXIT_STOPPED, "stopped"
        try:
            code, reason = self._run()
        except _Stop as stop:     # wherever the signal came, even mid-write of a log line
            self._ignore_signals()
            code, reason = EXIT_STOPPED, f"stopped by {stop}"
            self.log.line(self._summary(reason))
        finally:
            # A second signal while shutting down must not cut the stats file short.
            self._ignore_signals()
            if self.sock is not None:
                self.sock.close()
                if self.opts.stats_path:
                    self._write_stats(code, reason)
            for s, h in previous.items():
                signal.signal(s, h)
        return code

    def _run(self) -> tuple[int, str]:
        try:
            self.sock = self._open()
        except OSError as exc:
            self._ignore_signals()
            self.log.line(f"error: cannot open udp {self.opts.host}:{self.opts.port}: "
                          f"{exc.strerror or exc}")
            return EXIT_SOCKET, "cannot open the socket"
        host, port = self.sock.getsockname()[:2]
        self.log.line(f"waiting for the flight controller on udp {host}:{port}")
        try:
            self._await_handshake()
            return self._lockstep()
        except _FcLost as lost:
            self._ignore_signals()   # the reason is known: a signal now must not replace it
            self.log.line(f"error: flight controller lost: no HIL_ACTUATOR_CONTROLS for "
                          f"t={lost.args[0] / 1e6:.3f} s in {self.opts.fc_timeout_s} s")
            return EXIT_FC_LOST, "flight controller lost"

    def _on_signal(self, signum, frame):
        raise _Stop(signal.Signals(signum).name)

    @staticmethod
    def _ignore_signals() -> None:
        for s in _SIGNALS:
            signal.signal(s, signal.SIG_IGN)

    def _open(self) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.opts.host, self.opts.port))
            # A blocking receive gives up after WAIT_TICK_S, so waiting for the flight controller
            # is one system call per datagram (not a select() and a recv()) and the link timers
            # still get to run while it is silent.
            sec = int(WAIT_TICK_S)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO,
                            struct.pack("ll", sec, int((WAIT_TICK_S - sec) * 1e6)))
        except OSError:
            sock.close()
            raise
        return sock

    # -- handshake ---------------------------------------------------------------------------
    def _await_handshake(self) -> None:
        view = self._view
        while self.fc_addr is None:
            n, addr = self._recv()
            if n < 0:
                continue
            for item in self.decoder.decode(view[:n]):
                if type(item) is Hello and self.fc_addr is None:
                    self._hello(item, addr)
                elif type(item) is TruthRequest and addr == self.fc_addr:
                    self._truth_request(item, addr)
                elif type(item) is Actuators:
                    self._drop(STALE, f"dropped HIL_ACTUATOR_CONTROLS t={item.time_usec} us from "
                                      f"{_addr(addr)}: no flight controller has connected yet")
                elif type(item) is Rejected:
                    self._rejected(item, addr)

    def _lapse(self) -> None:
        """The claimant did not answer step 0: forget it and wait for a handshake again."""
        self.lapsed_claims += 1
        self.log.limited("lapsed", f"the flight controller at {_addr(self.fc_addr)} did not answer step 0 "
                                   f"in {self.opts.fc_timeout_s:g} s; waiting for a handshake again")
        self.fc_addr = None
        self.period_us = self.substeps = 0

    def _hello(self, hello: Hello, addr) -> None:
        """Answer a handshake; before the lockstep starts an acceptable one makes `addr` the
        flight controller."""
        steps, why = check_period(hello.period_us, self.opts.physics_hz)
        if why is None and self.fc_addr is not None and int(hello.period_us) != self.period_us:
            why = f"the control period is already {self.period_us} us"
        result = RESULT_DENIED if why else RESULT_ACCEPTED
        self._send(self.encoder.command_ack(CMD_SET_MESSAGE_INTERVAL, result, hello.system_id,
                                            hello.component_id), addr)
        if why:
            self.rejected["hello"] += 1
            self.log.limited("hello", f"refused the flight controller at {_addr(addr)}: {why}")
            return
        if self.fc_addr is None:
            self.fc_addr = addr
            self.period_us = int(hello.period_us)
            self.substeps = steps
            if self.lapsed_claims == 0:
                self.log.line(f"flight controller at {_addr(addr)}, control period {self.period_us} us")
            else:
                self.log.limited("claim", f"flight controller at {_addr(addr)}, control period "
                                          f"{self.period_us} us")

    def _truth_request(self, req: TruthRequest, addr) -> None:
        """The flight controller's `truth` estimator asks for ground truth in every step."""
        ok = req.interval_us <= 0.0 or req.interval_us == self.period_us
        self._send(self.encoder.command_ack(CMD_SET_MESSAGE_INTERVAL, RESULT_ACCEPTED if ok else RESULT_DENIED,
                                            req.system_id, req.component_id), addr)
        if ok:
            self.truth_to_fc = req.interval_us > 0.0

    def _inject(self, f: fl.Failure) -> str | None:
        """Apply a failure where a real one happens (the sensors, the motors); returns why it
        cannot be, or None."""
        why = fl.check(f.unit, f.kind, f.instance)
        if why is None and f.unit not in fl.PLANT_UNITS:
            why = f"the {fl.Unit(f.unit).name.lower()} is simulated by the flight controller"
        if why:
            return why
        if f.unit is fl.Unit.MOTOR:
            self.plant.motors.working[f.instance - 1] = f.kind is fl.Kind.OK
        else:
            self.sensors.inject_failure(int(f.unit), int(f.kind), f.offset_ned_m)
        self.log.line(f"failure injected at t={self.plant.t_s:.3f} s: {fl.Unit(f.unit).name.lower()}"
                      f"{f' {f.instance}' if f.unit is fl.Unit.MOTOR else ''} {fl.Kind(f.kind).name.lower()}")
        return None

    def _inject_command(self, cmd: InjectFailure, addr) -> None:
        """MAV_CMD_INJECT_FAILURE forwarded by the flight controller (which checked it)."""
        try:
            f = fl.Failure(fl.Unit(int(cmd.unit)), fl.Kind(int(cmd.kind)), int(cmd.instance))
            why = self._inject(f)
        except (ValueError, OverflowError) as exc:
            why = str(exc)
        if why:
            self.log.limited("failure", f"failure injection refused: {why}")
        self._send(self.encoder.command_ack(CMD_INJECT_FAILURE, RESULT_UNSUPPORTED if why else RESULT_ACCEPTED,
                                            cmd.system_id, cmd.component_id), addr)

    # -- lockstep ------------------------------------------------------------------------------
    def _lockstep(self) -> tuple[int, str]:
        opts = self.opts
        self.sensors = Sensors(opts.home, opts.airframe.gravity_m_s2, opts.sensors, opts.seed,
                               opts.gps_warmup_s, imu_period_s=self.period_us * 1e-6,
                               mass_kg=opts.airframe.mass_kg)
        plant, sensors, encoder = self.plant, self.sensors, self.encoder
        period_us, substeps = self.period_us, self.substeps
        self.pacer = pacer = Pacer(self.opts.speed, period_us * 1e-6)
        rlist = [self.sock]
        serve = self._serve_between_steps
        exchange = self._exchange
        step = plant.step
        OK = Status.OK
        gps_due = sensors.gps_due
        truth_out = self.opts.truth_out
        truth_every = max(1, round(1e6 / self.opts.truth_hz / period_us)) if truth_out else 0
        failures = self.failures
        self._wall0 = time.monotonic()
        self._cpu0 = time.process_time()
        pacer.start(0.0)
        datagram = None
        while True:
            t_us = self.steps * period_us
            t_s = t_us * 1e-6
            if datagram is None:          # (else step 0 again, for the next claimant: same bytes)
                state = plant.snapshot()
                if failures.entries:
                    for f in failures.due(t_s):
                        self._inject(f)
                # The sensor model schedules the fixes (its rate, measured at the first step at or
                # after each mark, delivered after its delay); at most one is due per step while the
                # GPS rate is below the control rate, and the newest wins if ever two are.
                fixes = gps_due(state)
                gps = fixes[-1] if fixes else None
                truth = sensors.truth(state)
                inertial = sensors.inertial(state, truth)
                with_truth = self.truth_to_fc
                datagram = encoder.step(t_us, inertial, truth if with_truth else None, gps)
            elif with_truth != self.truth_to_fc:      # a new claimant wants ground truth, or not
                with_truth = self.truth_to_fc
                datagram = encoder.step(t_us, inertial, truth if with_truth else None, gps)
            pacer.wait(t_s, rlist, serve)
            pacer.release(t_s)
            try:
                cmd = exchange(t_us, datagram)
            except _ClaimLapsed:
                self._lapse()
                self._await_handshake()
                if self.period_us != period_us:       # the new claimant's period: new sensor timing
                    self.sensors = sensors = Sensors(opts.home, opts.airframe.gravity_m_s2, opts.sensors,
                                                     opts.seed, opts.gps_warmup_s,
                                                     imu_period_s=self.period_us * 1e-6,
                                                     mass_kg=opts.airframe.mass_kg)
                    gps_due = sensors.gps_due
                    datagram = None
                period_us, substeps = self.period_us, self.substeps
                truth_every = max(1, round(1e6 / self.opts.truth_hz / period_us)) if truth_out else 0
                self.pacer = pacer = Pacer(self.opts.speed, period_us * 1e-6)
                self._wall0 = time.monotonic()
                self._cpu0 = time.process_time()
                pacer.start(0.0)
                continue
            datagram = None
            if truth_every and self.steps % truth_every == 0:
                # to the observers, while the flight controller computes the next step
                data = encoder.truth(t_us, truth)
                for addr in truth_out:
                    self._send(data, addr)
            for _ in range(substeps):
                status = step(cmd)
            if status is not OK:
                self.steps += 1
                self._ignore_signals()
                self.log.line(f"error: the simulation stopped at t={plant.t_s:.3f} s: "
                              f"{status.value} ({STATUS_TEXT.get(status, status.value)})")
                return EXIT_SIM_FAILED, f"simulation failed: {status.value}"
            self.steps += 1

    def _exchange(self, t_us: int, datagram: bytes):
        """Send step t_us and return the motor commands of its matching actuator message,
        re-sending every RETRANSMIT_S; raise _FcLost after fc_timeout_s."""
        fc, recv, handle, monotonic = self.fc_addr, self._recv, self._handle, time.monotonic
        self._send(datagram, fc)
        now = monotonic()
        retransmit_at = now + RETRANSMIT_S
        lost_at = now + self.opts.fc_timeout_s
        # At --speed max, poll for the answer for a while (yielding the CPU) rather than sleep:
        # waking a sleeping process costs more here than the flight controller takes to answer.
        spin_until = now + self.spin_s
        while True:
            spinning = now < spin_until
            n, addr = recv(_DONTWAIT if spinning else 0)
            after = monotonic()
            self.fc_wait_s += after - now
            if n >= 0:
                cmd = handle(n, addr, t_us)
                if cmd is not None:
                    return cmd
                now = monotonic()
            elif spinning:
                os.sched_yield()
                now = after         # the yield counts as waiting, in the next recv's interval
            else:
                now = after
            if now >= lost_at:
                raise _FcLost(t_us) if self.steps else _ClaimLapsed()
            if now >= retransmit_at:
                self._send(datagram, fc)
                self.retransmits += 1
                retransmit_at = now + RETRANSMIT_S

    def _serve_between_steps(self) -> None:
        """Input that arrives while the pacer waits: nothing is outstanding, so no actuator
        message can match."""
        n, addr = self._recv(_DONTWAIT)
        if n >= 0:
            self._handle(n, addr, None)

    def _handle(self, n: int, addr, t_us: int | None):
        """Handle one received datagram (n bytes in the buffer, from addr); return the motor
        commands if it holds the actuator message for t_us, else None (after counting and
        logging whatever it held)."""
        if addr != self.fc_addr:
            self._drop(STRANGER, f"dropped a datagram from {_addr(addr)}: not the flight controller "
                                 f"({_addr(self.fc_addr)})")
            return None
        got = None
        for item in self.decoder.decode(self._view[:n]):
            kind = type(item)
            if kind is Actuators:
                if item.time_usec != t_us or got is not None:
                    self._drop(STALE, f"dropped a stale or duplicate HIL_ACTUATOR_CONTROLS for "
                                      f"t={item.time_usec} us (waiting for {t_us} us)")
                else:
                    got = item.controls if item.armed else ZERO_MOTORS
            elif kind is Rejected:
                self._rejected(item, addr)
            elif kind is Hello:
                self._hello(item, addr)   # a repeated handshake crossed the first step: re-ACK
            elif kind is TruthRequest:
                self._truth_request(item, addr)
            elif kind is InjectFailure:
                self._inject_command(item, addr)
            # a Heartbeat needs nothing: it only precedes a Hello
        return got

    # -- I/O and bookkeeping --------------------------------------------------------------------
    def _recv(self, flags: int = 0) -> tuple[int, tuple]:
        """Receive one datagram into the buffer: (length, source), or (-1, ()) when nothing
        came (within WAIT_TICK_S, or at once with _DONTWAIT)."""
        try:
            return self.sock.recvfrom_into(self._buf, 0, flags)
        except BlockingIOError:
            return -1, ()
        except OSError as exc:  # e.g. an ICMP error reported on the socket
            self.log.limited("socket", f"receive failed: {exc}")
            return -1, ()

    def _send(self, data: bytes, addr) -> None:
        try:
            self.sock.sendto(data, addr)
        except OSError as exc:  # the re-send timer tries again
            self.log.limited("socket", f"send to {_addr(addr)} failed: {exc}")

    def _drop(self, kind: str, text: str) -> None:
        self.dropped[kind] += 1
        self.log.limited(kind, text)

    def _rejected(self, item: Rejected, addr) -> None:
        if item.kind == INVALID:
            self.rejected[INVALID] += 1
            self.log.limited(INVALID, f"rejected {item.detail} from {_addr(addr)}; still waiting")
        else:
            self._drop(item.kind, f"dropped {item.kind} input from {_addr(addr)}: {item.detail}")

    def _summary(self, reason: str) -> str:
        wall = time.monotonic() - self._wall0
        sim = self.steps * self.period_us * 1e-6
        rtf = f", {sim / wall:.2f}x real time" if self.fc_addr and wall > 0 else ""
        if self.fc_addr is None:
            return f"{reason} before a flight controller connected"
        return (f"{reason} at t={sim:.3f} s after {self.steps} steps{rtf}, "
                f"{sum(self.dropped.values())} dropped, {sum(self.rejected.values())} rejected, "
                f"{self.retransmits} re-sent")

    def stats(self, code: int, reason: str) -> dict:
        wall = time.monotonic() - self._wall0
        cpu = time.process_time() - self._cpu0
        sim = self.steps * self.period_us * 1e-6
        p = self.pacer.stats() if self.pacer else None
        busy = wall - self.fc_wait_s - (self.pacer.waited_s if self.pacer else 0.0)
        ms = (lambda v: None if v is None else v * 1e3)
        return {
            "exit_code": code,
            "reason": reason,
            "flight_controller": _addr(self.fc_addr) if self.fc_addr else None,
            "control_period_us": self.period_us or None,
            "physics_hz": self.opts.physics_hz,
            "speed": "max" if self.opts.speed is None else self.opts.speed,
            "steps": self.steps,
            "sim_time_s": sim,
            "wall_s": wall,
            "real_time_factor": sim / wall if wall > 0 and self.steps else None,
            "cpu_s": cpu,
            "cpu_per_step_us": cpu / self.steps * 1e6 if self.steps else None,
            # Wall time per step not spent waiting for the flight controller or the pacer: the
            # plant's own cost of physics, sensors, encoding, sending, receiving and decoding.
            "plant_busy_per_step_us": busy / self.steps * 1e6 if self.steps else None,
            "fc_wait_per_step_us": self.fc_wait_s / self.steps * 1e6 if self.steps else None,
            "lateness_p50_ms": ms(p.lateness_p50_s) if p else None,
            "lateness_p99_ms": ms(p.lateness_p99_s) if p else None,
            "lateness_max_ms": ms(p.lateness_max_s) if p else None,
            "missed_fraction": p.missed_fraction if p else None,
            "slips": p.slips if p else 0,
            "retransmits": self.retransmits,
            "truth_to_flight_controller": self.truth_to_fc,
            "dropped": dict(self.dropped),
            "rejected": dict(self.rejected),
            "lapsed_claims": self.lapsed_claims,
        }

    def _write_stats(self, code: int, reason: str) -> None:
        path = self.opts.stats_path
        try:
            with open(path, "w", encoding="utf-8") as f:
                json.dump(self.stats(code, reason), f, indent=2)
                f.write("\n")
        except OSError as exc:
            self.log.line(f"error: cannot write stats to {path}: {exc.strerror or exc}")


def run(opts: Options, err: TextIO = sys.stderr) -> int:
    """Run the plant process until it stops; returns the exit code."""
    return PlantProcess(opts, err).run()
