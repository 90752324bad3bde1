"""The evaluation protocol of CONTROL.md: every case, controller, airframe and rate, plus the
paper-literal reproduction mode. `scripts/paper --out DIR` runs it and writes metrics.json,
report.md and the figures.

Each physical case is flown twice: on the truth (the controller measures the plant's state, the
paper's assumption) and on the `px4-gz` sensors and the EKF (closedloop.sensing; the filter is
aligned on the known initial state, a documented shortcut). The paper-literal mode stays
truth-only: it reproduces the paper's decoupled model, which has no sensors. A small ablation
flies the LADRC family with the paper's full-order position LESO instead of the reduced-order
observer the presets use (CONTROL.md finding 5), on the truth and on the EKF.
"""
from __future__ import annotations

import json
import multiprocessing
import os
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

from closedloop.cases import CASES, CONTROLLERS, label
from closedloop.metrics import evaluate
from closedloop.report import write_report
from closedloop.runner import Trace, run
from flightstack.control.gains import POSITION_CHANNELS, CascadeGains, load_preset

PHYSICAL_CASES = ("spiral", "spiral-wind", "step")
FIGURE_RATE_HZ = 500.0
ESTIMATORS = ("truth", "ekf")
EKF_SENSORS = "px4-gz"          # the sensor profile of every EKF run (docs/sensors.md)
OBSERVERS = {0: "full-order", 1: "reduced-order"}     # ChannelGains.observer of the position channels
NOISE_ABLATION_M = 0.05         # the white position noise that loses the full-order LESO (CONTROL.md)


@dataclass(frozen=True)
class RunSpec:
    case: str
    airframe: str
    controller: str
    gain_scale: float
    mode: str
    rate_hz: float
    gains: str | None = None          # None: the airframe's preset (paper-table in literal mode)
    estimator: str = "truth"          # "truth": the plant's state; "ekf": EKF_SENSORS and the EKF
    observer: int | None = None       # position observer, 0 full / 1 reduced; None: the preset's
    noise_pos_m: float = 0.0          # white noise added to the true position (truth runs), m
    keep_trace: bool = False

    @property
    def label(self) -> str:
        return label(self.controller, self.gain_scale)

    @property
    def sensors(self) -> str:
        return EKF_SENSORS if self.estimator == "ekf" else "none"


def protocol(rates=(250.0, 500.0), ekf_rates=None) -> list[RunSpec]:
    """Every run of the evaluation. `ekf_rates` (default: `rates`) are the rates whose physical
    cases are flown on the EKF too; the paper-literal mode and the paper-table gains are flown on
    the truth only. The observer ablation runs at FIGURE_RATE_HZ on iris when that rate is in
    `ekf_rates`."""
    ekf_rates = tuple(rates) if ekf_rates is None else tuple(ekf_rates)
    specs = []
    for rate in rates:
        for af in ("iris", "paper"):
            cases = PHYSICAL_CASES + (("spiral-wind-noyaw",) if af == "paper" else ())
            for est in ESTIMATORS if rate in ekf_rates else ("truth",):
                for case in cases:
                    for ctl, scale in CONTROLLERS:
                        keep = af == "iris" and rate == FIGURE_RATE_HZ
                        specs.append(RunSpec(case, af, ctl, scale, "physical", rate, estimator=est,
                                             keep_trace=keep))
        for case in PHYSICAL_CASES:
            for ctl, scale in CONTROLLERS:
                specs.append(RunSpec(case, "paper", ctl, scale, "paper-literal", rate,
                                     keep_trace=rate == FIGURE_RATE_HZ))
    # Finding 1: the paper's own gains on the physically coupled vehicle.
    for ctl, scale in CONTROLLERS:
        specs.append(RunSpec("spiral", "paper", ctl, scale, "physical", FIGURE_RATE_HZ, gains="paper-table"))
    # What the reduced-order position observer buys and costs: the paper's full-order LESO on iris,
    # and both observers in the wind with 50 mm of white position noise (CONTROL.md finding 5).
    ladrc_family = [(c, k) for c, k in CONTROLLERS if c != "pid"]      # PID has no observer
    if FIGURE_RATE_HZ in ekf_rates:
        for est in ESTIMATORS:
            for case in PHYSICAL_CASES:
                for ctl, scale in ladrc_family:
                    specs.append(RunSpec(case, "iris", ctl, scale, "physical", FIGURE_RATE_HZ,
                                         estimator=est, observer=0))
    if FIGURE_RATE_HZ in rates:
        for obs in (1, 0):
            for ctl, scale in ladrc_family:
                specs.append(RunSpec("spiral-wind", "iris", ctl, scale, "physical", FIGURE_RATE_HZ,
                                     observer=obs, noise_pos_m=NOISE_ABLATION_M))
    return specs


