"""The evaluation protocol of CONTROL.md: every case, controller, airframe and rate, plus the
paper-literal reproduction mode. `scripts/paper --out DIR` runs it and writes metrics.json,
report.md and the figures.
"""
from __future__ import annotations

import json
import multiprocessing
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from closedloop.cases import CASES, CONTROLLERS, label
from closedloop.metrics import evaluate
from closedloop.report import write_report
from closedloop.runner import Trace, run

PHYSICAL_CASES = ("spiral", "spiral-wind", "step")
FIGURE_RATE_HZ = 500.0


@dataclass(frozen=True)
class RunSpec:
    case: str
    airframe: str
    controller: str
    gain_scale: float
    mode: str
    rate_hz: float
    gains: str | None = None          # None: the airframe's preset (paper-table in literal mode)
    keep_trace: bool = False

    @property
    def label(self) -> str:
        return label(self.controller, self.gain_scale)


def protocol(rates=(250.0, 500.0)) -> list[RunSpec]:
    specs = []
    for rate in rates:
        for af in ("iris", "paper"):
            cases = PHYSICAL_CASES + (("spiral-wind-noyaw",) if af == "paper" else ())
            for case in cases:
                for ctl, scale in CONTROLLERS:
                    keep = af == "iris" and rate == FIGURE_RATE_HZ
                    specs.append(RunSpec(case, af, ctl, scale, "physical", rate, keep_trace=keep))
        for case in PHYSICAL_CASES:
            for ctl, scale in CONTROLLERS:
                specs.append(RunSpec(case, "paper", ctl, scale, "paper-literal", rate,
                                     keep_trace=rate == FIGURE_RATE_HZ))
    # Finding 1: the paper's own gains on the physically coupled vehicle.
    for ctl, scale in CONTROLLERS:
        specs.append(RunSpec("spiral", "paper", ctl, scale, "physical", FIGURE_RATE_HZ, gains="paper-table"))
    return specs


def execute(spec: RunSpec) -> tuple[dict, Trace | None]:
    kw = dict(airframe=spec.airframe, cascade=spec.controller, reference=spec.case,
              control_hz=spec.rate_hz, gain_scale=spec.gain_scale, mode=spec.mode, gains=spec.gains)
    t0 = time.perf_counter()
    tr = run(**kw)
    calm = run(**kw, disturbance="none") if CASES[spec.case].disturbance_t_s is not None else None
    entry = dict(case=spec.case, airframe=spec.airframe, controller=spec.controller,
                 gain_scale=spec.gain_scale, mode=spec.mode, rate_hz=spec.rate_hz,
                 gains=tr.meta["gains"], disturbance_model=tr.meta["disturbance"])
    entry.update(evaluate(tr, spec.case, calm))
    entry["wall_s"] = round(time.perf_counter() - t0, 3)
    return entry, (tr if spec.keep_trace else None)


def run_all(specs: list[RunSpec], jobs: int) -> list[tuple[dict, Trace | None]]:
    if jobs <= 1:
        return [execute(s) for s in specs]
    ctx = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
    with ctx.Pool(jobs) as pool:
        return pool.map(execute, specs, chunksize=1)


def main(argv: list[str] | None = None) -> int:
    from quadcommon.cli import Parser
    p = Parser(prog="scripts/paper", description="Run CONTROL.md's evaluation protocol and write "
               "metrics.json, report.md and figures to DIR.")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                   help="worker processes (default: all cores)")
    p.add_argument("--rates", default="250,500", help="control rates in Hz, comma-separated")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    args = p.parse_args(argv)
    try:
        rates = tuple(float(r) for r in args.rates.split(","))
    except ValueError:
        p.error(f"--rates must be numbers separated by commas, got {args.rates!r}")
    if any(not (r > 0 and 1000.0 / r == int(1000.0 / r)) for r in rates):
        p.error("--rates must divide the 1000 Hz physics rate (e.g. 250,500)")
    if args.jobs < 1:
        p.error("--jobs must be at least 1")
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        p.error(f"cannot create {out}: {exc.strerror}")
    t0 = time.perf_counter()
    specs = protocol(rates)
    results = run_all(specs, args.jobs)
    entries = [e for e, _ in results]
    traces = {(s.case, s.mode, s.label): tr for s, (_, tr) in zip(specs, results) if tr is not None}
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
