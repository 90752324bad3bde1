"""python -m flightstack: the flight controller (see flightstack/app.py).

`--instance i` flies vehicle i of a world of several (`python -m sitl --vehicles N`) with PX4
SITL's instance map (quadcommon.instances): system id i + 1, the sim link to udp 4560 + i, GCS
links to udp 14550 and 14540 + i, vehicle i's home (a line east of the default home, 5 m apart,
as the plant's default), its own seed and its own folder of flight logs. `--sim`, `--out`,
`--system-id`, `--home`, `--seed` and `--log-dir` still say otherwise.
"""
from __future__ import annotations

import sys

from quadcommon import instances
from quadcommon.cli import Parser, positive_float
from quadcommon.geodesy import DEFAULT_HOME, Home, parse_home


def _home(text: str):
    import argparse
    try:
        h = parse_home(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return (h.lat_deg, h.lon_deg, h.alt_m)


def _nonneg(text: str) -> float:
    import argparse
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (v >= 0.0 and v != float("inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return v


def parse(argv):
    from flightstack.control.cascade import CASCADES
    from flightstack.estimator import ESTIMATORS
    p = Parser(prog="python -m flightstack",
               description="The SMC&A-LADRC flight controller. Talks MAVLink to the plant on the sim "
                           "link (lockstep) and to ground stations on its GCS links.")
    p.add_argument("--instance", type=int, default=None, metavar="I",
                   help=f"vehicle I (0..{instances.MAX_VEHICLES - 1}) of a world of several, with PX4's instance "
                        "map: system id I + 1, sim link udp 4560 + I, GCS links udp 14550 and 14540 + I, "
                        "vehicle I's home and seed")
    p.add_argument("--system-id", type=int, default=None, metavar="ID",
                   help=f"MAVLink system id, {instances.MIN_SYSTEM_ID}..{instances.MAX_SYSTEM_ID} "
                        "(default 1, or I + 1 with --instance)")
    p.add_argument("--sim", default=None, metavar="URL",
                   help="where the plant listens (default udp:127.0.0.1:4560, or 4560 + I with --instance)")
    p.add_argument("--out", action="append", metavar="URL",
                   help="a GCS link, udpout:HOST:PORT or udpin:HOST:PORT; repeatable "
                        "(default udpout:127.0.0.1:14550 and udpout:127.0.0.1:14540, or 14540 + I with --instance)")
    p.add_argument("--airframe", default="iris", help="airframe name or .yaml file (default iris)")
    p.add_argument("--controller", default="smc-aladrc", choices=CASCADES, help="cascade (default smc-aladrc)")
    p.add_argument("--gains", default=None, help="gain preset name or .yaml (default: the airframe's)")
    p.add_argument("--rate-hz", type=positive_float, default=500.0, help="control rate (default 500)")
    p.add_argument("--params", default=None, metavar="FILE",
                   help="parameter file (YAML): loaded at start, written on every change")
    p.add_argument("--home", type=_home, default=None, metavar="LAT,LON,ALT",
                   help="geodetic origin of the local frame (default 47.397742,8.545594,488)")
    p.add_argument("--estimator", default="ekf", choices=ESTIMATORS,
                   help="ekf: fly on the sensors through the EKF (default); truth: on the plant's ground "
                        "truth, which the sim link then carries (for reproducing the paper)")
    p.add_argument("--truth-noise-pos", type=_nonneg, default=0.0, metavar="M",
                   help="with --estimator truth: white noise added to the true position (m, default 0)")
    p.add_argument("--truth-noise-att", type=_nonneg, default=0.0, metavar="RAD",
                   help="with --estimator truth: white noise added to the true attitude (rad, default 0)")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the estimator noise (default 0; with --instance, vehicle I's share of it)")
    p.add_argument("--sim-timeout", type=positive_float, default=3.0, metavar="S",
                   help="wall seconds without HIL_SENSOR before the sim link counts as lost (default 3)")
    p.add_argument("--connect-timeout", type=_nonneg, default=30.0, metavar="S",
                   help="wall seconds to wait for the plant's first HIL_SENSOR before giving up "
                        "(default 30; 0 = wait for ever)")
    p.add_argument("--autostart", default=None, metavar="MISSION",
                   help="load this mission file (.yaml, .plan, .waypoints) and fly it on its own at t = 1 s")
    p.add_argument("--log-dir", default=None, metavar="DIR",
                   help="onboard flight logs (a .tlog per armed flight, served over MAVLink's log "
                        "protocol; default $XDG_DATA_HOME/smc-ladrc-sitl/log, ~/.local/share/... without it)")
    p.add_argument("--no-log", action="store_true", help="keep no onboard flight logs")
    p.add_argument("--profile", default=None, metavar="FILE",
                   help="time each phase of the loop (decode, estimator, control, telemetry, waiting ...) and "
                        "write it as JSON to FILE at exit (costs a few us per tick; off by default)")
    p.add_argument("--signing-key", default=None, metavar="HEX",
                   help="MAVLink 2 signing key (64 hex digits): refuse unsigned GCS packets")
    args = p.parse_args(argv)
    if args.signing_key is not None:
        try:
            if len(bytes.fromhex(args.signing_key)) != 32:
                raise ValueError
        except ValueError:
            p.error("--signing-key must be 64 hex digits (32 bytes)")
    why = apply_instance(args)
    if why:
        p.error(why)
    return args


def apply_instance(args) -> str | None:
    """Fill in what --instance implies where nothing more explicit was given; returns why the
    identity or the ports cannot be, or None."""
    i = args.instance
    if i is not None:
        why = instances.check_instance(i)
        if why:
            return f"--instance: {why}"
    n = 0 if i is None else i
    if args.system_id is None:
        args.system_id = instances.system_id(n)
    why = instances.check_system_id(args.system_id)
    if why:
        return f"--system-id: {why}"
    if args.sim is None:
        args.sim = f"udp:127.0.0.1:{instances.sim_port(n)}"
    if not args.out:
        args.out = [f"udpout:127.0.0.1:{instances.GCS_PORT}", f"udpout:127.0.0.1:{instances.api_port(n)}"]
    if i is not None:
        if args.home is None:
            h = instances.instance_home(Home(*DEFAULT_HOME), i)
            args.home = (h.lat_deg, h.lon_deg, h.alt_m)
        args.seed = instances.vehicle_seed(args.seed, i)
        if args.log_dir is None:
            from flightstack.flightlog import default_folder
            args.log_dir = str(default_folder() / f"instance-{i}")
    sim = args.sim.split(":")[-2:]
    for url in args.out:
        if url.startswith("udpout:") and url.split(":")[-2:] == sim:
            return f"--out {url} would send GCS traffic to the sim link's port {sim[1]} (--sim {args.sim})"
    return None


if __name__ == "__main__":
    from flightstack.app import main
    sys.exit(main(parse(sys.argv[1:])))