def gains_of(spec: RunSpec) -> CascadeGains:
    """The gain preset a spec flies (the runner's default when `gains` is None), with the
    position observer replaced when the spec names one; the name says so."""
    g = load_preset(spec.gains or ("paper-table" if spec.mode == "paper-literal" else spec.airframe))
    if spec.observer is None:
        return g
    chans = {n: (replace(c, observer=spec.observer) if n in POSITION_CHANNELS else c)
             for n, c in g.channels.items()}
    return replace(g, name=f"{g.name}, {OBSERVERS[spec.observer]} LESO", channels=chans)


def execute(spec: RunSpec) -> tuple[dict, Trace | None]:
    g = gains_of(spec)
    kw = dict(airframe=spec.airframe, cascade=spec.controller, reference=spec.case,
              control_hz=spec.rate_hz, gain_scale=spec.gain_scale, mode=spec.mode, gains=g)
    if spec.estimator != "truth":
        kw.update(estimator=spec.estimator, sensors=spec.sensors)
    if spec.noise_pos_m:
        kw.update(noise_pos_m=spec.noise_pos_m)
    t0 = time.perf_counter()
    tr = run(**kw)
    # the calm twin flies on the same sensors and seed: the same noise, so the deviation is the
    # disturbance's
    calm = run(**kw, disturbance="none") if CASES[spec.case].disturbance_t_s is not None else None
    entry = dict(case=spec.case, airframe=spec.airframe, controller=spec.controller,
                 gain_scale=spec.gain_scale, mode=spec.mode, rate_hz=spec.rate_hz,
                 estimator=spec.estimator, sensors=tr.meta["sensors"], noise_pos_m=spec.noise_pos_m,
                 gains=tr.meta["gains"],
                 pos_observer=None if spec.controller == "pid" else OBSERVERS[g.channels["x"].observer],
                 disturbance_model=tr.meta["disturbance"])
    entry.update(evaluate(tr, spec.case, calm))
    entry["wall_s"] = round(time.perf_counter() - t0, 3)
    return entry, (tr if spec.keep_trace else None)


def _cost(spec: RunSpec) -> float:
    """Relative wall time of a spec (measured: an EKF run costs about twice a truth run, a case
    with a disturbance onset flies its calm twin too), to hand out the long runs first."""
    c = CASES[spec.case]
    return (c.duration_s * spec.rate_hz * (2.0 if spec.estimator != "truth" else 1.0)
            * (2.0 if c.disturbance_t_s is not None else 1.0))


def run_all(specs: list[RunSpec], jobs: int) -> list[tuple[dict, Trace | None]]:
    """execute() each spec, on `jobs` processes; results in the order of `specs`."""
    if jobs <= 1:
        return [execute(s) for s in specs]
    order = sorted(range(len(specs)), key=lambda i: -_cost(specs[i]))
    ctx = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    with ctx.Pool(jobs) as pool:
        done = pool.map(execute, [specs[i] for i in order], chunksize=1)
    results = [None] * len(specs)
    for i, r in zip(order, done):
        results[i] = r
    return results


def main(argv: list[str] | None = None) -> int:
    from quadcommon.cli import Parser
    p = Parser(prog="scripts/paper", description="Run CONTROL.md's evaluation protocol and write "
               "metrics.json, report.md and figures to DIR.")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="worker processes (default: all cores)")
    p.add_argument("--rates", default="250,500", help="control rates in Hz, comma-separated")
    p.add_argument("--ekf-rates", default=None, metavar="RATES",
                   help=f"rates whose physical cases are also flown on {EKF_SENSORS} sensors and the EKF "
                        "(default: every rate of --rates; 'none' for the truth only)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    args = p.parse_args(argv)

    def rate_list(text, flag):
        try:
            rs = tuple(float(r) for r in text.split(","))
        except ValueError:
            p.error(f"{flag} must be numbers separated by commas, got {text!r}")
        if any(not (r > 0 and 1000.0 / r == int(1000.0 / r)) for r in rs):
            p.error(f"{flag} must divide the 1000 Hz physics rate (e.g. 250,500)")
        return rs

    rates = rate_list(args.rates, "--rates")
    if args.ekf_rates is None:
        ekf_rates = rates
    elif args.ekf_rates.strip().lower() == "none":
        ekf_rates = ()
    else:
        ekf_rates = rate_list(args.ekf_rates, "--ekf-rates")
        if not set(ekf_rates) <= set(rates):
            p.error("--ekf-rates must be among --rates")
    if args.jobs < 1:
        p.error("--jobs must be at least 1")
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        p.error(f"cannot create {out}: {exc.strerror}")
    t0 = time.perf_counter()
    specs = protocol(rates, ekf_rates)
    results = run_all(specs, args.jobs)
    entries = [e for e, _ in results]
    traces = {(s.case, s.mode, s.label, s.estimator): tr for s, (_, tr) in zip(specs, results)
              if tr is not None}
    (out / "metrics.json").write_text(json.dumps(entries, indent=1))
    write_report(out / "report.md", entries)
    figures = []
    if not args.no_plots:
        from closedloop.plots import paper_figures
        figures = paper_figures(out, traces)
    wall = time.perf_counter() - t0
    print(f"{len(entries)} runs in {wall:.1f} s -> {out}/metrics.json, {out}/report.md, "
          f"{len(figures)} figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
