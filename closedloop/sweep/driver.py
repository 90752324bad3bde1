"""Running a sweep: resolve the spec, skip what DIR already holds, fly the rest on an engine,
append results as they arrive, then write the summary and the figures."""
from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

from closedloop.sweep import analysis, axes, engines
from closedloop.sweep.progress import Progress
from closedloop.sweep.spec import Run, Spec
from closedloop.sweep.store import Store, code_fingerprint

# CPU seconds per control tick and per physics step of an in-process run (measured by
# closedloop.bench_sweep on the development machine: about 0.4 CPU s for a 20 s spiral)
CPU_PER_TICK_S = 25e-6
CPU_PER_PHYSICS_STEP_S = 8e-6
CPU_PER_TICK_EKF_S = 55e-6          # the sensors and the EKF on top (about 1.0 CPU s for the spiral)
SITL_WALL_PER_SIM_S = 1.0 / 12.0     # the pair at --speed max flies about 12x real time
SITL_SETUP_S = 6.0                   # launch, readiness, upload, landing


@dataclass
class Outcome:
    runs: int            # in the spec
    flown: int           # by this call
    skipped: int         # already in DIR
    summary: dict | None
    figures: list


def cpu_estimate_s(run: Run) -> float:
    p = run.params
    if p["runner"] == "sitl":
        dur = p["duration_s"] or 60.0
        return 2.0 * (SITL_SETUP_S + dur * SITL_WALL_PER_SIM_S)      # two processes
    dur = p["duration_s"]
    tick = CPU_PER_TICK_S + (CPU_PER_TICK_EKF_S if axes.on_ekf(p["axes"]) else 0.0)
    one = dur * (p["rate_hz"] * tick + p["physics_hz"] * CPU_PER_PHYSICS_STEP_S)
    return one * (2.0 if p.get("calm_twin") else 1.0)


def pending(runs: list[Run], store: Store, retry_errors: bool = False) -> list[Run]:
    out = []
    for r in runs:
        rec = store.get(r.key)
        if rec is None or (retry_errors and rec["outcome"] == "error"):
            out.append(r)
    return out


def record(run: Run, result: dict, code: str) -> dict:
    return dict(key=run.key, pair=run.pair, params=run.params, code=code, **result)


def run_sweep(spec: Spec, out_dir, *, runner: str = "in-process", engine: str = "pool",
              jobs: int | None = None, address: str | None = None, limit: int | None = None,
              batch: int | None = None, retry_errors: bool = False, plots: bool = True,
              progress: bool = True, pip_deps: bool = False, log=print) -> Outcome:
    out = Path(out_dir)
    runs = spec.runs(runner)
    out.mkdir(parents=True, exist_ok=True)
    store = Store(out)
    code = code_fingerprint()
    if store.torn:
        log(f"sweep: ignored {store.torn} torn line(s) in {store.path} (those runs fly again)")
    others = sorted({rec.get("code") for k, rec in store.records.items()} - {code, None})
    if others:
        log(f"sweep: note: {out} holds results flown by other code ({', '.join(others)}; now {code}); "
            "they are reused as they are: use a new --out to fly everything with this code")
    todo = pending(runs, store, retry_errors)
    skipped = len(runs) - len(todo)
    if limit is not None:
        todo = todo[:limit]
    try:
        shutil.copyfile(spec.source, out / "spec.yaml")
    except (OSError, shutil.SameFileError):
        pass
    flown = 0
    if todo:
        eng = engines.make(engine, jobs, address, pip_deps)
        size = batch or engines.batch_size(len(todo), eng.workers, eng.name)
        by_key = {r.key: r for r in todo}
        work = engines.batches([(r.key, r.params) for r in todo], size)
        bar = Progress(len(todo), enabled=progress)
        log(f"sweep: {len(todo)} runs to fly ({skipped} already in {out}), {eng.name} engine, "
            f"{eng.workers} workers, {size} runs per task")
        store.open()
        try:
            for results in eng.run(work):
                store.append([record(by_key[k], res, code) for k, res in results])
                flown += len(results)
                bar.update(len(results))
        finally:
            bar.close()
            store.close()
            eng.close()
    else:
        log(f"sweep: nothing to fly: all {len(runs)} runs are in {out}")
    summary = analysis.summarize(spec, runs, store)
    analysis.write(out, summary, runner, spec.source)
    figs = []
    if plots:
        from closedloop.sweep.plots import figures
        figs = figures(out, spec, runs, store)
    return Outcome(len(runs), flown, skipped, summary, figs)
