"""One sweep run, as a worker executes it: resolved parameters in, a small outcome record out
(never a trace). Pure function of the parameters, so any engine, on any machine, gives the same
record (apart from the timing fields).

Outcomes: `ok`; `diverged` (the vehicle was lost: the runner stopped the flight, or a SITL
mission did not complete), with the reason; `error` (the run raised), with the exception. None of
them stops the sweep.
"""
from __future__ import annotations

import functools
import math
import time

from quadcommon.airframe import Airframe, load_airframe
from closedloop.cases import CASES, step_level
from closedloop.metrics import actuator_metrics, disturbance_metrics, step_metrics, tracking
from closedloop.sweep import axes as ax
from closedloop.sweep.gainset import build
from sitl import disturbances

# name -> (unit, definition); errors are of the true position (not the noisy measurement)
# against the raw reference. Every metric is computed for every in-process run (they are
# cheap) except the disturbance ones, which fly a calm twin and so only when a spec asks.
METRICS = {
    "rmse_m": ("m", "3-D RMS position error over t > 2 s (SITL: the mission's tracking window)"),
    "rmse5_m": ("m", "3-D RMS position error over t > 5 s (after the start-up transient)"),
    "rmse_x_m": ("m", "x RMS error over t > 2 s"),
    "rmse_y_m": ("m", "y RMS error over t > 2 s"),
    "rmse_z_m": ("m", "z RMS error over t > 2 s"),
    "max_err_m": ("m", "largest single-axis error over t > 2 s (SITL: the 3-D error in the window)"),
    "sat_fraction": ("", "fraction of control ticks with a saturated motor"),
    "effort_n2s": ("N^2 s", "integral of the sum of squared motor thrusts"),
    "peak_thrust_n": ("N", "peak motor thrust"),
    "settle_2pct_s": ("s", "x settling time into 2 % of the first step (step cases)"),
    "overshoot_pct": ("%", "x overshoot of the first step (step cases)"),
    "peak_dev_m": ("m", "peak x deviation after the disturbance onset from the calm twin flight"),
    "recover_5cm_s": ("s", "time after the disturbance onset until back within 5 cm of the calm twin"),
}
SITL_METRICS = ("rmse_m", "max_err_m")
TWIN_METRICS = ("peak_dev_m", "recover_5cm_s")


@functools.lru_cache(maxsize=8)
def _nominal(name: str) -> Airframe:
    return load_airframe(name)


def execute(params: dict) -> dict:
    """Fly one run; returns {outcome, reason, metrics, wall_s, cpu_s}."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        if params["runner"] == "sitl":
            from closedloop.sweep.sitlrun import fly_one
            outcome, reason, metrics = fly_one(params)
        else:
            outcome, reason, metrics = fly_in_process(params)
    except Exception as exc:      # a recorded outcome, never the end of the sweep
        outcome, reason, metrics = "error", f"{type(exc).__name__}: {exc}", {}
    return dict(outcome=outcome, reason=reason, metrics=metrics,
                wall_s=round(time.perf_counter() - t0, 4), cpu_s=round(time.process_time() - c0, 4))


def execute_batch(batch: list[tuple[str, dict]]) -> list[tuple[str, dict]]:
    """[(key, params)] -> [(key, result)]: the unit of work an engine ships to a worker."""
    return [(key, execute(params)) for key, params in batch]


def disturbance_for(case: str, values: dict, seed: int, calm_twin: bool = False):
    """The case's own disturbance, with its eq. 38 wind replaced by `wind_scale` when that axis
    is set (on a case without wind, the wind is added). The calm twin keeps the wind and drops
    the event disturbance (the step) whose effect the twin measures."""
    own = CASES[case].disturbance
    if "wind_scale" not in values:
        return disturbances.from_name("none" if calm_twin else own, seed)
    k = float(values["wind_scale"])
    parts = []
    if k > 0.0:
        parts.append(disturbances.Eq38Wind(scale=k, yaw=own != "eq38-noyaw",
                                           name="eq38-noyaw" if own == "eq38-noyaw" else "eq38"))
    if own not in ("none", "eq38", "eq38-noyaw") and not calm_twin:
        parts.insert(0, disturbances.from_name(own, seed))
    if not parts:
        return disturbances.Calm()
    return parts[0] if len(parts) == 1 else disturbances.Combined(parts)


def fly_in_process(params: dict) -> tuple[str, str, dict]:
    from closedloop.runner import run
    values = params["axes"]
    case = params["case"]
    nominal = _nominal(params["airframe"])
    plant_af = ax.perturb(nominal, values)
    ctl_af = nominal if params["controller_model"] == "nominal" else plant_af
    gains = build(params["preset"] or ctl_af.name, tuple((p, v) for p, v in params["gains"]))
    seed = params["seed"]
    kw = dict(airframe=plant_af, cascade=params["cascade"], reference=case,
              control_hz=params["rate_hz"], physics_hz=params["physics_hz"],
              duration_s=params["duration_s"], seed=seed, gain_scale=params["gain_scale"],
              gains=gains, controller_airframe=ctl_af, **ax.run_keywords(values))
    tr = run(disturbance=disturbance_for(case, values, seed), **kw)
    m = trace_metrics(tr, case)
    if params.get("calm_twin") and CASES[case].disturbance_t_s is not None:
        calm = run(disturbance=disturbance_for(case, values, seed, calm_twin=True), **kw)
        d = disturbance_metrics(tr, calm, CASES[case].disturbance_t_s)
        m["peak_dev_m"] = d["peak_dev_m"]["x"]
        m["recover_5cm_s"] = d["recover_5cm_s"]
    if tr.status != "ok":
        t_end = float(tr.t[-1]) if len(tr.t) else 0.0
        return "diverged", f"{tr.status} at t = {t_end:.2f} s", m
    return "ok", "", m


def trace_metrics(tr, case: str) -> dict:
    rmse, mx = tracking(tr, 2.0)
    rmse5, _ = tracking(tr, 5.0)
    m = dict(rmse_m=_norm(rmse), rmse5_m=_norm(rmse5), rmse_x_m=rmse["x"], rmse_y_m=rmse["y"],
             rmse_z_m=rmse["z"],
             max_err_m=None if None in mx.values() else max(mx.values()))
    m.update(actuator_metrics(tr))
    c = CASES[case]
    if c.steps:
        end = c.disturbance_t_s if c.disturbance_t_s is not None else c.duration_s
        first = [s for s in step_metrics(tr, c.steps, end, step_level) if s["t"] == c.steps[0] and s["axis"] == "x"]
        if first:
            m["settle_2pct_s"] = first[0]["settle_2pct_s"]
            m["overshoot_pct"] = first[0]["overshoot_pct"]
    return m


def _norm(per_axis: dict) -> float | None:
    v = list(per_axis.values())
    if None in v:
        return None
    return round(math.sqrt(sum(x * x for x in v)), 9)
