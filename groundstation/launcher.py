"""scripts/sitl-up: start the plant and the flight controller headless, wait until the vehicle
is up, print how to connect, and stop both cleanly on Ctrl-C or SIGTERM.

Prints exactly one line on stdout, `READY udp:127.0.0.1:<gcs-port>`, once the vehicle heartbeats
and streams state (so CI can wait for it); everything else goes to stderr. Exits non-zero if
either process died.

`--vehicles N` starts one world of N vehicles (`python -m sitl --vehicles N`) and N flight
controllers (`python -m flightstack --instance i`), with PX4's instance map (quadcommon.instances):
vehicle i is system i + 1 (or the i-th of `--system-ids`), sends to the GCS port and to the API
port + i, and has its sim link on the sim port + i. It prints one line per vehicle once all are
up, `READY vehicle <i> sysid <id> gcs udp:127.0.0.1:<gcs-port> api udp:127.0.0.1:<api-port + i>`,
then `READY all`. If any process dies, it stops the others and exits 1 naming the one that died.
"""
from __future__ import annotations

import ctypes
import math
import os
import select
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field

PROG = "sitl-up"
PR_SET_PDEATHSIG = 1


def log(msg: str) -> None:
    sys.stderr.write(f"{PROG}: {msg}\n")
    sys.stderr.flush()


def _child_setup(cpu: int | None):
    """Runs in each child before exec: die with the launcher, share one CPU if asked."""
    def setup():
        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGTERM)
        except OSError:
            pass
        if cpu is not None:
            try:
                os.sched_setaffinity(0, {cpu})
            except OSError:
                pass
    return setup


def _instance_file(path: str, instance: int) -> str:
    """Each flight controller of a world writes its own parameter file: instance i's is
    NAME.instance-i.yaml next to NAME.yaml, made from it on first use."""
    import shutil
    from pathlib import Path
    p = Path(path)
    mine = p.with_name(f"{p.stem}.instance-{instance}{p.suffix}")
    if not mine.exists() and p.exists():
        shutil.copyfile(p, mine)
    return str(mine)


# The ports handed out lately: not handed out again while their owners may still be starting.
# Bounded, so that a long sweep (two ports a run) never runs out of the range below.
_RECENT = 4096
_HANDED_OUT: dict[int, None] = {}


def _ephemeral_floor() -> int:
    """The first port of the kernel's range for sockets bound to port 0."""
    try:
        with open("/proc/sys/net/ipv4/ip_local_port_range") as f:
            return int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        return 32768


def free_udp_ports(n: int) -> int:
    """The first of n consecutive UDP ports that are free now (for a world's sim or API ports).

    They are drawn below the kernel's ephemeral range, so that no socket bound to port 0 (the
    launcher's monitor, a flight controller's sim link) can take one before the process meant for
    it binds it, and never overlap one of the last few thousand this process handed out."""
    import random
    rng = random.Random()
    low = _ephemeral_floor()
    lo, hi = (15000, low - n) if low - n > 16000 else (20000, 60000 - n)
    for _ in range(500):
        base = rng.randrange(lo, hi)
        ports = range(base, base + n)
        if any(p in _HANDED_OUT for p in ports):
            continue
        socks = []
        try:
            for p in ports:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", p))
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
        for p in ports:
            _HANDED_OUT[p] = None
        while len(_HANDED_OUT) > _RECENT:
            del _HANDED_OUT[next(iter(_HANDED_OUT))]
        return base
    raise OSError(f"no {n} consecutive free UDP ports found")


def free_udp_port() -> int:
    """One UDP port that is free now, chosen as free_udp_ports chooses."""
    return free_udp_ports(1)


