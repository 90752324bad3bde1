"""The plant process (`python -m sitl`): the simulated world behind the sim links of
docs/sim-link.md, in lockstep with one flight controller per vehicle over UDP on loopback.

    wait for every vehicle's handshake -> loop { build step k's datagram of every vehicle; wait
    for its wall-clock deadline; send them all; wait until every vehicle's
    HIL_ACTUATOR_CONTROLS(t_k) is in (each re-sent every 0.25 s); step every vehicle's physics }

One vehicle (`--vehicles 1`, the default) is the single-vehicle plant the sim link was first
written for, unchanged down to its bytes and log lines. A world of N vehicles is N of them
stepped together: `Vehicle` is one vehicle's sim link (its own socket on port P + i, the flight
controller that claimed it, the handshake, codec and counters) and its simulated parts (plant,
sensors, failure schedule); `PlantProcess` is the world's clock, pacing, lockstep and truth
output, with `sitl.world.World` measuring distances and collisions. There is one simulated
clock: step k+1 goes to no vehicle before every vehicle has answered step k, so the flight
controllers' clocks never differ by more than one step, and the world goes as fast as its
slowest flight controller.

This is a process edge: it turns every problem into a counted drop, a rate-limited log line or
an exit code with a one-line reason. The physics (`sitl.plant`), the sensors (`sitl.sensors`),
the world's geometry (`sitl.world`), the codec (`sitl.simlink`) and the pacing (`sitl.pacing`)
stay free of it. Besides the pacer, only the link timers here (re-send, flight-controller loss)
read the wall clock.

Each vehicle's flight controller is the first sender of an acceptable handshake on its socket (a
refused one does not claim it); from then on everything from any other address is dropped. A
handshake is refused when its control period is unusable or differs from the one the world
already runs at (every vehicle must share the clock's period), or when another vehicle's flight
controller has the same system id (a ground station would merge the two). A claim is a lease
until the lockstep runs: a claimant that does not answer step 0 within --fc-timeout loses it,
and the plant waits for a handshake again instead of exiting, so a stranger's handshake that
arrives first cannot stop the plant or lock the real flight controller out; step 0 is then sent
to the next claimant with the same bytes (unless its period or truth request differs). Once
step 0 is answered the peers are fixed for good. At --speed max the
plant polls for each answer for up to SPIN_S, yielding the CPU between polls, instead of going
to sleep: on this class of machine waking a sleeping process costs more than the flight
controller needs to answer (measured: 30 to 40 % more simulated time per wall second).

Exit codes: 0 stopped by SIGINT/SIGTERM, 1 cannot open a socket, 3 a flight controller lost,
4 the simulation failed (non-finite state, divergence, over-spin).
"""
from __future__ import annotations

import json
import math
import os
import select
import signal
import socket
import struct
import sys
import time
from dataclasses import dataclass
from typing import TextIO

from quadcommon import instances
from quadcommon.airframe import Airframe
from quadcommon.geodesy import DEFAULT_HOME, Home
from quadcommon.profiling import Profile
from sitl.disturbances import Disturbance
from sitl.pacing import Pacer
from sitl.plant import Plant, Status
from sitl.sensor_profile import SensorProfile, load_profile
from sitl.sensors import Sensors
from sitl.world import Contact, GroundImpact, World
from quadcommon import failures as fl
from sitl.simlink import (CMD_INJECT_FAILURE, CMD_SET_MESSAGE_INTERVAL, DENIED_PERIOD, DENIED_SYSTEM_ID,
                          INVALID, RESULT_ACCEPTED, RESULT_DENIED, RESULT_UNSUPPORTED, SEVERITY_CRITICAL,
                          UNDECODABLE, UNEXPECTED, Actuators, Decoder, Encoder, Hello, InjectFailure,
                          Rejected, TruthRequest)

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
class VehicleOptions:
    """One vehicle of the world (sitl.__main__ derives them from the instance map)."""
    home: Home                                       # its geodetic home: the origin of its local frame
    seed: int                                        # its sensor noise (and gusts) seed
    port: int                                        # its sim link's UDP port (0: a free one)
    failures: tuple[fl.Scheduled, ...] = ()          # failures to inject into it at simulated times
    disturbance: Disturbance | None = None           # its share of the world's disturbance (None: Options')


@dataclass(frozen=True)
class Options:
    """Everything the plant process needs, already parsed and checked (see sitl.__main__).
    `home`, `seed`, `port` and `failures` are vehicle 0's; `fleet` lists every vehicle (empty:
    the one vehicle those describe)."""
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
    fleet: tuple[VehicleOptions, ...] = ()
    profile: bool = False                            # time each phase of the step (--profile)

    def vehicles(self) -> tuple[VehicleOptions, ...]:
        return self.fleet or (VehicleOptions(self.home, self.seed, self.port, self.failures),)


class _Stop(Exception):
    """Raised from the signal handler so that a blocking wait (select, recv) ends at once."""


