"""Metrics of CONTROL.md's evaluation protocol, computed from runner traces.

Definitions (also printed in the report):
- every error is of the TRUE state (the plant's: the trace's pos/vel/att), never of what the
  controller measured (est_pos/est_vel/est_att), so a run flown on an estimator is judged by where
  the vehicle went, not by where it thought it was;
- tracking: RMSE and maximum error per axis against the raw reference, over two windows: t > 2 s
  (CONTROL.md's protocol) and t > 5 s (after the start-up transient: the vehicle starts at rest
  while the spiral starts moving, and the first seconds hold most of the calm spiral's error);
  metrics.json keys rmse_m/max_err_m (t > 2 s) and rmse_from_5s_m/max_err_from_5s_m (t > 5 s);
- steps: for each reference step, the time after it until the error stays inside 2 % of the step
  size (and inside 5 cm), and the overshoot in % of the step size, measured up to the next event
  (next step or disturbance onset); None when it has not settled by then;
- disturbance: the peak deviation of each axis from the same flight without the disturbance
  after its onset, and the time until every axis is back within 5 cm of that flight for good;
- actuators: peak motor thrust, fraction of ticks with any saturation, effort = integral of
  the sum of squared motor thrusts;
- estimation (runs flown on an estimator only): RMS of the estimate's error against the truth
  over t > 2 s, per axis: position (m), velocity (m/s), attitude roll/pitch/yaw (deg), and the
  3-D norms of the position and velocity errors.
"""
from __future__ import annotations

import math

import numpy as np

from closedloop.cases import CASES
from closedloop.runner import Trace

AXES = ("x", "y", "z")
T_FROM_S = 2.0          # CONTROL.md's tracking window: t > 2 s
T_LATE_S = 5.0          # the second window, after the start-up transient


def _f(v) -> float | None:
    v = float(v)
    return None if not math.isfinite(v) else round(v, 6)


def error_stats(e: np.ndarray) -> tuple[dict, dict]:
    """RMSE and maximum absolute error per axis of errors e (n, 3), plus their norms: the
    RMSE vector's length and the largest error vector's length."""
    rmse = np.sqrt(np.mean(e * e, axis=0))
    mx = np.max(np.abs(e), axis=0)
    r = {a: _f(rmse[i]) for i, a in enumerate(AXES)}
    m = {a: _f(mx[i]) for i, a in enumerate(AXES)}
    r["norm"] = _f(np.sqrt(np.sum(rmse * rmse)))
    m["norm"] = _f(np.max(np.sqrt(np.sum(e * e, axis=1))))
    return r, m


def tracking(tr: Trace, t_from: float = T_FROM_S) -> tuple[dict, dict]:
    m = tr.t > t_from
    if not m.any():
        nan = {a: None for a in AXES}
        return nan, nan
    r, mx = error_stats(tr.error[m])
    r.pop("norm")
    mx.pop("norm")
    return r, mx


def settling_time(t: np.ndarray, x: np.ndarray, target: float, band: float) -> float | None:
    """Time from t[0] until x stays within `band` of target; None if it is outside at the end."""
    out = np.abs(x - target) > band
    if not out.any():
        return 0.0
    last = int(np.nonzero(out)[0][-1])
    if last == len(x) - 1:
        return None
    return float(t[last + 1] - t[0])


def step_metrics(tr: Trace, times: tuple[float, ...], end_s: float, level) -> list[dict]:
    out = []
    events = list(times[1:]) + [end_s]
    for k, t0 in enumerate(times):
        t1 = events[k]
        m = (tr.t >= t0) & (tr.t < t1)
        if m.sum() < 2:
            continue
        start = level(t0 - 1e-9) if t0 > 0.0 else 0.0
        target = level(t0)
        size = target - start
        for i, a in enumerate(AXES):
            x = tr.pos[m, i]
            over = (x - target) / size if size != 0.0 else np.zeros_like(x)
            out.append(dict(
                t=t0, axis=a,
                settle_2pct_s=_opt(settling_time(tr.t[m], x, target, 0.02 * abs(size))),
                settle_5cm_s=_opt(settling_time(tr.t[m], x, target, 0.05)),
                overshoot_pct=_f(max(0.0, float(np.max(over))) * 100.0)))
    return out


