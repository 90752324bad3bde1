"""The plots of a flown mission: trajectory, tracking, and the LESO's disturbance estimates."""
from __future__ import annotations

import math
from pathlib import Path


def plots(out: Path, plan, rows: list, m: dict) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    made = []
    if not rows:
        return made
    t = [r["t_s"] for r in rows]
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    ax.plot([r["x_ref_m"] for r in rows], [r["y_ref_m"] for r in rows], [r["z_ref_m"] for r in rows],
            "k--", lw=1, label="reference")
    ax.plot([r["x_m"] for r in rows], [r["y_m"] for r in rows], [r["z_m"] for r in rows], "tab:red", lw=1,
            label="flown")
    ax.set_xlabel("x east (m)"); ax.set_ylabel("y north (m)"); ax.set_zlabel("z up (m)")
    ax.set_title(f"{plan.name}: trajectory (ENU)")
    ax.legend(fontsize=8)
    fig.tight_layout(); fig.savefig(out / "trajectory.png", dpi=110); plt.close(fig)
    made.append(out / "trajectory.png")
    fig, axs = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    for i, a in enumerate("xyz"):
        axs[i].plot(t, [r[f"{a}_ref_m"] for r in rows], "k--", lw=1, label="reference")
        axs[i].plot(t, [r[f"{a}_m"] for r in rows], "tab:red", lw=1, label="flown")
        axs[i].set_ylabel(f"{a} (m)")
    axs[3].plot(t, [1000 * math.sqrt((r["x_m"] - r["x_ref_m"]) ** 2 + (r["y_m"] - r["y_ref_m"]) ** 2 +
                                     (r["z_m"] - r["z_ref_m"]) ** 2) for r in rows], "tab:blue", lw=1)
    axs[3].set_ylabel("|error| (mm)")
    for a in axs:
        a.axvspan(*m["window_s"], color="0.9", zorder=-1)
    axs[0].legend(fontsize=8); axs[-1].set_xlabel("simulated time (s)")
    axs[0].set_title(f"{plan.name}: tracking (shaded: the metrics window)")
    fig.tight_layout(); fig.savefig(out / "tracking.png", dpi=110); plt.close(fig)
    made.append(out / "tracking.png")
    if any("leso_x_m_s2" in r for r in rows):
        fig, ax = plt.subplots(figsize=(8, 3))
        for a in "xyz":
            ax.plot(t, [r.get(f"leso_{a}_m_s2", math.nan) for r in rows], lw=1, label=a)
        ax.set_ylabel("LESO disturbance (m/s²)"); ax.set_xlabel("simulated time (s)"); ax.legend(fontsize=8)
        fig.tight_layout(); fig.savefig(out / "leso.png", dpi=110); plt.close(fig)
        made.append(out / "leso.png")
    if any("ex_m" in r for r in rows):
        tr = [r for r in rows if "ex_m" in r]
        tt = [r["t_s"] for r in tr]
        fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        for a in "xyz":
            axs[0].plot(tt, [1000 * r[f"e{a}_m"] for r in tr], lw=1, label=a)
            axs[1].plot(tt, [r[f"ev{a}_m_s"] for r in tr], lw=1, label=a)
        for k in ("eroll_deg", "epitch_deg", "eyaw_deg"):
            axs[2].plot(tt, [r.get(k, math.nan) for r in tr], lw=1, label=k[1:-4])
        axs[0].set_ylabel("position (mm)"); axs[1].set_ylabel("velocity (m/s)"); axs[2].set_ylabel("attitude (deg)")
        axs[0].set_title(f"{plan.name}: estimate minus the plant's truth (ENU)")
        for a in axs:
            a.legend(fontsize=7)
        axs[-1].set_xlabel("simulated time (s)")
        fig.tight_layout(); fig.savefig(out / "estimation.png", dpi=110); plt.close(fig)
        made.append(out / "estimation.png")
    return made


def fleet_plot(path: Path, names: list[str], rows_of: list[list], origins) -> Path | None:
    """paths.png: every vehicle's path from above and its height over time, in one frame (the
    first vehicle's local ENU; `origins` are the others' local origins in it). The true
    position where the plant's truth was recorded, else the estimate."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    if not any(rows_of):
        return None
    fig, (top, side) = plt.subplots(1, 2, figsize=(11, 5), gridspec_kw={"width_ratios": [1, 1.3]})
    for name, rows, o in zip(names, rows_of, origins):
        if not rows:
            continue
        true = all("x_true_m" in r for r in rows[len(rows) // 2:])
        key = "_true_m" if true else "_m"
        sel = [r for r in rows if f"x{key}" in r]
        x = [o[0] + r[f"x{key}"] for r in sel]
        y = [o[1] + r[f"y{key}"] for r in sel]
        line, = top.plot(x, y, lw=1, label=f"{name}{'' if true else ' (estimate)'}")
        top.plot(x[:1], y[:1], "o", color=line.get_color(), ms=4)
        side.plot([r["t_s"] for r in sel], [o[2] + r[f"z{key}"] for r in sel], lw=1, color=line.get_color())
    top.set_xlabel("east (m)"); top.set_ylabel("north (m)"); top.set_aspect("equal", adjustable="datalim")
    top.set_title("paths from above (dots: homes)"); top.legend(fontsize=7)
    side.set_xlabel("simulated time (s)"); side.set_ylabel("up (m)"); side.set_title("height")
    fig.tight_layout(); fig.savefig(path, dpi=110); plt.close(fig)
    return path
