"""`python -m sitl`: the plant process (docs/sim-link.md).

`--vehicles N` simulates N vehicles in one world, vehicle i on the sim-link port `--port` + i
with its own home (a line east of `--home`, `--spacing` apart, or a `--homes` file), its own
seed (quadcommon.instances.vehicle_seed: vehicle 0 keeps `--seed`) and its own failures
(`--failures i:FILE`; a plain `--failures FILE` is vehicle 0's). The disturbance is the world's:
each vehicle gets the same field (eq. 38, steady wind and steps are functions of time alone);
gusts, the turbulence on top of it, are each vehicle's own draw from its seed (local turbulence
decorrelates over the few metres between vehicles), unless the file fixes their seed.

Wrong arguments and unusable airframe, disturbance, homes or failure files exit with code 2 and
one line on stderr; see sitl.app for the other exit codes.
"""
from __future__ import annotations

import argparse
import math
import sys

from quadcommon import instances
from quadcommon.airframe import load_airframe
from quadcommon.cli import Parser, fail, port, positive_float
from quadcommon.config import ConfigError, load_file
from quadcommon.failures import load_schedule
from quadcommon.geodesy import DEFAULT_HOME, Home, parse_home
from sitl import app, disturbances
from sitl.sensor_profile import DEFAULT_PROFILE, load_profile, profile_names

PROG = "sitl"


def speed(text: str) -> float | None:
    """`max` (None: no pacing) or a positive finite number of simulated seconds per wall second."""
    if text.strip().lower() == "max":
        return None
    try:
        return positive_float(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected a positive number or max, got {text!r}") from None


def non_negative_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v >= 0.0):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return v


