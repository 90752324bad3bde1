"""The flight as the ground station recorded it: telemetry aligned in simulated time, and the
CSV of it. All rows are in ENU (the frame of the mission files and plots). With the plant's
ground truth (groundstation/truth.py) each row also holds the true state and the estimate's
error against it (`ex_m` ... = estimate minus truth)."""
from __future__ import annotations

import csv
import math
from pathlib import Path

from quadcommon.frames import ned_to_enu, quat_to_euler, wrap_pi
from groundstation.client import Gcs
from groundstation.truth import TruthListener

TRUTH_MATCH_S = 0.011          # a truth sample this close in time describes the same instant


def samples(gcs: Gcs, since: int = 0, truth: TruthListener | None = None):
    """Aligned rows: the estimate (LOCAL_POSITION_NED) and reference (POSITION_TARGET_LOCAL_NED)
    at the same simulated times, in ENU, with the latest attitude, LESO estimates and motor
    outputs, and (given the truth) the true state at that time."""
    with gcs.lock:
        ms = gcs._since(since)
    ref = {}
    for m in ms:
        if m.get_type() == "POSITION_TARGET_LOCAL_NED":
            ref[m.time_boot_ms] = m
    rows = []
    att = leso = motors = None
    for m in ms:
        t = m.get_type()
        if t == "ATTITUDE":
            att = m
        elif t == "DEBUG_VECT" and m.name == "LESO_NED":
            leso = m
        elif t == "SERVO_OUTPUT_RAW":
            motors = m
        elif t == "LOCAL_POSITION_NED":
            r = ref.get(m.time_boot_ms)
            pos = ned_to_enu((m.x, m.y, m.z))
            vel = ned_to_enu((m.vx, m.vy, m.vz))
            rp = ned_to_enu((r.x, r.y, r.z)) if r is not None else (math.nan,) * 3
            row = dict(t_s=m.time_boot_ms / 1000.0, x_m=pos[0], y_m=pos[1], z_m=pos[2],
                       vx_m_s=vel[0], vy_m_s=vel[1], vz_m_s=vel[2],
                       x_ref_m=rp[0], y_ref_m=rp[1], z_ref_m=rp[2])
            if att is not None:
                row.update(roll_deg=math.degrees(att.roll), pitch_deg=math.degrees(att.pitch),
                           heading_deg=math.degrees(att.yaw) % 360.0)
            if leso is not None:
                d = ned_to_enu((leso.x, leso.y, leso.z))
                row.update(leso_x_m_s2=d[0], leso_y_m_s2=d[1], leso_z_m_s2=d[2])
            if motors is not None:
                for i in range(4):
                    row[f"motor{i + 1}_pwm"] = getattr(motors, f"servo{i + 1}_raw")
            if truth is not None:
                _add_truth(row, truth, att, gcs.target)
            rows.append(row)
    return rows


def _add_truth(row: dict, truth: TruthListener, att, system: int = 1) -> None:
    s = truth.at(row["t_s"], system)
    if s is None or abs(s.t_s - row["t_s"]) > TRUTH_MATCH_S:
        return
    p, v = ned_to_enu(s.pos_ned_m), ned_to_enu(s.vel_ned_m_s)
    row.update(x_true_m=p[0], y_true_m=p[1], z_true_m=p[2], vx_true_m_s=v[0], vy_true_m_s=v[1],
               vz_true_m_s=v[2])
    for a, i in (("x", 0), ("y", 1), ("z", 2)):
        row[f"e{a}_m"] = row[f"{a}_m"] - p[i]
        row[f"ev{a}_m_s"] = row[f"v{a}_m_s"] - v[i]
    if att is not None and abs(att.time_boot_ms / 1000.0 - s.t_s) <= TRUTH_MATCH_S:
        r, pt, y = quat_to_euler(s.quat_ned_frd)            # NED/FRD, as ATTITUDE
        row.update(eroll_deg=math.degrees(wrap_pi(att.roll - r)), epitch_deg=math.degrees(wrap_pi(att.pitch - pt)),
                   eyaw_deg=math.degrees(wrap_pi(att.yaw - y)))


def write_csv(path: Path, rows: list) -> None:
    if not rows:
        path.write_text("")
        return
    keys = []
    for r in rows:
        for k in r:
            if k not in keys:
                keys.append(k)
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