@dataclass
class SitlConfig:
    speed: str = "1"
    airframe: str = "iris"
    controller: str = "smc-aladrc"
    disturbance: str | None = None
    seed: int = 0
    gcs_port: int = 14550
    api_port: int = 14540
    sim_port: int = 4560
    rate_hz: float | None = None
    physics_hz: float | None = None
    params: str | None = None
    home: str | None = None
    extra_out: list = field(default_factory=list)
    autostart: str | None = None
    cpu: str = "none"
    sensors: str | None = None          # the plant's sensor profile (name or file); None: its default
    estimator: str | None = None        # the flight controller's: ekf (its default) or truth
    truth_port: int | None = None       # the plant sends ground truth to udp 127.0.0.1:PORT
    failures: str | None = None         # a mission file whose failures: the plant injects (vehicle 0's)
    plant_args: list = field(default_factory=list)
    fc_args: list = field(default_factory=list)
    vehicles: int = 1                   # a world of several: one plant, a flight controller per vehicle
    spacing: float | None = None        # ... their homes this far apart east of home (plant default 5 m)
    homes: str | None = None            # ... or from a homes file
    system_ids: list | None = None      # ... their system ids (default i + 1)
    vehicle_failures: dict = field(default_factory=dict)   # vehicle i > 0 -> a file with failures: for it

    def system_id(self, i: int) -> int:
        return self.system_ids[i] if self.system_ids else i + 1

    def vehicle_homes(self):
        """Every vehicle's home, as the plant computes them from the same arguments."""
        from quadcommon import instances
        from quadcommon.geodesy import DEFAULT_HOME, Home, parse_home
        home0 = parse_home(self.home) if self.home else Home(*DEFAULT_HOME)
        if self.homes:
            return instances.load_homes(self.homes, home0, self.vehicles)
        spacing = instances.DEFAULT_SPACING_M if self.spacing is None else self.spacing
        return instances.grid_homes(home0, self.vehicles, spacing)

    def check(self) -> str | None:
        """Why a world of these vehicles and ports cannot be (bad count, system ids, clashing
        ports), or None. A world of one is checked as it always was: by its processes."""
        from quadcommon import instances
        n = self.vehicles
        why = instances.check_count(n)
        if why or n == 1:
            return why
        if self.system_ids is not None:
            if len(self.system_ids) != n:
                return f"--system-ids lists {len(self.system_ids)} ids for {n} vehicles"
            for sid in self.system_ids:
                why = instances.check_system_id(sid)
                if why:
                    return f"--system-ids: {why}"
            dup = sorted({s for s in self.system_ids if self.system_ids.count(s) > 1})
            if dup:
                return (f"--system-ids: system id {dup[0]} is given twice: a ground station would merge "
                        "the two vehicles into one")
        ranges = {"the GCS port": (self.gcs_port, 1), "the API ports": (self.api_port, n),
                  "the sim ports": (self.sim_port, n)}
        if self.truth_port:
            ranges["the truth port"] = (self.truth_port, 1)
        for what, (base, count) in ranges.items():
            if base == 0 or base + count - 1 > 65535:
                return f"{what} {base}..{base + count - 1} are not all UDP ports (1..65535)"
        names = list(ranges)
        for a in range(len(names)):
            for b in range(a + 1, len(names)):
                (pa, na), (pb, nb) = ranges[names[a]], ranges[names[b]]
                lo, hi = max(pa, pb), min(pa + na, pb + nb) - 1
                if lo <= hi:
                    return (f"{names[a]} {pa}..{pa + na - 1} and {names[b]} {pb}..{pb + nb - 1} clash "
                            f"(port {lo}): with {n} vehicles each instance takes the base port + i")
        return None

    def pick_cpu(self) -> int | None:
        if self.cpu == "none":
            return None
        cpus = sorted(os.sched_getaffinity(0))
        if self.cpu == "auto":
            # Both processes on one core (chosen by sim port, so pairs spread out). At --speed
            # max the two poll for each other on separate cores instead, which measured faster
            # (15x against 11.7x real time here), so this is not the default.
            return cpus[self.sim_port % len(cpus)] if len(cpus) > 1 else None
        return int(self.cpu)


