"""Figures in the spirit of the paper's Figs. 4-10, from runner traces (matplotlib, headless).

`traces` is keyed by (case, mode, controller label, estimator); the paper's figures are drawn
from the runs on the truth, and `ekf_*.png` from the same cases flown on sensors and the EKF."""
from __future__ import annotations

from pathlib import Path

import numpy as np

COLORS = {"SMC&A-LADRC": "tab:red", "LADRC": "tab:blue", "LADRC x1.3": "tab:cyan", "PID": "tab:gray"}


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _series(traces, case, mode, labels, estimator="truth"):
    return [(lab, traces[(case, mode, lab, estimator)]) for lab in labels
            if (case, mode, lab, estimator) in traces]


def paper_figures(out: Path, traces: dict) -> list[Path]:
    plt = _plt()
    made = []
    main = ("SMC&A-LADRC", "LADRC")
    every = ("SMC&A-LADRC", "LADRC", "LADRC x1.3", "PID")

    def save(fig, name):
        path = out / name
        fig.tight_layout()
        fig.savefig(path, dpi=110)
        plt.close(fig)
        made.append(path)

    spiral = _series(traces, "spiral", "physical", main)
    if spiral:
        fig = plt.figure(figsize=(6, 5))
        ax = fig.add_subplot(projection="3d")
        ref = spiral[0][1].ref_pos
        ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=1, label="reference (eq. 37)")
        for lab, tr in spiral:
            ax.plot(tr.pos[:, 0], tr.pos[:, 1], tr.pos[:, 2], color=COLORS[lab], lw=1, label=lab)
        ax.set_xlabel("x east (m)"); ax.set_ylabel("y north (m)"); ax.set_zlabel("z up (m)")
        ax.set_title("Spiral, iris, 500 Hz (cf. Fig. 4)")
        ax.legend(fontsize=8)
        save(fig, "fig4_spiral_3d.png")
        made += _axes_plot(plt, out, spiral, "fig5_spiral_tracking.png", "Spiral tracking (cf. Fig. 5)", save)
        fig, axs = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
        tr = spiral[0][1]
        for i, name in enumerate(("roll", "pitch", "yaw")):
            axs[i].plot(tr.t, np.degrees(tr.target_att[:, i]), "k--", lw=1, label="reference")
            axs[i].plot(tr.t, np.degrees(tr.att[:, i]), color=COLORS["SMC&A-LADRC"], lw=1, label="SMC&A-LADRC")
            axs[i].set_ylabel(f"{name} (deg)")
        axs[0].legend(fontsize=8); axs[-1].set_xlabel("t (s)")
        axs[0].set_title("Attitude, spiral (cf. Fig. 6)")
        save(fig, "fig6_spiral_attitude.png")
    wind = _series(traces, "spiral-wind", "physical", every)
    if wind:
        _error_plot(plt, wind, "Tracking error in the eq. 38 wind x0.1 (cf. Fig. 8)", "fig8_wind_errors.png", save)
        lab, tr = wind[0]
        fig, axs = plt.subplots(3, 2, figsize=(10, 6), sharex=True)
        names = ("x", "y", "z", "roll", "pitch", "yaw")
        for i in range(6):
            ax = axs[i % 3][i // 3]
            ax.plot(tr.t, tr.dist_true[:, i], "k--", lw=1, label="injected disturbance")
            ax.plot(tr.t, tr.z3[:, i], color=COLORS[lab], lw=1, label="LESO z3 (total disturbance)")
            ax.set_ylabel(names[i] + (" (m/s²)" if i < 3 else " (rad/s²)"))
        axs[0][0].legend(fontsize=7); axs[-1][0].set_xlabel("t (s)"); axs[-1][1].set_xlabel("t (s)")
        fig.suptitle("LESO estimate against the injected wind, SMC&A-LADRC, iris")
        save(fig, "leso_disturbance.png")
    step = _series(traces, "step", "physical", every)
    if step:
        made += _axes_plot(plt, out, step[:2], "fig9_step_tracking.png", "Step reference, step disturbance at 12 s (cf. Fig. 9)", save)
        _error_plot(plt, step, "Step case errors (cf. Fig. 10)", "fig10_step_errors.png", save)
    wind_ekf = _series(traces, "spiral-wind", "physical", every, "ekf")
    if wind_ekf:
        _error_plot(plt, wind_ekf, "Tracking error in the eq. 38 wind x0.1, flown on px4-gz sensors and the EKF",
                    "ekf_wind_errors.png", save, estimate=True)
    lit = _series(traces, "step", "paper-literal", main)
    if lit:
        made += _axes_plot(plt, out, lit, "literal_step.png",
                           "Paper-literal mode (eq. 8 decoupled, Table 2/3 gains): step", save, xmax=6.0)
    return sorted(set(made))


def _axes_plot(plt, out, series, name, title, save, xmax=None):
    fig, axs = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    ref = series[0][1]
    for i, axis in enumerate("xyz"):
        axs[i].plot(ref.t, ref.ref_pos[:, i], "k--", lw=1, label="reference")
        for lab, tr in series:
            axs[i].plot(tr.t, tr.pos[:, i], color=COLORS[lab], lw=1, label=lab)
        axs[i].set_ylabel(f"{axis} (m)")
        if xmax:
            axs[i].set_xlim(0, xmax)
    axs[0].legend(fontsize=8); axs[-1].set_xlabel("t (s)")
    axs[0].set_title(title)
    save(fig, name)
    return []


def _error_plot(plt, series, title, name, save, estimate=False):
    """True tracking error per axis; with `estimate`, also the first series' estimation error
    (estimate minus truth: the error the controller could not see)."""
    fig, axs = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    for i, axis in enumerate("xyz"):
        for lab, tr in series:
            axs[i].plot(tr.t, tr.error[:, i] * 1000.0, color=COLORS[lab], lw=1, label=lab)
        arrays = [tr.error[tr.t > 2.0, i] * 1000.0 for _, tr in series]
        if estimate:
            lab, tr = series[0]
            est_err = (tr.est_pos[:, i] - tr.pos[:, i]) * 1000.0
            axs[i].plot(tr.t, est_err, "k:", lw=1, label=f"EKF position error ({lab}'s flight)")
            arrays.append(est_err[tr.t > 2.0])
        axs[i].set_ylabel(f"{axis} error (mm)")
        axs[i].set_ylim(*_robust_limits(arrays))
    axs[0].legend(fontsize=8); axs[-1].set_xlabel("t (s)")
    axs[0].set_title(title)
    save(fig, name)


def _robust_limits(arrays):
    vals = np.concatenate([a for a in arrays if len(a)]) if arrays else np.zeros(1)
    lo, hi = np.percentile(vals, 0.5), np.percentile(vals, 99.5)
    pad = 0.1 * (hi - lo + 1e-9)
    return lo - pad, hi + pad
