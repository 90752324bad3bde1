"""The flight as the ground station recorded it: telemetry aligned in simulated time, and the
CSV of it. All rows are in ENU (the frame of the mission files and plots)."""
from __future__ import annotations

import csv
import math
from pathlib import Path

from quadcommon.frames import ned_to_enu
from groundstation.client import Gcs


def samples(gcs: Gcs, since: int = 0):
    """Aligned rows: actual (LOCAL_POSITION_NED) and reference (POSITION_TARGET_LOCAL_NED) at the
    same simulated times, in ENU, with the latest attitude, LESO estimates and motor outputs."""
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
            rows.append(row)
    return rows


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