class Sitl:
    """The running pair (or the world of several vehicles and their flight controllers). Use as
    a context manager, or call start() / stop()."""

    def __init__(self, cfg: SitlConfig, monitor: bool = True, log=None):
        self.cfg = cfg
        self.log = log                     # file for the children's output (default: our stderr)
        self.plant: subprocess.Popen | None = None
        self.fcs: list[subprocess.Popen] = []
        self.mon: socket.socket | None = None
        if monitor:
            self.mon = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.mon.bind(("127.0.0.1", 0))
            self.mon.setblocking(False)

    @property
    def fc(self) -> subprocess.Popen | None:
        """Vehicle 0's flight controller (the only one of a pair)."""
        return self.fcs[0] if self.fcs else None

    def commands(self) -> tuple[list[str], list[list[str]]]:
        """The plant's command line and every flight controller's."""
        c = self.cfg
        py = sys.executable
        plant = [py, "-m", "sitl", "--speed", str(c.speed), "--airframe", c.airframe, "--seed", str(c.seed),
                 "--port", str(c.sim_port)]
        if c.vehicles > 1:
            plant += ["--vehicles", str(c.vehicles)]
            if c.spacing is not None:
                plant += ["--spacing", repr(float(c.spacing))]
            if c.homes:
                plant += ["--homes", c.homes]
            for i, path in sorted(c.vehicle_failures.items()):
                plant += ["--failures", f"{i}:{path}"]
        if c.disturbance:
            plant += ["--disturbance", c.disturbance]
        if c.physics_hz:
            plant += ["--physics-hz", str(c.physics_hz)]
        if c.home:
            plant += ["--home", c.home]
        if c.sensors:
            plant += ["--sensors", c.sensors]
        if c.truth_port:
            plant += ["--truth-out", f"udpout:127.0.0.1:{c.truth_port}"]
        if c.failures:
            plant += ["--failures", c.failures]
        plant += c.plant_args
        if c.vehicles == 1:
            return plant, [self._fc_command(None, c.sim_port, c.api_port, c.home)]
        homes = c.vehicle_homes()
        return plant, [self._fc_command(i, c.sim_port + i, c.api_port + i,
                                        f"{h.lat_deg!r},{h.lon_deg!r},{h.alt_m!r}")
                       for i, h in enumerate(homes)]

    def _fc_command(self, instance: int | None, sim_port: int, api_port: int, home: str | None) -> list[str]:
        c = self.cfg
        py = sys.executable
        fc = [py, "-m", "flightstack"]
        if instance is not None:
            fc += ["--instance", str(instance), "--system-id", str(c.system_id(instance))]
        fc += ["--sim", f"udp:127.0.0.1:{sim_port}", "--airframe", c.airframe,
               "--controller", c.controller, "--seed", str(c.seed),
               "--out", f"udpout:127.0.0.1:{c.gcs_port}", "--out", f"udpout:127.0.0.1:{api_port}"]
        if self.mon is not None:
            fc += ["--out", f"udpout:127.0.0.1:{self.mon.getsockname()[1]}"]
        for url in c.extra_out:
            fc += ["--out", url]
        if c.rate_hz:
            fc += ["--rate-hz", str(c.rate_hz)]
        if c.params:
            fc += ["--params", c.params if instance is None else _instance_file(c.params, instance)]
        if home:
            fc += ["--home", home]
        if c.autostart:
            fc += ["--autostart", c.autostart]
        if c.estimator:
            fc += ["--estimator", c.estimator]
        fc += c.fc_args
        return fc

    def start(self) -> None:
        plant_cmd, fc_cmds = self.commands()
        cpu = self.cfg.pick_cpu()
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        out = self.log if self.log is not None else sys.stderr
        err = self.log if self.log is not None else None
        self.plant = subprocess.Popen(plant_cmd, stdout=out, stderr=err, preexec_fn=_child_setup(cpu), env=env)
        for cmd in fc_cmds:
            self.fcs.append(subprocess.Popen(cmd, stdout=out, stderr=err, preexec_fn=_child_setup(cpu), env=env))

    def start_ready(self, timeout_s: float) -> None:
        """start, then wait_ready; RuntimeError with the reason if the pair or world did not
        come up (the caller still stops it, as after any other failure)."""
        self.start()
        why = self.wait_ready(timeout_s)
        if why:
            raise RuntimeError(f"SITL did not start: {why}")

    def names(self) -> list[tuple[str, subprocess.Popen]]:
        """Every process with the name a message gives it."""
        if self.cfg.vehicles == 1:
            return [("sitl (plant)", self.plant), ("flightstack", self.fc)]
        return [("sitl (plant)", self.plant)] + [
            (f"flightstack instance {i} (system id {self.cfg.system_id(i)})", p) for i, p in enumerate(self.fcs)]

    def died(self) -> str | None:
        for name, p in self.names():
            if p is not None and p.poll() is not None:
                return f"{name} exited with code {p.returncode}"
        return None

    def wait_ready(self, timeout_s: float) -> str | None:
        """Wait until every vehicle heartbeats and streams state; returns why not, or None."""
        from pymavlink.dialects.v20 import common as mavlink
        mav = mavlink.MAVLink(None)
        mav.robust_parsing = True
        deadline = time.monotonic() + timeout_s
        want = {self.cfg.system_id(i) for i in range(self.cfg.vehicles)}
        heartbeat: set[int] = set()
        up: set[int] = set()
        seen: dict[int, set[int]] = {}
        while time.monotonic() < deadline:
            why = self.died()
            if why:
                return why
            r, _, _ = select.select([self.mon], [], [], 0.1)
            if not r:
                continue
            try:
                data, addr = self.mon.recvfrom(65535)
            except OSError:
                continue
            for m in mav.parse_buffer(data) or []:
                t = m.get_type()
                sid = m.get_srcSystem()
                seen.setdefault(sid, set()).add(m.get_msgId())
                if t == "HEARTBEAT" and sid in want and m.get_srcComponent() == 1:
                    heartbeat.add(sid)
                elif t == "ATTITUDE" and sid in heartbeat and sid not in up:
                    self._quiet(mav, addr, seen[sid], sid)
                    up.add(sid)
                    if up == want:
                        return None
            mav.buf, mav.buf_index = bytearray(), 0
        if self.cfg.vehicles == 1:
            return f"the vehicle did not come up within {timeout_s:g} s"
        missing = ", ".join(str(s) for s in sorted(want - up))
        return f"the vehicles with system ids {missing} did not come up within {timeout_s:g} s"

    def _quiet(self, mav, addr, ids, system_id: int = 1) -> None:
        """The launcher only watches for the vehicle's heartbeat: turn off every other stream on
        its link, so the flight controller does not encode and send them for nobody."""
        from pymavlink.dialects.v20 import common as mavlink
        me = mavlink.MAVLink(None, srcSystem=255, srcComponent=191)
        for msg_id in sorted(ids - {mavlink.MAVLINK_MSG_ID_HEARTBEAT}):
            cmd = mavlink.MAVLink_command_long_message(system_id, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
                                                       msg_id, -1, 0, 0, 0, 0, 0)
            try:
                self.mon.sendto(cmd.pack(me), addr)
            except OSError:
                pass

    def drain(self) -> None:
        if self.mon is None:
            return
        while True:
            try:
                self.mon.recv(65535)
            except OSError:
                return

    def stop(self, timeout_s: float = 5.0) -> int:
        """Stop every process (SIGTERM, then SIGKILL); returns 0 if all exited cleanly."""
        code = 0
        procs = self.fcs + [self.plant]
        for p in procs:
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs:
            if p is None:
                continue
            try:
                p.wait(timeout_s)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
                code = 1
            if p.returncode not in (0, -signal.SIGTERM):
                code = 1
        if self.mon is not None:
            self.mon.close()
            self.mon = None
        return code

    def __enter__(self) -> "Sitl":
        self.start()
        why = self.wait_ready(30.0)
        if why:
            self.stop()
            raise RuntimeError(f"SITL did not start: {why}")
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def parse(argv):
    from quadcommon.cli import Parser, port, speed
    from flightstack.control.cascade import CASCADES
    p = Parser(prog="scripts/sitl-up", description="Start the plant and the flight controller headless "
               "and wait until the vehicle heartbeats; Ctrl-C or SIGTERM stops both.")
    p.add_argument("--speed", default="1", type=speed, help="1 (real time, default), N (N times faster) or max")
    p.add_argument("--vehicles", type=int, default=1, metavar="N",
                   help="vehicles in one world (default 1): one plant, N flight controllers with PX4's "
                        "instance map (system id i + 1, API port + i, sim port + i)")
    p.add_argument("--spacing", type=float, default=None, metavar="M",
                   help="with --vehicles N: homes on a line east of --home, this far apart (default 5)")
    p.add_argument("--homes", default=None, metavar="FILE",
                   help="with --vehicles N: a YAML file listing every vehicle's home (see python -m sitl --help)")
    p.add_argument("--system-ids", default=None, metavar="ID,ID,...",
                   help="with --vehicles N: the vehicles' system ids (default 1, 2, ..., N)")
    p.add_argument("--airframe", default="iris")
    p.add_argument("--controller", default="smc-aladrc", choices=CASCADES)
    p.add_argument("--disturbance", default=None, help="a disturbance name or .yaml file for the plant")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--gcs-port", type=port, default=14550, help="where QGC / MAVProxy listen (default 14550)")
    p.add_argument("--api-port", type=port, default=14540, help="where MAVSDK / scripts listen (default 14540)")
    p.add_argument("--sim-port", type=port, default=4560, help="the plant's sim-link port (default 4560)")
    p.add_argument("--rate-hz", type=float, default=None, help="control rate (flight controller default 500)")
    p.add_argument("--physics-hz", type=float, default=None, help="physics rate (plant default 1000)")
    p.add_argument("--params", default=None, help="parameter file for the flight controller")
    p.add_argument("--home", default=None, help="LAT,LON,ALT of the local origin")
    p.add_argument("--out", action="append", default=[], help="an extra GCS link for the flight controller")
    p.add_argument("--autostart", default=None, help="mission file the flight controller flies on its own")
    p.add_argument("--signing-key", default=None, metavar="HEX",
                   help="MAVLink 2 signing key (64 hex digits): the vehicle refuses unsigned GCS packets")
    p.add_argument("--sensors", default=None, metavar="PROFILE|FILE",
                   help="the plant's sensor noise profile: none, px4-gz (default), adis16448, harsh, or a .yaml")
    p.add_argument("--estimator", default=None, choices=("ekf", "truth"),
                   help="the flight controller's estimator: ekf (default) or truth (ground truth, for the paper)")
    p.add_argument("--truth-port", type=port, default=None, metavar="PORT",
                   help="the plant sends its ground truth (HIL_STATE_QUATERNION + LOCAL_POSITION_NED, 50 Hz) "
                        "to udp 127.0.0.1:PORT, for logs and metrics; the flight controller never reads it")
    p.add_argument("--failures", action="append", default=[], metavar="[I:]FILE",
                   help="a mission file whose failures: list the plant injects at its simulated times "
                        "into vehicle I (default 0); repeatable")
    p.add_argument("--cpu", default="none", help="pin both processes to one CPU: none (default), auto, or N")
    p.add_argument("--ready-timeout", type=float, default=30.0, help="wall seconds to wait for the vehicle")
    args = p.parse_args(argv)
    if args.cpu not in ("auto", "none"):
        try:
            if int(args.cpu) not in os.sched_getaffinity(0):
                raise ValueError
        except ValueError:
            p.error(f"--cpu must be auto, none or an available CPU number, got {args.cpu!r}")
    if args.system_ids is not None:
        try:
            args.system_ids = [int(x) for x in args.system_ids.split(",")]
        except ValueError:
            p.error(f"--system-ids must be whole numbers separated by commas, got {args.system_ids!r}")
    if args.spacing is not None and not (math.isfinite(args.spacing) and args.spacing >= 0.0):
        p.error(f"--spacing must be a finite number of metres >= 0, got {args.spacing!r}")
    if args.vehicles == 1 and (args.system_ids or args.homes or args.spacing is not None):
        p.error("--system-ids, --homes and --spacing are for a world of several vehicles (--vehicles N)")
    failures, per_vehicle = None, {}
    for spec in args.failures:
        head, sep, rest = spec.partition(":")
        i, path = (int(head), rest) if sep and head.isdigit() else (0, spec)
        if not 0 <= i < args.vehicles:
            p.error(f"--failures {spec}: there is no vehicle {i} in a world of {args.vehicles}")
        if i == 0:
            failures = path
        else:
            per_vehicle[i] = path
    args.failures, args.vehicle_failures = failures, per_vehicle
    return p, args


