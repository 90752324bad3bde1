"""python -m closedloop: fly one in-process closed loop and print its figures.

    python -m closedloop --case spiral --controller smc-aladrc --airframe iris
"""
from __future__ import annotations

import json
import sys
import time

from quadcommon.cli import Parser, fail, positive_float
from quadcommon.config import ConfigError


def main(argv: list[str] | None = None) -> int:
    from closedloop.cases import CASES
    from closedloop.runner import MODES
    from flightstack.control.cascade import CASCADES
    from sitl.disturbances import NAMES
    p = Parser(prog="python -m closedloop", description="Fly one in-process closed loop (plant + "
               "cascade in simulated time, no sockets) and print its metrics.")
    p.add_argument("--case", default="spiral", choices=sorted(CASES), help="reference case (default spiral)")
    p.add_argument("--airframe", default="iris", help="airframe name or .yaml file (default iris)")
    p.add_argument("--controller", default="smc-aladrc", choices=CASCADES)
    p.add_argument("--gain-scale", type=positive_float, default=1.0,
                   help="multiplies the position PD gains (LADRC x1.3 baseline: 1.3)")
    p.add_argument("--gains", default=None, help="gain preset name or .yaml file (default: the airframe's)")
    p.add_argument("--disturbance", default=None,
                   help=f"one of {', '.join(NAMES)} or a .yaml file (default: the case's own)")
    p.add_argument("--mode", default="physical", choices=MODES)
    p.add_argument("--rate-hz", type=positive_float, default=500.0, help="control rate (default 500)")
    p.add_argument("--physics-hz", type=positive_float, default=1000.0, help="physics rate (default 1000)")
    p.add_argument("--duration", type=positive_float, default=None, help="simulated seconds (default: the case's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--estimator", default="truth", choices=("truth", "ekf"),
                   help="fly on the plant's truth (default) or on sensors and the EKF")
    p.add_argument("--sensors", default="px4-gz", metavar="PROFILE|FILE",
                   help="sensor profile for --estimator ekf (default px4-gz; docs/sensors.md)")
    p.add_argument("--json", action="store_true", help="print the metrics entry as JSON")
    args = p.parse_args(argv)
    from closedloop.metrics import evaluate
    from closedloop.runner import run
    from sitl import disturbances
    try:
        dist = disturbances.load(args.disturbance, args.seed) if args.disturbance else None
        kw = dict(airframe=args.airframe, cascade=args.controller, reference=args.case,
                  control_hz=args.rate_hz, physics_hz=args.physics_hz, duration_s=args.duration,
                  seed=args.seed, gain_scale=args.gain_scale, mode=args.mode, gains=args.gains)
        sensing = dict(estimator="ekf", sensors=args.sensors) if args.estimator == "ekf" else {}
        t0 = time.perf_counter()
        tr = run(disturbance=dist, **kw, **sensing)
        wall = time.perf_counter() - t0
        calm = run(disturbance="none", **kw, **sensing) if CASES[args.case].disturbance_t_s is not None else None
    except (ConfigError, ValueError) as exc:
        fail(p.prog, str(exc))
    entry = evaluate(tr, args.case, calm)
    if args.json:
        print(json.dumps(dict(tr.meta, **entry), indent=1))
        return 0 if not tr.diverged else 1
    m = tr.meta
    print(f"{args.case}: {m['controller']} (gain scale {m['gain_scale']:g}, gains {m['gains']}) on "
          f"{m['airframe']}, {m['mode']}, control {m['rate_hz']:g} Hz, physics {m['physics_hz']:g} Hz, "
          f"disturbance {m['disturbance']}")
    print(f"  status {tr.status}; {tr.t[-1] + 1.0 / args.rate_hz:.1f} s simulated in {wall:.2f} s wall "
          f"({(tr.t[-1] + 1.0 / args.rate_hz) / wall:.0f}x real time)")
    r, e = entry["rmse_m"], entry["max_err_m"]
    if r["x"] is not None:
        print("  RMSE (t > 2 s)      x {:.1f} mm  y {:.1f} mm  z {:.1f} mm".format(*(1000 * r[a] for a in "xyz")))
        print("  max error (t > 2 s) x {:.1f} mm  y {:.1f} mm  z {:.1f} mm".format(*(1000 * e[a] for a in "xyz")))
    for st in entry["steps"]:
        if st["axis"] == "x":
            s2 = "not settled" if st["settle_2pct_s"] is None else f"{st['settle_2pct_s']:.2f} s"
            print(f"  step at {st['t']:g} s, x: 2 % settling {s2}, overshoot {st['overshoot_pct']:.1f} %")
    d = entry["disturbance"]
    if d["peak_dev_m"]["x"] is not None:
        print(f"  disturbance: peak x deviation {1000 * d['peak_dev_m']['x']:.1f} mm, back within 5 cm "
              f"after {d['recover_5cm_s']} s")
    print(f"  peak motor thrust {entry['peak_thrust_n']:.3g} N, saturated {100 * entry['sat_fraction']:.1f} % "
          f"of ticks, effort {entry['effort_n2s']:.0f} N^2 s")
    if args.estimator == "ekf":
        from closedloop.sensing import estimation_errors
        est = estimation_errors(tr)
        if est:
            print(f"  estimation ({m['sensors']} sensors, EKF, t > 2 s): roll/pitch {est['roll_pitch_deg']:.3f} deg, "
                  f"yaw {est['yaw_deg']:.3f} deg, velocity {est['vel_m_s']:.3f} m/s, horizontal position "
                  f"{est['pos_h_m']:.3f} m, height {est['height_m']:.3f} m")
    return 0 if not tr.diverged else 1


if __name__ == "__main__":
    sys.exit(main())