class _FcLost(Exception):
    """args: the step's time (us) and the vehicles whose answer did not come."""


class _ClaimLapsed(Exception):
    """Addresses that handshook did not answer step 0 in time: they were not flight controllers
    (the vehicles, in args[0])."""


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


class Clock:
    """What the vehicles' handshakes agree on: the world's control period (set by the first
    accepted handshake) and which flight controller (system id) flies which vehicle."""

    def __init__(self, physics_hz: float):
        self.physics_hz = physics_hz
        self.period_us = 0
        self.substeps = 0
        self.system_ids: dict[int, int] = {}         # system id -> vehicle index

    def check(self, vehicle: "Vehicle", hello: Hello) -> tuple[int, str | None, int]:
        """(physics steps per period, why not, the DENIED reason code) for a handshake."""
        steps, why = check_period(hello.period_us, self.physics_hz)
        if why:
            return 0, why, DENIED_PERIOD
        if self.period_us and int(hello.period_us) != self.period_us:
            return 0, f"the control period is already {self.period_us} us", DENIED_PERIOD
        owner = self.system_ids.get(hello.system_id)
        if owner is not None and owner != vehicle.index:
            return 0, (f"system id {hello.system_id} is already vehicle {owner}'s flight controller's "
                       "(a ground station would merge the two)"), DENIED_SYSTEM_ID
        return steps, None, 0

    def claim(self, vehicle: "Vehicle", hello: Hello, steps: int) -> None:
        self.period_us = int(hello.period_us)
        self.substeps = steps
        self.system_ids[hello.system_id] = vehicle.index

    def release(self, vehicle: "Vehicle", vehicles) -> None:
        """`vehicle`'s claim lapsed: its system id is free again, and with no claim left the
        world's period is open again too."""
        self.system_ids = {s: i for s, i in self.system_ids.items() if i != vehicle.index}
        if all(v.fc_addr is None for v in vehicles):
            self.period_us = self.substeps = 0