def config(args) -> SitlConfig:
    return SitlConfig(speed=args.speed, airframe=args.airframe, controller=args.controller,
                      disturbance=args.disturbance, seed=args.seed, gcs_port=args.gcs_port,
                      api_port=args.api_port, sim_port=args.sim_port, rate_hz=args.rate_hz,
                      physics_hz=args.physics_hz, params=args.params, home=args.home,
                      extra_out=args.out, autostart=args.autostart, cpu=args.cpu, sensors=args.sensors,
                      estimator=args.estimator, truth_port=args.truth_port, failures=args.failures,
                      fc_args=["--signing-key", args.signing_key] if args.signing_key else [],
                      vehicles=args.vehicles, spacing=args.spacing, homes=args.homes,
                      system_ids=args.system_ids, vehicle_failures=args.vehicle_failures)


def main(argv=None) -> int:
    p, args = parse(sys.argv[1:] if argv is None else argv)
    cfg = config(args)
    why = cfg.check()
    if why is None and cfg.vehicles > 1:
        try:
            cfg.vehicle_homes()            # the plant reads the same file: say what is wrong with it here
        except ValueError as exc:          # ConfigError too
            why = str(exc)
    if why:
        p.error(why)
    stopping = []

    def _stop(signum, frame):
        stopping.append(signum)

    signal.signal(signal.SIGINT, _stop)
    signal.signal(signal.SIGTERM, _stop)
    sitl = Sitl(cfg)
    sitl.start()
    why = sitl.wait_ready(args.ready_timeout) if not stopping else "stopped"
    if why:
        log(f"error: {why}")
        sitl.stop()
        return 1
    if cfg.vehicles == 1:
        print(f"READY udp:127.0.0.1:{cfg.gcs_port}", flush=True)
        log(f"vehicle up: QGroundControl or MAVProxy on udp {cfg.gcs_port} "
            f"(mavproxy.py --master udpin:127.0.0.1:{cfg.gcs_port}), MAVSDK on udpin://0.0.0.0:{cfg.api_port}; "
            "Ctrl-C stops")
    else:
        for i in range(cfg.vehicles):
            print(f"READY vehicle {i} sysid {cfg.system_id(i)} gcs udp:127.0.0.1:{cfg.gcs_port} "
                  f"api udp:127.0.0.1:{cfg.api_port + i}", flush=True)
        print("READY all", flush=True)
        log(f"{cfg.vehicles} vehicles up: QGroundControl or MAVProxy on udp {cfg.gcs_port} sees them all "
            f"(system ids {', '.join(str(cfg.system_id(i)) for i in range(cfg.vehicles))}); MAVSDK connects one "
            f"System per API port, udpin://0.0.0.0:{cfg.api_port}..{cfg.api_port + cfg.vehicles - 1}; Ctrl-C stops")
    code = 0
    while not stopping:
        why = sitl.died()
        if why:
            log(f"error: {why}")
            code = 1
            break
        try:
            select.select([sitl.mon], [], [], 0.2)
        except InterruptedError:
            pass
        sitl.drain()
    stop_code = sitl.stop()
    if stopping and code == 0 and stop_code != 0:
        code = 1
    log("stopped" if code == 0 else "stopped after a failure")
    return code


if __name__ == "__main__":
    sys.exit(main())
