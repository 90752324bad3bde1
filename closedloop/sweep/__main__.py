"""scripts/sweep SPEC.yaml --out DIR (or python -m closedloop.sweep): run a sweep or Monte Carlo
study and write DIR/results.jsonl, DIR/summary.md, DIR/summary.json and figures.

Exit codes: 0 done (diverged and failed runs are results, not failures); 1 the engine could not
start or the sweep was stopped; 2 a bad spec or bad arguments (one line naming the file, line and
field).
"""
from __future__ import annotations

import os
import signal
import sys

from quadcommon.cli import Parser, fail
from quadcommon.config import ConfigError

PROG = "scripts/sweep"


def _positive_int(text: str) -> int:
    import argparse
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {v}")
    return v


def parse(argv):
    p = Parser(prog=PROG, description="Run a sweep or Monte Carlo study of the closed loop from a spec "
               "file (docs/sweeps.md). Results are appended to DIR/results.jsonl as runs finish; an "
               "interrupted sweep resumes where it stopped, and a finished one re-run does no work.")
    p.add_argument("spec", help="sweep spec (YAML), e.g. sweeps/robustness.yaml")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (created; reused to resume)")
    p.add_argument("--engine", choices=("pool", "ray", "serial"), default="pool",
                   help="pool: a local process pool on all cores (default); ray: a Ray cluster "
                   "(needs the ray extra); serial: this process only")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="with --engine ray: 'auto' (the cluster this machine belongs to) or host:port; "
                   "default: start a local Ray instance for this sweep")
    p.add_argument("--ray-pip", action="store_true",
                   help="with --engine ray: have Ray install numpy, scipy and pyyaml on the workers")
    p.add_argument("--jobs", type=_positive_int, default=None,
                   help="worker processes for the pool / CPUs of a local Ray (default: all cores; "
                   "half of them with --sitl, whose runs are two processes each)")
    p.add_argument("--sitl", action="store_true",
                   help="fly every run through the real SITL pair over MAVLink (mission tests)")
    p.add_argument("--limit", type=_positive_int, default=None, help="fly at most N of the pending runs")
    p.add_argument("--dry-run", action="store_true", help="print the resolved runs and the CPU estimate, fly nothing")
    p.add_argument("--batch", type=_positive_int, default=None, help="runs per task (default: automatic)")
    p.add_argument("--retry-errors", action="store_true", help="fly again the runs whose outcome was an error")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    if args.address and args.engine != "ray":
        p.error("--address needs --engine ray")
    if args.ray_pip and args.engine != "ray":
        p.error("--ray-pip needs --engine ray")
    return p, args


def dry_run(spec, runs, store, runner: str, jobs: int) -> None:
    from closedloop.sweep.driver import cpu_estimate_s, pending
    from closedloop.sweep.progress import duration
    todo = pending(runs, store)
    todo_keys = {r.key for r in todo}
    print("key\tstate\tcontroller\tcase\tdraw\tseed\taxes\tgains")
    for r in runs:
        p = r.params
        axes = " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in p["axes"].items())
        gains = " ".join(f"{k}={v:g}" for k, v in p["gains"])
        state = "todo" if r.key in todo_keys else "done"
        print(f"{r.key}\t{state}\t{p['controller']}\t{p['case']}\t{p['draw']}\t{p['seed']}\t{axes or '-'}\t{gains or '-'}")
    cpu = sum(cpu_estimate_s(r) for r in todo)
    print(f"{len(runs)} runs ({len(todo)} to fly, {len(runs) - len(todo)} already done), {runner}; "
          f"about {duration(cpu)} of CPU, about {duration(cpu / max(1, jobs))} on {jobs} workers "
          f"({len(spec.controllers)} controllers x {len(spec.cases)} cases x {spec.draws} draws"
          + "".join(f" x {len(a.values)} {a.name}" for a in spec.grid_axes)
          + (f"; {len(spec.points())} grid points after exclude" if spec.exclude else "") + ")")


def main(argv=None) -> int:
    p, args = parse(sys.argv[1:] if argv is None else argv)
    from closedloop.sweep.spec import load_spec
    runner = "sitl" if args.sitl else "in-process"
    try:
        spec = load_spec(args.spec)
        runs = spec.runs(runner)
    except ConfigError as exc:
        fail(PROG, str(exc))
    cores = os.cpu_count() or 1
    jobs = args.jobs or (max(1, cores // 2) if args.sitl else cores)
    if args.dry_run:
        from closedloop.sweep.store import Store
        dry_run(spec, runs, Store(args.out), runner, jobs)
        return 0
    from closedloop.sweep.driver import run_sweep
    from closedloop.sweep.engines import EngineError

    def on_term(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, on_term)
    log = (lambda msg: None) if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    try:
        outcome = run_sweep(spec, args.out, runner=runner, engine=args.engine, jobs=jobs, address=args.address,
                            limit=args.limit, batch=args.batch, retry_errors=args.retry_errors,
                            plots=not args.no_plots, progress=not args.quiet, pip_deps=args.ray_pip, log=log)
    except EngineError as exc:
        fail(PROG, str(exc), 1)
    except OSError as exc:
        fail(PROG, f"{exc.filename or args.out}: {exc.strerror}", 1)
    except KeyboardInterrupt:
        sys.stderr.write(f"\n{PROG}: stopped; results so far are in {args.out}/results.jsonl "
                         "(run the same command again to resume)\n")
        return 1
    s = outcome.summary
    print(f"{spec.name}: {s['done']}/{s['runs']} runs ({outcome.flown} flown now, {outcome.skipped} reused); "
          f"outcomes " + ", ".join(f"{v} {k}" for k, v in s["outcomes"].items()))
    for g in s["groups"]:
        if len(s["groups"]) > 1 and not g["group"].get("all"):
            continue
        for c, per in g["controllers"].items():
            st = per[s["primary"]]
            print(f"  {c:16s} {s['primary']} median {_show(st['median'], s['primary'])}, p95 "
                  f"{_show(st['p95'], s['primary'])}, worst {_show(st['worst'], s['primary'])}, "
                  f"lost {st['diverged']}/{st['runs']}" + (f", errors {st['errors']}" if st["errors"] else ""))
        for c in g["paired"]:
            lo, hi = c["ci95"]
            print(f"  {c['a']} better than {c['b']} in {c['a_better']}/{c['pairs']} draws; median ratio "
                  f"{_ratio(c['median_ratio'])} [{_ratio(lo)}, {_ratio(hi)}]")
    print(f"results in {args.out}/: results.jsonl, summary.md, summary.json"
          + ("" if args.no_plots else f", {len(outcome.figures)} figures"))
    return 0


def _show(v, metric: str) -> str:
    from closedloop.sweep.worker import METRICS
    if isinstance(v, str):
        return {"inf": "inf", "nan": "-"}.get(v, v)
    return f"{1000 * v:.3g} mm" if METRICS[metric][0] == "m" else f"{v:.3g}"


def _ratio(v) -> str:
    return v if isinstance(v, str) else f"{v:.3f}"


if __name__ == "__main__":
    sys.exit(main())
