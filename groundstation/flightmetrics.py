"""Metrics of a flown mission file, from the aligned telemetry rows (groundstation/flightlog.py):
tracking over the part of the flight that follows the mission's reference, and for step
missions how well each level is held. The error statistics are closedloop.metrics's."""
from __future__ import annotations

import math

import numpy as np

from quadcommon import mission as mi
from quadcommon.frames import ned_to_enu
from closedloop.metrics import error_stats


def tracking_window(plan, flight: dict, settle_s: float) -> tuple[float, float]:
    """From the first item after the takeoff (plus settle_s) to the end of the last position
    item's hold: the part of the flight that tracks the mission's reference."""
    reached = flight["reached"]
    items = plan.items
    pos_items = [k for k, it in enumerate(items) if it.command in (mi.NAV_WAYPOINT, mi.NAV_LOITER_TIME)]
    if not pos_items or pos_items[0] not in reached:
        return flight["t_start"], flight["t_end"]
    first, last = pos_items[0], pos_items[-1]
    t0 = reached[first] + settle_s
    # a spline's reference ends at its last point; what follows is the stop, not tracking
    hold = 0.0 if plan.trajectory == "timed-spline" else items[last].param1
    t1 = reached.get(last, flight["t_end"]) + hold
    return t0, max(t0, t1)


def metrics(plan, flight: dict, rows: list, settle_s: float) -> dict:
    t0, t1 = tracking_window(plan, flight, settle_s)
    # An empty window (the holds end before settle_s is over) measures nothing: no figures, not
    # the one sample that happens to fall on its instant.
    win = [r for r in rows if t0 <= r["t_s"] <= t1 and not math.isnan(r["x_ref_m"])] if t1 > t0 else []
    out = dict(mission=plan.name, source=plan.source, trajectory=plan.trajectory, items=len(plan.items),
               completed=flight["complete"], disarmed=flight["disarmed"],
               t_start_s=flight["t_start"], t_end_s=flight["t_end"],
               reached={str(k): round(v, 3) for k, v in sorted(flight["reached"].items())},
               window_s=[round(t0, 3), round(t1, 3)], samples=len(win))
    if win:
        err = np.array([(r["x_m"] - r["x_ref_m"], r["y_m"] - r["y_ref_m"], r["z_m"] - r["z_ref_m"]) for r in win])
        out["rmse_m"], out["max_err_m"] = error_stats(err)
        true = [r for r in win if "x_true_m" in r]
        if true:           # what the vehicle really did against the reference
            err = np.array([(r["x_true_m"] - r["x_ref_m"], r["y_true_m"] - r["y_ref_m"],
                             r["z_true_m"] - r["z_ref_m"]) for r in true])
            out["rmse_true_m"], out["max_err_true_m"] = error_stats(err)
    est = estimation(rows)
    if est:
        out["estimation"] = est
    if plan.trajectory == "timed-step":
        out["levels"] = level_metrics(plan, flight, rows)
    return out


def estimation(rows: list) -> dict | None:
    """The estimate against the plant's truth over the whole flight: RMS and max of the
    horizontal and vertical position, velocity and attitude errors."""
    true = [r for r in rows if "ex_m" in r]
    if not true:
        return None
    a = lambda keys: np.array([[r[k] for k in keys] for r in true if all(k in r for k in keys)])
    out = dict(samples=len(true))
    for name, keys in (("pos_h_m", ("ex_m", "ey_m")), ("pos_v_m", ("ez_m",)),
                       ("vel_m_s", ("evx_m_s", "evy_m_s", "evz_m_s")),
                       ("roll_pitch_deg", ("eroll_deg", "epitch_deg")), ("yaw_deg", ("eyaw_deg",))):
        e = a(keys)
        if e.size == 0:
            continue
        n = np.sqrt(np.sum(e * e, axis=1)) if e.shape[1] > 1 and name != "roll_pitch_deg" else np.abs(e).max(axis=1)
        rms = float(np.sqrt(np.mean(e * e) * (e.shape[1] if name != "roll_pitch_deg" else 1)))
        out[name] = dict(rms=round(rms, 6), max=round(float(n.max()), 6))
    return out


def level_metrics(plan, flight, rows) -> list:
    """For each step level: the largest error over the last 40 % of its hold (settled?)."""
    out = []
    reached = flight["reached"]
    for k, it in enumerate(plan.items):
        if it.command != mi.NAV_WAYPOINT or k not in reached:
            continue
        t_end = reached[k] + it.param1
        t_from = t_end - 0.4 * it.param1
        target = ned_to_enu((it.x, it.y, it.z)) if it.frame == mi.FRAME_LOCAL_NED else None
        win = [r for r in rows if t_from <= r["t_s"] <= t_end]
        if target is None or not win:
            continue
        worst = max(max(abs(r["x_m"] - target[0]), abs(r["y_m"] - target[1]), abs(r["z_m"] - target[2]))
                    for r in win)
        lv = dict(seq=k, target_m=list(target), from_s=round(t_from, 3), to_s=round(t_end, 3), max_err_m=worst)
        true = [r for r in win if "x_true_m" in r]
        if true:
            lv["max_err_true_m"] = max(max(abs(r["x_true_m"] - target[0]), abs(r["y_true_m"] - target[1]),
                                           abs(r["z_true_m"] - target[2])) for r in true)
        out.append(lv)
    return out