def _opt(v):
    return None if v is None else round(v, 4)


def disturbance_metrics(tr: Trace, calm: Trace, t_d: float) -> dict:
    n = min(len(tr.t), len(calm.t))
    m = tr.t[:n] >= t_d
    if not m.any():
        return dict(peak_dev_m={a: None for a in AXES}, recover_5cm_s=None)
    dev = np.abs(tr.pos[:n][m] - calm.pos[:n][m])
    peak = dev.max(axis=0)
    worst = dev.max(axis=1)
    t = tr.t[:n][m]
    out = worst > 0.05
    if not out.any():
        rec = 0.0
    else:
        last = int(np.nonzero(out)[0][-1])
        rec = None if last == len(t) - 1 else float(t[last + 1] - t_d)
    return dict(peak_dev_m={a: _f(peak[i]) for i, a in enumerate(AXES)}, recover_5cm_s=_opt(rec))


def actuator_metrics(tr: Trace) -> dict:
    if len(tr.t) < 2:
        return dict(peak_thrust_n=None, sat_fraction=None, effort_n2s=None)
    dt = float(tr.t[1] - tr.t[0])
    return dict(peak_thrust_n=_f(np.max(np.abs(tr.thrust_n))),
                sat_fraction=_f(np.mean(tr.saturated)),
                effort_n2s=_f(np.sum(tr.thrust_n ** 2) * dt))


def estimation_metrics(tr: Trace, t_from: float = T_FROM_S) -> dict | None:
    """RMS error of what the controller measured (est_*) against the true state over t > t_from:
    position (m) and velocity (m/s) per axis with their 3-D norms, attitude per angle (deg,
    wrapped). None when the window is empty or the trace has no estimate."""
    if tr.est_pos is None or len(tr.est_pos) != len(tr.t):
        return None
    m = tr.t > t_from
    if not m.any():
        return None
    dp = tr.est_pos[m] - tr.pos[m]
    dv = tr.est_vel[m] - tr.vel[m]
    da = (tr.est_att[m] - tr.att[m] + math.pi) % (2.0 * math.pi) - math.pi
    rms = lambda d: np.sqrt(np.mean(d * d, axis=0))
    p, v, a = rms(dp), rms(dv), np.degrees(rms(da))
    out = dict(pos_m={ax: _f(p[i]) for i, ax in enumerate(AXES)},
               vel_m_s={ax: _f(v[i]) for i, ax in enumerate(AXES)},
               att_deg={ax: _f(a[i]) for i, ax in enumerate(("roll", "pitch", "yaw"))})
    out["pos_m"]["norm"] = _f(np.sqrt(np.sum(p * p)))
    out["vel_m_s"]["norm"] = _f(np.sqrt(np.sum(v * v)))
    return out


def evaluate(tr: Trace, case: str, calm: Trace | None = None) -> dict:
    """One metrics.json entry (without the run's identity keys, which the caller adds). Tracking
    is reported over both windows (rmse_m/max_err_m: t > 2 s; rmse_from_5s_m/max_err_from_5s_m:
    t > 5 s); `estimation` is filled for a run flown on an estimator (meta estimator != truth)."""
    c = CASES[case]
    rmse, mx = tracking(tr, T_FROM_S)
    rmse5, mx5 = tracking(tr, T_LATE_S)
    flown_on_estimate = tr.meta.get("estimator", "truth") != "truth"
    entry = dict(diverged=tr.diverged, status=tr.status, rmse_m=rmse, max_err_m=mx,
                 rmse_from_5s_m=rmse5, max_err_from_5s_m=mx5, steps=[],
                 disturbance=dict(peak_dev_m={a: None for a in AXES}, recover_5cm_s=None),
                 estimation=estimation_metrics(tr) if flown_on_estimate else None)
    if c.steps:
        end = c.disturbance_t_s if c.disturbance_t_s is not None else c.duration_s
        from closedloop.cases import step_level
        entry["steps"] = step_metrics(tr, c.steps, end, step_level)
    if c.disturbance_t_s is not None and calm is not None:
        entry["disturbance"] = disturbance_metrics(tr, calm, c.disturbance_t_s)
    entry.update(actuator_metrics(tr))
    return entry
