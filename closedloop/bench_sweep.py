"""scripts/bench, sweep part: what a sweep costs on this machine.

- runs per core-hour in process: CPU time of the 20 s spiral-wind run (500 Hz control, 1 kHz
  physics) on one core;
- the overhead per run of the pool and of a local Ray instance against a bare serial loop over
  the same runs (one worker each, so the difference is the machinery, not parallelism: task
  shipping, result records, the JSONL store, the summary; engine start-up is given apart);
- the wall time of sweeps/robustness.yaml here: estimated from the first figure, or flown
  (`robustness=True`, several minutes).

Figures are printed, not asserted: they depend on the machine and its load.

    python -m closedloop.bench_sweep [--robustness]
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SHORT = """\
name: bench
cases: [spiral-wind]
duration_s: {duration}
controllers: [smc-aladrc, ladrc]
draws: {draws}
seed: 9
axes:
  mass_scale: {{uniform: [0.8, 1.2]}}
  wind_scale: {{uniform: [0.0, 0.3]}}
metrics: [sat_fraction]
"""


def _spec(tmp: Path, duration: float, draws: int):
    from closedloop.sweep import load_spec
    p = tmp / f"bench-{duration:g}-{draws}.yaml"
    p.write_text(SHORT.format(duration=duration, draws=draws))
    return load_spec(p)


def cpu_per_run_s(repeats: int = 3) -> float:
    """CPU seconds of one 20 s in-process run (median of a few)."""
    from closedloop.sweep.worker import execute
    with tempfile.TemporaryDirectory() as tmp:
        runs = _spec(Path(tmp), 20.0, repeats).runs()[::2]
    cpus = sorted(execute(r.params)["cpu_s"] for r in runs)
    return cpus[len(cpus) // 2]


def overhead_per_run_s(engine: str, n_draws: int = 30, duration: float = 1.0) -> dict:
    """(engine wall - bare loop wall) / runs, one worker, short runs; plus engine start-up."""
    from closedloop.sweep import engines, run_sweep
    from closedloop.sweep.worker import fly_in_process
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        spec = _spec(tmp, duration, n_draws)
        runs = spec.runs()
        t0 = time.perf_counter()
        for r in runs:
            fly_in_process(r.params)
        bare = time.perf_counter() - t0
        t0 = time.perf_counter()
        eng = engines.make(engine, 1)
        eng.close()
        startup = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_sweep(spec, tmp / engine, engine=engine, jobs=1, plots=False, progress=False, log=lambda m: None)
        wall = time.perf_counter() - t0
    n = len(runs)
    return dict(runs=n, bare_s=bare, engine_s=wall, startup_s=startup,
                per_run_ms=1000.0 * (wall - bare) / n, per_run_after_startup_ms=1000.0 * (wall - startup - bare) / n)


def robustness_wall_s() -> tuple[float, int]:
    from closedloop.sweep import load_spec, run_sweep
    with tempfile.TemporaryDirectory() as tmp:
        spec = load_spec(ROOT / "sweeps" / "robustness.yaml")
        t0 = time.perf_counter()
        out = run_sweep(spec, Path(tmp) / "robustness", plots=True, progress=False, log=lambda m: None)
        return time.perf_counter() - t0, out.runs


def report(robustness: bool = False) -> dict:
    out = {}
    cores = os.cpu_count() or 1
    print("sweeps (closedloop.sweep)")
    cpu = cpu_per_run_s()
    out["cpu_per_run_s"] = cpu
    out["runs_per_core_hour"] = 3600.0 / cpu
    print(f"  in process: {cpu:.3f} CPU s per 20 s spiral-wind run = {3600.0 / cpu:,.0f} runs per core-hour")
    engines = ["pool"]
    try:
        import ray  # noqa: F401
        engines.append("ray")
    except ImportError:
        print("  ray: not installed (pip install -e '.[ray]'), no Ray figures")
    for name in engines:
        o = overhead_per_run_s(name)
        out[f"{name}_overhead"] = o
        print(f"  {name:4s} overhead against a bare serial loop (1 worker, {o['runs']} runs of 1 s): "
              f"{o['per_run_ms']:.1f} ms per run including start-up, "
              f"{o['per_run_after_startup_ms']:.1f} ms after it (start-up {o['startup_s']:.2f} s)")
    from closedloop.sweep import load_spec
    n = len(load_spec(ROOT / "sweeps" / "robustness.yaml").runs())
    est = n * cpu / cores
    out["robustness_runs"] = n
    out["robustness_estimate_s"] = est
    if robustness:
        wall, n = robustness_wall_s()
        out["robustness_wall_s"] = wall
        print(f"  sweeps/robustness.yaml: {n} runs in {wall:.0f} s wall on {cores} cores "
              f"(pool, plots included; estimate was {est:.0f} s)")
    else:
        print(f"  sweeps/robustness.yaml: {n} runs, about {est:.0f} s wall on {cores} cores "
              "(estimate; --robustness flies it)")
    return out


if __name__ == "__main__":
    import sys
    from quadcommon.cli import Parser
    p = Parser(prog="python -m closedloop.bench_sweep", description="Sweep cost figures on this machine.")
    p.add_argument("--robustness", action="store_true", help="fly sweeps/robustness.yaml for its wall time (minutes)")
    args = p.parse_args(sys.argv[1:])
    report(args.robustness)
