"""scripts/bench, in-process part: cost of one control step per cascade, of one plant RK4 step,
and the real-time factor of the in-process spiral (500 Hz control, 1 kHz physics).

Figures are printed, not asserted: they depend on the machine. Targets (issue 2): the full
cascade at 30 us or less per step, the in-process spiral at 50x real time or more on one core.
"""
from __future__ import annotations

import statistics
import time

from flightstack.control.cascade import CASCADES, Cascade, Measurement
from flightstack.control.gains import load_preset
from quadcommon.airframe import load_airframe
from closedloop.cases import spiral
from closedloop.runner import run
from sitl.plant import Plant


def _recorded_inputs(n: int = 2000):
    """Measurements and references of a real spiral flight, so the timed steps take the same
    branches (saturation, clipping) a flight does."""
    tr = run("iris", "smc-aladrc", "spiral", duration_s=n / 500.0)
    meas = [Measurement(tuple(tr.pos[k].tolist()), tuple(tr.vel[k].tolist()),
                        tuple(tr.att[k].tolist()), (0.0, 0.0, 0.0)) for k in range(len(tr.t))]
    refs = [spiral(float(t)) for t in tr.t]   # plain floats: numpy scalars are 10x slower
    return meas, refs


def control_step_us(kind: str, meas, refs, repeats: int = 30) -> float:
    af = load_airframe("iris")
    ctl = Cascade(af, load_preset("iris"), kind, 500.0)
    samples = []
    for _ in range(repeats):
        ctl.reset(meas[0])
        t0 = time.perf_counter()
        for m, r in zip(meas, refs):
            ctl.update(m, r)
        samples.append((time.perf_counter() - t0) / len(meas) * 1e6)
    return statistics.median(samples)


def plant_step_us(repeats: int = 30, n: int = 2000) -> float:
    af = load_airframe("iris")
    cmd = [af.hover_thrust_n / af.thrust_max_n] * 4
    samples = []
    for _ in range(repeats):
        p = Plant(af, ground=False)
        p.motors.reset(af.hover_thrust_n)
        t0 = time.perf_counter()
        for _ in range(n):
            p.step(cmd)
        samples.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(samples)


def inprocess_rtf(kind: str, repeats: int = 3) -> float:
    best = 0.0
    for _ in range(repeats):
        t0 = time.perf_counter()
        tr = run("iris", kind, "spiral", control_hz=500.0, physics_hz=1000.0)
        wall = time.perf_counter() - t0
        best = max(best, (tr.t[-1] + 0.002) / wall)
    return best


def report() -> dict:
    meas, refs = _recorded_inputs()
    out = {}
    print("in-process (one core, pure-Python floats)")
    for kind in CASCADES:
        us = control_step_us(kind, meas, refs)
        rtf = inprocess_rtf(kind)
        out[kind] = dict(control_step_us=us, inprocess_rtf=rtf)
        print(f"  {kind:11s} control step {us:6.1f} us (median)   in-process spiral "
              f"{rtf:5.1f}x real time (500 Hz control, 1 kHz physics)")
    ps = plant_step_us()
    out["plant_step_us"] = ps
    print(f"  plant step (motors + disturbance + RK4 + checks) {ps:5.1f} us (median)")
    return out


if __name__ == "__main__":
    report()
