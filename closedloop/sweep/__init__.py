"""Sweeps and Monte Carlo studies of the closed loop: one spec file, a local process pool by
default, a Ray cluster when one machine is not enough (docs/sweeps.md).

    from closedloop.sweep import load_spec, run_sweep
    spec = load_spec("sweeps/robustness.yaml")
    outcome = run_sweep(spec, "out/robustness")          # engine="ray", address="auto", ...

Modules, one job each: spec (read, check, resolve runs), axes (what an axis does to a flight),
gainset (gain overrides), worker (one run -> metrics), engines (serial / pool / ray), store
(content-addressed JSON Lines), analysis (summary.json / summary.md), plots, sitlrun (--sitl),
progress, driver (the loop that ties them), __main__ (the command line).
"""
from closedloop.sweep.driver import run_sweep
from closedloop.sweep.spec import load_spec

__all__ = ["load_spec", "run_sweep"]
