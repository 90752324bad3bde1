"""scripts/sitl-up: start the plant and the flight controller headless, wait until the vehicle
is up, print how to connect, and stop both cleanly on Ctrl-C or SIGTERM.

Prints exactly one line on stdout, `READY udp:127.0.0.1:<gcs-port>`, once the vehicle heartbeats
and streams state (so CI can wait for it); everything else goes to stderr. Exits non-zero if
either process died.
"""
from __future__ import annotations

import ctypes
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


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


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
    failures: str | None = None         # a mission file whose failures: the plant injects
    plant_args: list = field(default_factory=list)
    fc_args: list = field(default_factory=list)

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
    """The running pair. Use as a context manager, or call start() / stop()."""

    def __init__(self, cfg: SitlConfig, monitor: bool = True, log=None):
        self.cfg = cfg
        self.log = log                     # file for the children's output (default: our stderr)
        self.plant: subprocess.Popen | None = None
        self.fc: subprocess.Popen | None = None
        self.mon: socket.socket | None = None
        if monitor:
            self.mon = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.mon.bind(("127.0.0.1", 0))
            self.mon.setblocking(False)

    def commands(self) -> tuple[list[str], list[str]]:
        c = self.cfg
        py = sys.executable
        plant = [py, "-m", "sitl", "--speed", str(c.speed), "--airframe", c.airframe, "--seed", str(c.seed),
                 "--port", str(c.sim_port)]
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
        fc = [py, "-m", "flightstack", "--sim", f"udp:127.0.0.1:{c.sim_port}", "--airframe", c.airframe,
              "--controller", c.controller, "--seed", str(c.seed),
              "--out", f"udpout:127.0.0.1:{c.gcs_port}", "--out", f"udpout:127.0.0.1:{c.api_port}"]
        if self.mon is not None:
            fc += ["--out", f"udpout:127.0.0.1:{self.mon.getsockname()[1]}"]
        for url in c.extra_out:
            fc += ["--out", url]
        if c.rate_hz:
            fc += ["--rate-hz", str(c.rate_hz)]
        if c.params:
            fc += ["--params", c.params]
        if c.home:
            fc += ["--home", c.home]
        if c.autostart:
            fc += ["--autostart", c.autostart]
        if c.estimator:
            fc += ["--estimator", c.estimator]
        fc += c.fc_args
        return plant, fc

    def start(self) -> None:
        plant_cmd, fc_cmd = self.commands()
        cpu = self.cfg.pick_cpu()
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        out = self.log if self.log is not None else sys.stderr
        err = self.log if self.log is not None else None
        self.plant = subprocess.Popen(plant_cmd, stdout=out, stderr=err, preexec_fn=_child_setup(cpu), env=env)
        self.fc = subprocess.Popen(fc_cmd, stdout=out, stderr=err, preexec_fn=_child_setup(cpu), env=env)

    def died(self) -> str | None:
        for name, p in (("sitl (plant)", self.plant), ("flightstack", self.fc)):
            if p is not None and p.poll() is not None:
                return f"{name} exited with code {p.returncode}"
        return None

    def wait_ready(self, timeout_s: float) -> str | None:
        """Wait until the vehicle heartbeats and streams state; returns why not, or None."""
        from pymavlink.dialects.v20 import common as mavlink
        mav = mavlink.MAVLink(None)
        mav.robust_parsing = True
        deadline = time.monotonic() + timeout_s
        heartbeat = False
        seen: set[int] = set()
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
                seen.add(m.get_msgId())
                if t == "HEARTBEAT" and m.get_srcSystem() == 1 and m.get_srcComponent() == 1:
                    heartbeat = True
                elif t == "ATTITUDE" and heartbeat:
                    self._quiet(mav, addr, seen)
                    return None
            mav.buf, mav.buf_index = bytearray(), 0
        return f"the vehicle did not come up within {timeout_s:g} s"

    def _quiet(self, mav, addr, ids) -> None:
        """The launcher only watches for the vehicle's heartbeat: turn off every other stream on
        its link, so the flight controller does not encode and send them for nobody."""
        from pymavlink.dialects.v20 import common as mavlink
        me = mavlink.MAVLink(None, srcSystem=255, srcComponent=191)
        for msg_id in sorted(ids - {mavlink.MAVLINK_MSG_ID_HEARTBEAT}):
            cmd = mavlink.MAVLink_command_long_message(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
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
        """Stop both (SIGTERM, then SIGKILL); returns 0 if both exited cleanly."""
        code = 0
        for p in (self.fc, self.plant):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in (self.fc, self.plant):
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
    p.add_argument("--failures", default=None, metavar="FILE",
                   help="a mission file whose failures: list the plant injects at its simulated times")
    p.add_argument("--cpu", default="none", help="pin both processes to one CPU: none (default), auto, or N")
    p.add_argument("--ready-timeout", type=float, default=30.0, help="wall seconds to wait for the vehicle")
    args = p.parse_args(argv)
    if args.cpu not in ("auto", "none"):
        try:
            if int(args.cpu) not in os.sched_getaffinity(0):
                raise ValueError
        except ValueError:
            p.error(f"--cpu must be auto, none or an available CPU number, got {args.cpu!r}")
    return args


def main(argv=None) -> int:
    args = parse(sys.argv[1:] if argv is None else argv)
    cfg = SitlConfig(speed=args.speed, airframe=args.airframe, controller=args.controller,
                     disturbance=args.disturbance, seed=args.seed, gcs_port=args.gcs_port,
                     api_port=args.api_port, sim_port=args.sim_port, rate_hz=args.rate_hz,
                     physics_hz=args.physics_hz, params=args.params, home=args.home,
                     extra_out=args.out, autostart=args.autostart, cpu=args.cpu, sensors=args.sensors,
                     estimator=args.estimator, truth_port=args.truth_port, failures=args.failures,
                     fc_args=["--signing-key", args.signing_key] if args.signing_key else [])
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
    print(f"READY udp:127.0.0.1:{cfg.gcs_port}", flush=True)
    log(f"vehicle up: QGroundControl or MAVProxy on udp {cfg.gcs_port} "
        f"(mavproxy.py --master udpin:127.0.0.1:{cfg.gcs_port}), MAVSDK on udpin://0.0.0.0:{cfg.api_port}; "
        "Ctrl-C stops")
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
