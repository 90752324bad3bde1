"""python -m flightstack: the flight controller (see flightstack/app.py)."""
from __future__ import annotations

import sys

from quadcommon.cli import Parser, positive_float
from quadcommon.geodesy import parse_home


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
    p.add_argument("--sim", default="udp:127.0.0.1:4560", metavar="URL",
                   help="where the plant listens (default udp:127.0.0.1:4560)")
    p.add_argument("--out", action="append", metavar="URL",
                   help="a GCS link, udpout:HOST:PORT or udpin:HOST:PORT; repeatable "
                        "(default udpout:127.0.0.1:14550 and udpout:127.0.0.1:14540)")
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
    p.add_argument("--seed", type=int, default=0, help="seed of the estimator noise (default 0)")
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
    p.add_argument("--signing-key", default=None, metavar="HEX",
                   help="MAVLink 2 signing key (64 hex digits): refuse unsigned GCS packets")
    args = p.parse_args(argv)
    if args.signing_key is not None:
        try:
            if len(bytes.fromhex(args.signing_key)) != 32:
                raise ValueError
        except ValueError:
            p.error("--signing-key must be 64 hex digits (32 bytes)")
    return args


if __name__ == "__main__":
    from flightstack.app import main
    sys.exit(main(parse(sys.argv[1:])))
