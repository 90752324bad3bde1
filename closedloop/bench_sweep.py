"""scripts/bench, sweep part: what a sweep costs on this machine.

- runs per core-hour in process: CPU time of the 20 s spiral-wind run (500 Hz control, 1 kHz
  physics) on one core, on the true state and on the px4-gz sensors through the EKF;
- the overhead per run of the pool and of a local Ray instance against a bare serial loop over
  the same runs (one worker each, so the difference is the machinery, not parallelism: task
  shipping, result records, the JSONL store, the summary; engine start-up is given apart);
- the wall time of sweeps/robustness.yaml here: estimated from the first figures, quoted from
  the run measured earlier (MEASURED_ROBUSTNESS, with its command), or flown
  (`robustness=True`: tens of minutes on 2 cores).

Figures are printed, not asserted: they depend on the machine and its load.

    python -m closedloop.bench_sweep [--robustness]      (scripts/bench --sweep [--robustness])
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# sweeps/robustness.yaml as flown for the README's sweep section (quoted by report(), which
# cannot spend half an hour on it by default): /usr/bin/time's wall and user+system figures
MEASURED_ROBUSTNESS = dict(
    command="scripts/sweep sweeps/robustness.yaml --out out/robustness --jobs 2",
    runs=1600, wall_s=1717.0, cpu_s=1363.0,
    where="the 2-core development machine, shared with other work: load average 4 to 9")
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
  sensors: {sensors}
metrics: [sat_fraction]
"""


def _spec(tmp: Path, duration: float, draws: int, sensors: str = "truth"):
    from closedloop.sweep import load_spec
    p = tmp / f"bench-{duration:g}-{draws}-{sensors}.yaml"
    p.write_text(SHORT.format(duration=duration, draws=draws, sensors=sensors))
    return load_spec(p)


def cpu_per_run_s(repeats: int = 3, sensors: str = "truth") -> float:
    """CPU seconds of one 20 s in-process run (median of a few); sensors "px4-gz" flies on the
    simulated sensors and the EKF."""
    from closedloop.sweep.worker import execute
    with tempfile.TemporaryDirectory() as tmp:
        runs = _spec(Path(tmp), 20.0, repeats, sensors).runs()[::2]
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
    cpu_ekf = cpu_per_run_s(sensors="px4-gz")
    out["cpu_per_run_s"], out["cpu_per_run_ekf_s"] = cpu, cpu_ekf
    out["runs_per_core_hour"], out["runs_per_core_hour_ekf"] = 3600.0 / cpu, 3600.0 / cpu_ekf
    print(f"  in process: {cpu:.3f} CPU s per 20 s spiral-wind run = {3600.0 / cpu:,.0f} runs per core-hour "
          f"on the true state; {cpu_ekf:.3f} CPU s = {3600.0 / cpu_ekf:,.0f} per core-hour on the px4-gz "
          "sensors and the EKF")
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
    from closedloop.sweep import axes, load_spec
    runs = load_spec(ROOT / "sweeps" / "robustness.yaml").runs()
    n = len(runs)
    n_ekf = sum(axes.on_ekf(r.params["axes"]) for r in runs)
    est = ((n - n_ekf) * cpu + n_ekf * cpu_ekf) / cores
    out["robustness_runs"] = n
    out["robustness_estimate_s"] = est
    print(f"  sweeps/robustness.yaml: {n} runs ({n_ekf} on the EKF), about {est / 60:.0f} min wall on "
          f"{cores} idle cores (estimate from the figures above)")
    m = MEASURED_ROBUSTNESS
    if m["wall_s"] is not None:
        print(f"  sweeps/robustness.yaml, measured earlier ({m['where']}): {m['runs']} runs in "
              f"{m['wall_s'] / 60:.0f} min wall, {m['cpu_s'] / 60:.0f} CPU-minutes, with `{m['command']}`")
    if robustness:
        wall, n = robustness_wall_s()
        out["robustness_wall_s"] = wall
        print(f"  sweeps/robustness.yaml, measured now: {n} runs in {wall / 60:.1f} min wall on {cores} cores "
              "(pool, plots included)")
    else:
        print("  (scripts/bench --sweep --robustness flies it here now)")
    return out


if __name__ == "__main__":
    import sys
    from quadcommon.cli import Parser
    p = Parser(prog="python -m closedloop.bench_sweep", description="Sweep cost figures on this machine.")
    p.add_argument("--robustness", action="store_true", help="fly sweeps/robustness.yaml for its wall time (minutes)")
    args = p.parse_args(sys.argv[1:])
    report(args.robustness)