class Vehicle:
    """Vehicle `index` of the world: its sim link (socket, flight controller, handshake, codec,
    counters) and its simulated parts (plant, sensors, failure schedule)."""

    def __init__(self, index: int, vo: VehicleOptions, opts: Options, clock: Clock, log: RateLimitedLog,
                 named: bool):
        self.index = index
        self.system_id = instances.system_id(index)
        self.vo = vo
        self.opts = opts
        self.clock = clock
        self.log = log
        # In a world of one, lines and messages read as they always did; otherwise they name
        # the vehicle.
        self.tag = f"vehicle {index}: " if named else ""
        self.name = f"vehicle {index} (system {self.system_id})" if named else ""
        self.plant = Plant(opts.airframe, vo.disturbance or opts.disturbance, opts.physics_hz, ground=True)
        self.sensors: Sensors | None = None   # built when the lockstep starts: the IMU period
        self.encoder = Encoder(self.system_id)
        self.decoder = Decoder()
        self.dropped = {k: 0 for k in DROP_KINDS}
        self.rejected = {INVALID: 0, "hello": 0}
        self.retransmits = 0
        self.lapsed_claims = 0              # handshakes whose sender never answered step 0
        self.answer_wait_s = 0.0            # wall time from sending a step to its answer
        self.fc_addr = None
        self.fc_system_id: int | None = None
        self.truth_to_fc = False            # the flight controller flies on ground truth
        self.failures = fl.Schedule(vo.failures)
        self.sock: socket.socket | None = None
        self.bound = (opts.host, vo.port)   # the address the socket has, once open
        self.datagram = b""                 # this step's, for re-sending
        self.state = None                   # this step's plant snapshot (sitl.plant.PlantState)
        self._truth = None                  # its ground truth, once something asked for it
        self.retransmit_at = 0.0
        self.sent_at = 0.0
        self._parts = None                  # this step's encoder inputs (for reencode)
        self._buf = bytearray(RECV_BUFFER_BYTES)
        self._view = memoryview(self._buf)

    # -- the socket ----------------------------------------------------------------------------
    def open(self) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            sock.bind((self.opts.host, self.vo.port))
            # A blocking receive gives up after WAIT_TICK_S, so waiting for the flight controller
            # is one system call per datagram (not a select() and a recv()) and the link timers
            # still get to run while it is silent.
            sec = int(WAIT_TICK_S)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO,
                            struct.pack("ll", sec, int((WAIT_TICK_S - sec) * 1e6)))
        except OSError:
            sock.close()
            raise
        self.sock = sock
        self.bound = sock.getsockname()[:2]

    @property
    def address(self) -> str:
        return _addr(self.bound)

    def recv(self, flags: int = 0) -> tuple[int, tuple]:
        """Receive one datagram into the buffer: (length, source), or (-1, ()) when nothing
        came (within WAIT_TICK_S, or at once with _DONTWAIT)."""
        try:
            return self.sock.recvfrom_into(self._buf, 0, flags)
        except BlockingIOError:
            return -1, ()
        except OSError as exc:  # e.g. an ICMP error reported on the socket
            self.log.limited(f"socket{self.index}", f"{self.tag}receive failed: {exc}")
            return -1, ()

    def send(self, data: bytes, addr) -> None:
        try:
            self.sock.sendto(data, addr)
        except OSError as exc:  # the re-send timer tries again
            self.log.limited(f"socket{self.index}", f"{self.tag}send to {_addr(addr)} failed: {exc}")

    # -- handshake -----------------------------------------------------------------------------
    def handshake_input(self, n: int, addr) -> None:
        """A datagram before the lockstep starts (which, in a world of several, may be a while
        after this vehicle's flight controller has claimed it)."""
        if self.fc_addr is not None and addr != self.fc_addr:
            self.drop(STRANGER, f"{self.tag}dropped a datagram from {_addr(addr)}: not the flight controller "
                                f"({_addr(self.fc_addr)})")
            return
        for item in self.decoder.decode(self._view[:n]):
            if type(item) is Hello:
                self.hello(item, addr)
            elif type(item) is TruthRequest and addr == self.fc_addr:
                self.truth_request(item, addr)
            elif type(item) is Actuators:
                self.drop(STALE, f"{self.tag}dropped HIL_ACTUATOR_CONTROLS t={item.time_usec} us from "
                                 f"{_addr(addr)}: no flight controller has connected yet")
            elif type(item) is Rejected:
                self.rejected_item(item, addr)

    def hello(self, hello: Hello, addr) -> None:
        """Answer a handshake; before the lockstep starts an acceptable one makes `addr` the
        flight controller."""
        steps, why, reason = self.clock.check(self, hello)
        result = RESULT_DENIED if why else RESULT_ACCEPTED
        self.send(self.encoder.command_ack(CMD_SET_MESSAGE_INTERVAL, result, hello.system_id,
                                           hello.component_id, reason), addr)
        if why:
            self.rejected["hello"] += 1
            self.log.limited(f"hello{self.index}", f"{self.tag}refused the flight controller at {_addr(addr)}: {why}")
            return
        if self.fc_addr is None:
            self.fc_addr = addr
            self.fc_system_id = hello.system_id
            self.clock.claim(self, hello, steps)
            who = f" (system {hello.system_id})" if self.tag else ""
            text = f"{self.tag}flight controller at {_addr(addr)}{who}, control period {self.clock.period_us} us"
            if self.lapsed_claims == 0:
                self.log.line(text)
            else:
                self.log.limited(f"claim{self.index}", text)

    def lapse(self, vehicles) -> None:
        """The claimant did not answer step 0: forget it and wait for a handshake again."""
        self.lapsed_claims += 1
        self.log.limited(f"lapsed{self.index}", f"{self.tag}the flight controller at {_addr(self.fc_addr)} did "
                                                f"not answer step 0 in {self.opts.fc_timeout_s:g} s; waiting "
                                                "for a handshake again")
        self.fc_addr = None
        self.fc_system_id = None
        self.clock.release(self, vehicles)

    def truth_request(self, req: TruthRequest, addr) -> None:
        """The flight controller's `truth` estimator asks for ground truth in every step."""
        ok = req.interval_us <= 0.0 or req.interval_us == self.clock.period_us
        self.send(self.encoder.command_ack(CMD_SET_MESSAGE_INTERVAL, RESULT_ACCEPTED if ok else RESULT_DENIED,
                                           req.system_id, req.component_id), addr)
        if ok:
            self.truth_to_fc = req.interval_us > 0.0

    # -- failures ------------------------------------------------------------------------------
    def inject(self, f: fl.Failure) -> str | None:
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
        self.log.line(f"{self.tag}failure injected at t={self.plant.t_s:.3f} s: {fl.Unit(f.unit).name.lower()}"
                      f"{f' {f.instance}' if f.unit is fl.Unit.MOTOR else ''} {fl.Kind(f.kind).name.lower()}")
        return None

    def inject_command(self, cmd: InjectFailure, addr) -> None:
        """MAV_CMD_INJECT_FAILURE forwarded by the flight controller (which checked it)."""
        try:
            f = fl.Failure(fl.Unit(int(cmd.unit)), fl.Kind(int(cmd.kind)), int(cmd.instance))
            why = self.inject(f)
        except (ValueError, OverflowError) as exc:
            why = str(exc)
        if why:
            self.log.limited(f"failure{self.index}", f"{self.tag}failure injection refused: {why}")
        self.send(self.encoder.command_ack(CMD_INJECT_FAILURE, RESULT_UNSUPPORTED if why else RESULT_ACCEPTED,
                                           cmd.system_id, cmd.component_id), addr)

    # -- lockstep ------------------------------------------------------------------------------
    def start(self, period_us: int) -> None:
        opts = self.opts
        self.sensors = Sensors(self.vo.home, opts.airframe.gravity_m_s2, opts.sensors, self.vo.seed,
                               opts.gps_warmup_s, imu_period_s=period_us * 1e-6,
                               mass_kg=opts.airframe.mass_kg)

    def prepare(self, t_us: int, t_s: float):
        """Build step t_us's datagram (kept for re-sending) and this step's truth; returns the
        state it describes."""
        if self.failures.entries:
            for f in self.failures.due(t_s):
                self.inject(f)
        sensors = self.sensors
        state = self.state = self.plant.snapshot()
        # The sensor model schedules the fixes (its rate, measured at the first step at or
        # after each mark, delivered after its delay); at most one is due per step while the
        # GPS rate is below the control rate, and the newest wins if ever two are.
        fixes = sensors.gps_due(state)
        # The ground truth only when the flight controller flies on it; for the observers it
        # is made from the same snapshot after the datagram has gone (the `truth` property).
        truth = self._truth = sensors.truth(state) if self.truth_to_fc else None
        inertial, gps = sensors.inertial(state, truth), (fixes[-1] if fixes else None)
        self._parts = (t_us, inertial, gps, self.truth_to_fc)
        self.datagram = self.encoder.step(t_us, inertial, truth, gps)
        return state

    @property
    def truth(self):
        """This step's ground truth (sitl.sensors.TruthSample), computed at the first ask."""
        if self._truth is None:
            self._truth = self.sensors.truth(self.state)
        return self._truth

    def reencode(self) -> None:
        """Step 0 again, for a new claimant: the same bytes, with or without the ground truth
        as it asked (the sensors are not drawn again, so the flight is the one it would be)."""
        t_us, inertial, gps, with_truth = self._parts
        if with_truth != self.truth_to_fc:
            self._parts = (t_us, inertial, gps, self.truth_to_fc)
            self.datagram = self.encoder.step(t_us, inertial, self.truth if self.truth_to_fc else None, gps)

    def handle(self, n: int, addr, t_us: int | None):
        """Handle one received datagram (n bytes in the buffer, from addr); return the motor
        commands if it holds the actuator message for t_us, else None (after counting and
        logging whatever it held)."""
        if addr != self.fc_addr:
            self.drop(STRANGER, f"{self.tag}dropped a datagram from {_addr(addr)}: not the flight controller "
                                f"({_addr(self.fc_addr)})")
            return None
        got = None
        for item in self.decoder.decode(self._view[:n]):
            kind = type(item)
            if kind is Actuators:
                if item.time_usec != t_us or got is not None:
                    self.drop(STALE, f"{self.tag}dropped a stale or duplicate HIL_ACTUATOR_CONTROLS for "
                                     f"t={item.time_usec} us (waiting for {t_us} us)")
                else:
                    got = item.controls if item.armed else ZERO_MOTORS
            elif kind is Rejected:
                self.rejected_item(item, addr)
            elif kind is Hello:
                self.hello(item, addr)   # a repeated handshake crossed the first step: re-ACK
            elif kind is TruthRequest:
                self.truth_request(item, addr)
            elif kind is InjectFailure:
                self.inject_command(item, addr)
            # a Heartbeat needs nothing: it only precedes a Hello
        return got

    def serve(self) -> None:
        """Input that arrives while nothing is outstanding (the pacer waits): no actuator
        message can match."""
        n, addr = self.recv(_DONTWAIT)
        if n >= 0:
            self.handle(n, addr, None)

    # -- bookkeeping ---------------------------------------------------------------------------
    def drop(self, kind: str, text: str) -> None:
        self.dropped[kind] += 1
        self.log.limited(f"{kind}{self.index}", text)

    def rejected_item(self, item: Rejected, addr) -> None:
        if item.kind == INVALID:
            self.rejected[INVALID] += 1
            self.log.limited(f"{INVALID}{self.index}", f"{self.tag}rejected {item.detail} from {_addr(addr)}; "
                                                       "still waiting")
        else:
            self.drop(item.kind, f"{self.tag}dropped {item.kind} input from {_addr(addr)}: {item.detail}")

    def stats(self, steps: int, answer_wait_s: float) -> dict:
        h = self.vo.home
        return {
            "vehicle": self.index,
            "system_id": self.system_id,
            "port": self.bound[1],
            "flight_controller": _addr(self.fc_addr) if self.fc_addr else None,
            "flight_controller_system_id": self.fc_system_id,
            "home": [h.lat_deg, h.lon_deg, h.alt_m],
            "seed": self.vo.seed,
            "answer_wait_per_step_us": answer_wait_s / steps * 1e6 if steps else None,
            "retransmits": self.retransmits,
            "lapsed_claims": self.lapsed_claims,
            "truth_to_flight_controller": self.truth_to_fc,
            "dropped": dict(self.dropped),
            "rejected": dict(self.rejected),
        }