def home(text: str) -> Home:
    try:
        return parse_home(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser() -> Parser:
    p = Parser(prog=PROG, description="The simulated quadrotors behind the sim links: one world, "
               "in lockstep with one flight controller per vehicle over UDP (docs/sim-link.md).")
    p.add_argument("--vehicles", type=int, default=1, metavar="N",
                   help=f"vehicles in the world, 1..{instances.MAX_VEHICLES} (default 1); vehicle i's sim "
                        "link is on --port + i, and its flight controller is `python -m flightstack --instance i`")
    p.add_argument("--airframe", default="iris", help="built-in airframe name or .yaml file (default iris)")
    p.add_argument("--disturbance", default="none", metavar="NAME|FILE",
                   help=f"{', '.join(disturbances.NAMES)}, or a .yaml file with a disturbance: entry "
                        "(default none)")
    p.add_argument("--seed", type=int, default=0, help="seed of sensor noise and gusts (default 0)")
    p.add_argument("--port", type=port, default=4560, help="UDP port to bind on 127.0.0.1 (default 4560; "
                   "0 picks a free one, printed on stderr); with --vehicles N, vehicle i's is this + i "
                   "(0: each picks a free one)")
    p.add_argument("--physics-hz", type=positive_float, default=1000.0, help="physics rate (default 1000)")
    p.add_argument("--speed", type=speed, default=1.0, metavar="1|N|max",
                   help="simulated seconds per wall second, or max: as fast as the flight controller "
                        "answers, polling for its answers (default 1)")
    p.add_argument("--home", type=home, default=Home(*DEFAULT_HOME), metavar="LAT,LON,ALT",
                   help="geodetic home (vehicle 0's): degrees, degrees, metres AMSL (default %s)"
                        % ",".join(str(v) for v in DEFAULT_HOME))
    p.add_argument("--spacing", type=non_negative_float, default=instances.DEFAULT_SPACING_M, metavar="M",
                   help="with --vehicles N: the homes stand on a line east of --home, this far apart "
                        f"(default {instances.DEFAULT_SPACING_M:g} m)")
    p.add_argument("--homes", default=None, metavar="FILE",
                   help="with --vehicles N: a YAML file whose homes: list gives every vehicle's home, "
                        "{lat_deg, lon_deg, alt_m} or an offset {east_m, north_m, up_m} from --home")
    p.add_argument("--gps-warmup", type=non_negative_float, default=0.0, metavar="SECONDS",
                   help="simulated seconds without a GPS fix after start (default 0)")
    p.add_argument("--sensors", default=DEFAULT_PROFILE, metavar="PROFILE|FILE",
                   help=f"sensor noise profile: {', '.join(profile_names())}, or a .yaml file "
                        f"(docs/sensors.md; default {DEFAULT_PROFILE})")
    p.add_argument("--no-noise", action="store_true", help="exact sensor readings: the same as --sensors none")
    p.add_argument("--fc-timeout", type=positive_float, default=5.0, metavar="SECONDS",
                   help="wall seconds without the awaited actuator message before giving up (default 5)")
    p.add_argument("--stats", metavar="FILE", help="write run statistics as JSON to FILE at exit")
    p.add_argument("--profile", action="store_true",
                   help="time each phase of the lockstep step (physics, sensors, codec, waiting) into "
                        "--stats' \"profile\" (costs a few us per step; off by default)")
    p.add_argument("--truth-out", action="append", default=[], metavar="URL",
                   help="send the ground truth (HIL_STATE_QUATERNION + LOCAL_POSITION_NED) to this UDP "
                        "address, udpout:HOST:PORT; repeatable. The flight controller never reads it")
    p.add_argument("--truth-hz", type=positive_float, default=50.0, metavar="HZ",
                   help="rate of the ground-truth output (default 50)")
    p.add_argument("--failures", action="append", default=[], metavar="[I:]FILE",
                   help="a mission (or any YAML) file whose failures: list is injected at its simulated "
                        "times into vehicle I (default 0); repeatable")
    return p


def truth_addr(text: str) -> tuple[str, int]:
    parts = text.split(":")
    if len(parts) == 3 and parts[0] in ("udpout", "udp"):
        parts = parts[1:]
    if len(parts) != 2 or not parts[1].isdigit() or not 0 < int(parts[1]) < 65536:
        raise ValueError(f"--truth-out must be udpout:HOST:PORT, got {text!r}")
    return (parts[0] or "127.0.0.1", int(parts[1]))


def failure_files(specs: list[str], n: int) -> dict[int, tuple]:
    """--failures [I:]FILE, repeatable -> {vehicle: its schedule} (several files for one vehicle
    add up)."""
    out: dict[int, list] = {}
    for spec in specs:
        head, sep, rest = spec.partition(":")
        if sep and head.isdigit():
            i, path = int(head), rest
            if not 0 <= i < n:
                raise ValueError(f"--failures {spec}: there is no vehicle {i} in a world of {n}")
        else:
            i, path = 0, spec
        out.setdefault(i, []).extend(load_schedule(load_file(path)))
    return {i: tuple(sorted(v, key=lambda x: x.t_s)) for i, v in out.items()}


def options(args: argparse.Namespace) -> app.Options:
    """Options from parsed arguments; raises ConfigError or ValueError with a one-line reason."""
    n = args.vehicles
    why = instances.check_count(n) or instances.check_port_range(args.port, n, "--port")
    if args.port == 0:
        why = instances.check_count(n)      # 0: every vehicle picks a free port of its own
    if why:
        raise ValueError(why)
    if args.homes and n == 1:
        raise ValueError("--homes is for a world of several vehicles (--vehicles N); one takes --home")
    homes = (instances.load_homes(args.homes, args.home, n) if args.homes
             else instances.grid_homes(args.home, n, args.spacing))
    failures = failure_files(args.failures, n)
    disturbance = disturbances.load(args.disturbance, args.seed)
    fleet = []
    for i in range(n):
        seed = instances.vehicle_seed(args.seed, i)
        fleet.append(app.VehicleOptions(
            home=homes[i], seed=seed, port=args.port + i if args.port else 0, failures=failures.get(i, ()),
            disturbance=disturbance if i == 0 else disturbances.load(args.disturbance, seed)))
    return app.Options(
        airframe=load_airframe(args.airframe),
        disturbance=disturbance,
        seed=args.seed, port=args.port, physics_hz=args.physics_hz, speed=args.speed,
        home=args.home, gps_warmup_s=args.gps_warmup,
        sensors=load_profile("none" if args.no_noise else args.sensors),
        fc_timeout_s=args.fc_timeout, stats_path=args.stats, profile=args.profile,
        truth_out=tuple(truth_addr(u) for u in args.truth_out), truth_hz=args.truth_hz,
        failures=failures.get(0, ()), fleet=tuple(fleet))


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        opts = options(args)
    except (ConfigError, ValueError) as exc:
        fail(PROG, str(exc).splitlines()[0] if str(exc) else type(exc).__name__)
    return app.run(opts)


if __name__ == "__main__":
    sys.exit(main())