class PlantProcess:
    """The process's state: the vehicles, the world, the pacer, the counters."""

    def __init__(self, opts: Options, err: TextIO = sys.stderr):
        self.opts = opts
        self.log = RateLimitedLog(err)
        self.clock = Clock(opts.physics_hz)
        fleet = opts.vehicles()
        self.vehicles = [Vehicle(i, vo, opts, self.clock, self.log, len(fleet) > 1) for i, vo in enumerate(fleet)]
        self.world = World(instances.world_offsets_enu(tuple(vo.home for vo in fleet)), opts.airframe.radius_m)
        self.fc_wait_s = 0.0                # wall time spent waiting for actuator messages
        self.spin_s = SPIN_S if opts.speed is None else 0.0
        self.steps = 0                      # control steps completed (actuators applied)
        self.pacer: Pacer | None = None
        self.profile: Profile | None = None
        self._wall0 = time.monotonic()
        self._cpu0 = time.process_time()

    @property
    def period_us(self) -> int:
        return self.clock.period_us

    @property
    def connected(self) -> bool:
        return all(v.fc_addr is not None for v in self.vehicles)

    # -- the process ------------------------------------------------------------------------
    def run(self) -> int:
        previous = {s: signal.signal(s, self._on_signal) for s in _SIGNALS}
        code, reason = EXIT_STOPPED, "stopped"
        opened = False
        try:
            code, reason = self._run()
        except _Stop as stop:     # wherever the signal came, even mid-write of a log line
            self._ignore_signals()
            code, reason = EXIT_STOPPED, f"stopped by {stop}"
            self.log.line(self._summary(reason))
        finally:
            # A second signal while shutting down must not cut the stats file short.
            self._ignore_signals()
            for v in self.vehicles:
                if v.sock is not None:
                    v.sock.close()
                    opened = True
            if opened and self.opts.stats_path:
                self._write_stats(code, reason)
            for s, h in previous.items():
                signal.signal(s, h)
        return code

    def _run(self) -> tuple[int, str]:
        opts = self.opts
        for v in self.vehicles:
            try:
                v.open()
            except OSError as exc:
                self._ignore_signals()
                self.log.line(f"error: cannot open udp {opts.host}:{v.vo.port}: {exc.strerror or exc}")
                return EXIT_SOCKET, "cannot open the socket"
        if len(self.vehicles) == 1:
            self.log.line(f"waiting for the flight controller on udp {self.vehicles[0].address}")
        else:
            self._warn_close_homes()
            self.log.line(f"waiting for {len(self.vehicles)} flight controllers on udp "
                          f"{', '.join(v.address for v in self.vehicles)}")
        try:
            self._await_handshakes()
            return self._lockstep()
        except _FcLost as lost:
            self._ignore_signals()   # the reason is known: a signal now must not replace it
            t_us, missing = lost.args
            who = "; ".join(f"{v.name} on udp {v.address}" for v in missing) + ": " if missing[0].name else ""
            self.log.line(f"error: flight controller lost: {who}no HIL_ACTUATOR_CONTROLS for "
                          f"t={t_us / 1e6:.3f} s in {opts.fc_timeout_s} s")
            return EXIT_FC_LOST, "flight controller lost"

    def _warn_close_homes(self) -> None:
        radius = self.opts.airframe.radius_m
        limit = 2.0 * radius + instances.HOME_MARGIN_M
        for i, j, d in instances.close_homes(tuple(v.vo.home for v in self.vehicles), limit):
            self.log.line(f"warning: the homes of vehicles {i} and {j} are {d:.2f} m apart, closer than "
                          f"{limit:.2f} m (twice the airframe's {radius:.2f} m radius, plus "
                          f"{instances.HOME_MARGIN_M:g} m): they may collide")

    def _on_signal(self, signum, frame):
        raise _Stop(signal.Signals(signum).name)

    @staticmethod
    def _ignore_signals() -> None:
        for s in _SIGNALS:
            signal.signal(s, signal.SIG_IGN)

    # -- handshake ---------------------------------------------------------------------------
    def _await_handshakes(self) -> None:
        vehicles = self.vehicles
        if len(vehicles) == 1:
            v = vehicles[0]
            while v.fc_addr is None:
                n, addr = v.recv()
                if n >= 0:
                    v.handshake_input(n, addr)
            return
        socks = {v.sock: v for v in vehicles}
        while True:
            ready = select.select(list(socks), [], [], WAIT_TICK_S)[0]
            for s in ready:
                v = socks[s]
                n, addr = v.recv(_DONTWAIT)
                if n >= 0:
                    v.handshake_input(n, addr)
            if all(v.fc_addr is not None for v in vehicles):
                self.log.line(f"all {len(vehicles)} flight controllers connected: the lockstep starts")
                return

    # -- lockstep ------------------------------------------------------------------------------
    def _lockstep(self) -> tuple[int, str]:
        opts = self.opts
        vehicles = self.vehicles
        period_us, substeps = self.clock.period_us, self.clock.substeps
        for v in vehicles:
            v.start(period_us)
        self.pacer = pacer = Pacer(opts.speed, period_us * 1e-6)
        rlist = [v.sock for v in vehicles]
        single = len(vehicles) == 1
        if opts.profile:
            self._instrument()
        serve = vehicles[0].serve if single else self._serve_between_steps
        exchange = self._exchange_one if single else self._exchange_all
        v0 = vehicles[0]
        update = self.world.update
        touchdown = self.world.touchdown
        OK = Status.OK
        truth_out = opts.truth_out
        truth_every = max(1, round(1e6 / opts.truth_hz / period_us)) if truth_out else 0
        self._wall0 = time.monotonic()
        self._cpu0 = time.process_time()
        if self.profile:
            self.profile.start()
        pacer.start(0.0)
        again = False                       # step 0 again, for new claimants
        while True:
            t_us = self.steps * period_us
            t_s = t_us * 1e-6
            # the observers' ground truth of this step, unless it went out at a lapsed attempt
            truth_due = bool(truth_every) and self.steps % truth_every == 0 and not again
            if again:
                for v in vehicles:
                    v.reencode()
                again, events = False, ()
            elif single:
                v0.prepare(t_us, t_s)
                events = ()
            else:
                events = update(t_s, [v.prepare(t_us, t_s) for v in vehicles])
            pacer.wait(t_s, rlist, serve)
            pacer.release(t_s)
            try:
                cmds = exchange(t_us, events, truth_due)
            except _ClaimLapsed as lapsed:
                for v in lapsed.args[0]:
                    v.lapse(vehicles)
                self._await_handshakes()
                if self.clock.period_us != period_us:   # the new claimants' period: new sensor timing
                    period_us, substeps = self.clock.period_us, self.clock.substeps
                    for v in vehicles:
                        v.start(period_us)
                    truth_every = max(1, round(1e6 / opts.truth_hz / period_us)) if truth_out else 0
                    self.pacer = pacer = Pacer(opts.speed, period_us * 1e-6)
                else:
                    again = True
                self._wall0 = time.monotonic()
                self._cpu0 = time.process_time()
                pacer.start(0.0)
                continue
            for v, cmd in zip(vehicles, cmds):
                plant = v.plant
                step = plant.step
                for _ in range(substeps):
                    status = step(cmd)
                if status is not OK:
                    self.steps += 1
                    self._ignore_signals()
                    self.log.line(f"error: the simulation stopped at t={plant.t_s:.3f} s: {v.tag}"
                                  f"{status.value} ({STATUS_TEXT.get(status, status.value)})")
                    return EXIT_SIM_FAILED, f"simulation failed: {v.tag}{status.value}"
                if plant.touchdown_m_s is not None:
                    impact = touchdown(plant.t_s, v.index, plant.touchdown_m_s)
                    plant.touchdown_m_s = None
                    if impact:
                        self._report((impact,))
            self.steps += 1

    def _instrument(self) -> None:
        """--profile: shadow the step's parts with timed wrappers (quadcommon.profiling), so
        that a run without it executes none of this. Waiting for the flight controller is the
        exchange's own time, its polls included (they are not wrapped one by one: at --speed
        max there are dozens a step); the pacer's wait is pacing."""
        prof = self.profile = Profile(time.perf_counter)
        for v in self.vehicles:
            prof.patch(v.plant, "step", "physics")
            prof.patch(v.plant, "snapshot", "sensors")
            for name in ("gps_due", "truth", "inertial"):
                prof.patch(v.sensors, name, "sensors")
            prof.patch(v.encoder, "step", "encode")
            prof.patch(v, "send", "send")
            prof.patch(v.decoder, "decode", "decode")
            prof.patch(v, "handle", "handle answer")
        for name in ("_exchange_one", "_exchange_all"):
            prof.patch(self, name, "wait for the flight controller")
        # each step has one exchange: the intervals between them are the steps' wall times
        prof.mark_steps(self, "_exchange_one" if len(self.vehicles) == 1 else "_exchange_all")
        prof.patch(self, "_truth_datagram", "truth output")
        for v in self.vehicles:
            prof.patch(v.sensors, "draw_ahead", "noise drawn ahead")
        prof.patch(self.pacer, "wait", "pacing")

    def _observe(self, t_us: int, events, truth_due: bool) -> None:
        """What the observers get of step t_us: its ground truth when due, then its collisions.
        The exchange calls this right after sending the step's datagrams, so that it runs while
        the flight controllers compute their answers instead of between an answer and the next
        step's datagram."""
        if truth_due:
            data = self._truth_datagram(t_us)
            out = self.vehicles[0]          # the truth output leaves from vehicle 0's socket
            for addr in self.opts.truth_out:
                out.send(data, addr)
        if events:
            self._report(events)

    def _truth_datagram(self, t_us: int) -> bytes:
        """Every vehicle's HIL_STATE_QUATERNION + LOCAL_POSITION_NED (from its system id), and
        in a world of several its distance to the nearest other vehicle."""
        vehicles = self.vehicles
        if len(vehicles) == 1:
            v = vehicles[0]
            return v.encoder.truth(t_us, v.truth)
        nearest = self.world.nearest_m
        return b"".join(v.encoder.truth(t_us, v.truth) + v.encoder.min_distance(t_us, nearest[v.index])
                        for v in vehicles)

    def _report(self, events) -> None:
        """Collisions: a line on stderr, and a STATUSTEXT from each vehicle involved on the
        truth output (the counters are the world's)."""
        texts = []
        for ev in events:
            if type(ev) is Contact:
                a, b = self.vehicles[ev.a], self.vehicles[ev.b]
                self.log.limited(f"contact{ev.a}-{ev.b}",
                                 f"collision at t={ev.t_s:.3f} s: {a.name} and {b.name}, "
                                 f"{ev.distance_m:.2f} m apart (touching below {self.world.touch_m:.2f} m)")
                text = f"Collision: vehicles {ev.a} and {ev.b}, {ev.distance_m:.2f} m apart"
                texts += [(a, text), (b, text)]
            elif type(ev) is GroundImpact:
                v = self.vehicles[ev.vehicle]
                self.log.limited(f"impact{ev.vehicle}",
                                 f"ground impact at t={ev.t_s:.3f} s: {v.name or 'the vehicle'} hit the "
                                 f"ground at {ev.speed_m_s:.1f} m/s")
                texts.append((v, f"Ground impact at {ev.speed_m_s:.1f} m/s"))
        if self.opts.truth_out and texts:
            data = b"".join(v.encoder.statustext(text, SEVERITY_CRITICAL) for v, text in texts)
            for addr in self.opts.truth_out:
                self.vehicles[0].send(data, addr)

    def _exchange_one(self, t_us: int, events=(), truth_due: bool = False):
        """The world of one: send step t_us, then serve the observers (`_observe`), and return
        the motor commands of its matching actuator message (in a list), re-sending every
        RETRANSMIT_S; raise _FcLost after fc_timeout_s."""
        v = self.vehicles[0]
        datagram = v.datagram
        fc, recv, handle, monotonic = v.fc_addr, v.recv, v.handle, time.monotonic
        v.send(datagram, fc)
        if truth_due or events:
            self._observe(t_us, events, truth_due)
        v.sensors.draw_ahead()              # the next step's noise, while the answer is computed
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
                    return (cmd,)
                now = monotonic()
            elif spinning:
                os.sched_yield()
                now = after         # the yield counts as waiting, in the next recv's interval
            else:
                now = after
            if now >= lost_at:
                raise _FcLost(t_us, [v]) if self.steps else _ClaimLapsed([v])
            if now >= retransmit_at:
                v.send(datagram, fc)
                v.retransmits += 1
                retransmit_at = now + RETRANSMIT_S

    def _exchange_all(self, t_us: int, events=(), truth_due: bool = False) -> list:
        """Send step t_us to every vehicle, then serve the observers (`_observe`), and return
        their motor commands once every matching actuator message is in, re-sending each
        vehicle's step every RETRANSMIT_S; raise _FcLost naming the silent ones after
        fc_timeout_s.

        A vehicle's socket is not read again in this exchange once it has answered: whatever
        its flight controller sends after its answer (a failure to inject, say) is handled in
        the next step's exchange, at the same point of the lockstep in every run, as in a world
        of one. At --speed max the pending sockets are polled in turn (yielding the CPU after an
        empty round) for SPIN_S, then waited for in select()."""
        vehicles = self.vehicles
        cmds = [None] * len(vehicles)
        monotonic = time.monotonic
        now = monotonic()
        for v in vehicles:
            v.send(v.datagram, v.fc_addr)
            v.retransmit_at = now + RETRANSMIT_S
            v.sent_at = now
        if truth_due or events:
            self._observe(t_us, events, truth_due)
        for v in vehicles:
            v.sensors.draw_ahead()          # the next step's noise, while the answers are computed
        now = monotonic()
        pending = list(vehicles)
        lost_at = now + self.opts.fc_timeout_s
        spin_until = now + self.spin_s
        while True:
            handling = 0.0                  # of this round's wall time, what handling took
            if now < spin_until:
                got = False
                for v in pending:
                    n, addr = v.recv(_DONTWAIT)
                    if n >= 0:
                        got = True
                        t0 = monotonic()
                        cmd = v.handle(n, addr, t_us)
                        t1 = monotonic()
                        handling += t1 - t0
                        if cmd is not None:
                            cmds[v.index] = cmd
                            v.answer_wait_s += t0 - v.sent_at
                if got:
                    pending = [v for v in pending if cmds[v.index] is None]
                else:
                    os.sched_yield()
            else:
                try:
                    ready = select.select([v.sock for v in pending], [], [], WAIT_TICK_S)[0]
                except InterruptedError:
                    ready = []
                for v in pending:
                    if v.sock in ready:
                        n, addr = v.recv(_DONTWAIT)
                        if n >= 0:
                            t0 = monotonic()
                            cmd = v.handle(n, addr, t_us)
                            handling += monotonic() - t0
                            if cmd is not None:
                                cmds[v.index] = cmd
                                v.answer_wait_s += t0 - v.sent_at
                if ready:
                    pending = [v for v in pending if cmds[v.index] is None]
            after = monotonic()
            self.fc_wait_s += after - now - handling
            now = after
            if not pending:
                return cmds
            if now >= lost_at:
                raise _FcLost(t_us, pending) if self.steps else _ClaimLapsed(pending)
            for v in pending:
                if now >= v.retransmit_at:
                    v.send(v.datagram, v.fc_addr)
                    v.retransmits += 1
                    v.retransmit_at = now + RETRANSMIT_S

    def _serve_between_steps(self) -> None:
        for v in self.vehicles:
            v.serve()

    # -- bookkeeping --------------------------------------------------------------------------
    def _summary(self, reason: str) -> str:
        vehicles = self.vehicles
        wall = time.monotonic() - self._wall0
        sim = self.steps * self.period_us * 1e-6
        if not self.connected:
            if len(vehicles) == 1:
                return f"{reason} before a flight controller connected"
            have = [str(v.index) for v in vehicles if v.fc_addr is not None]
            return (f"{reason} before every flight controller connected ({len(have)} of {len(vehicles)}"
                    + (f": vehicles {', '.join(have)})" if have else ")"))
        rtf = f", {sim / wall:.2f}x real time" if wall > 0 else ""
        many = f", {len(vehicles)} vehicles" if len(vehicles) > 1 else ""
        dropped = sum(sum(v.dropped.values()) for v in vehicles)
        rejected = sum(sum(v.rejected.values()) for v in vehicles)
        resent = sum(v.retransmits for v in vehicles)
        collisions = ""
        if len(vehicles) > 1 or sum(self.world.impacts):
            collisions = (f", {self.world.contacts} collisions between vehicles, "
                          f"{sum(self.world.impacts)} ground impacts")
        return (f"{reason} at t={sim:.3f} s after {self.steps} steps{many}{rtf}, "
                f"{dropped} dropped, {rejected} rejected, {resent} re-sent{collisions}")

    def stats(self, code: int, reason: str) -> dict:
        vehicles = self.vehicles
        n = len(vehicles)
        wall = time.monotonic() - self._wall0
        cpu = time.process_time() - self._cpu0
        sim = self.steps * self.period_us * 1e-6
        p = self.pacer.stats() if self.pacer else None
        busy = wall - self.fc_wait_s - (self.pacer.waited_s if self.pacer else 0.0)
        ms = (lambda v: None if v is None else v * 1e3)
        steps = self.steps
        v0 = vehicles[0]

        def total(counters: str) -> dict:
            out: dict = {}
            for v in vehicles:
                for k, c in getattr(v, counters).items():
                    out[k] = out.get(k, 0) + c
            return out

        world = self.world
        return {
            "exit_code": code,
            "reason": reason,
            "flight_controller": _addr(v0.fc_addr) if v0.fc_addr else None,
            "control_period_us": self.period_us or None,
            "physics_hz": self.opts.physics_hz,
            "speed": "max" if self.opts.speed is None else self.opts.speed,
            "steps": steps,
            "sim_time_s": sim,
            "wall_s": wall,
            "real_time_factor": sim / wall if wall > 0 and steps else None,
            "cpu_s": cpu,
            "cpu_per_step_us": cpu / steps * 1e6 if steps else None,
            # Wall time per step not spent waiting for the flight controllers or the pacer: the
            # plant's own cost of physics, sensors, encoding, sending, receiving and decoding.
            "plant_busy_per_step_us": busy / steps * 1e6 if steps else None,
            "fc_wait_per_step_us": self.fc_wait_s / steps * 1e6 if steps else None,
            "lateness_p50_ms": ms(p.lateness_p50_s) if p else None,
            "lateness_p99_ms": ms(p.lateness_p99_s) if p else None,
            "lateness_max_ms": ms(p.lateness_max_s) if p else None,
            "missed_fraction": p.missed_fraction if p else None,
            "slips": p.slips if p else 0,
            "retransmits": sum(v.retransmits for v in vehicles),
            "lapsed_claims": sum(v.lapsed_claims for v in vehicles),
            "truth_to_flight_controller": v0.truth_to_fc,
            "dropped": total("dropped"),
            "rejected": total("rejected"),
            "vehicle_count": n,
            "profile": self.profile.report(steps) if self.profile else None,
            # the world's step cost shared out: what one more vehicle costs the plant
            "plant_busy_per_vehicle_step_us": busy / steps / n * 1e6 if steps else None,
            "collisions": {
                "between_vehicles": world.contacts,
                "ground_impacts": sum(world.impacts),
                "touching_distance_m": world.touch_m,
            },
            # a world of one measures its flight controller's answers as the world's wait
            "vehicles": [dict(v.stats(steps, v.answer_wait_s if n > 1 else self.fc_wait_s), ground_impacts=world.impacts[v.index],
                              closest_m=world.closest_m[v.index] if n > 1 else None) for v in vehicles],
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
