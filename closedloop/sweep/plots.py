"""Figures of a sweep (PNG, matplotlib Agg), from the stored results of its runs:

- dist_<metric>.png: the primary metric's distribution per controller (box plots, one panel per
  group), lost flights counted in the title;
- ratio.png: the paired ratio A/B of each comparison, per draw (sorted), on a log axis;
- axis_<axis>.png: the primary metric against each swept axis (scatter per controller; grid axes
  of names as strips).
"""
from __future__ import annotations

import math
from pathlib import Path

from closedloop.sweep.analysis import ratio, value
from closedloop.sweep.worker import METRICS

COLOURS = ("tab:red", "tab:blue", "tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:gray")


def _scale(metric: str) -> tuple[float, str]:
    unit = METRICS[metric][0]
    return (1000.0, "mm") if unit == "m" else (1.0, unit)


def figures(out_dir, spec, runs: list, store) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    out = Path(out_dir)
    made = []
    m = spec.primary
    k, unit = _scale(m)
    labels = [c.label for c in spec.controllers]
    done = [(r, store.get(r.key)) for r in runs if store.get(r.key) is not None]
    if not done:
        return made
    groups: dict[str, list] = {}
    for r, rec in done:
        g = spec.group_of(r.params)
        groups.setdefault(", ".join(f"{a}={b}" for a, b in g.items()) or "all", []).append((r, rec))

    # distributions
    names = list(groups)[:12]
    cols = min(3, len(names))
    rows = math.ceil(len(names) / cols)
    fig, axs = plt.subplots(rows, cols, figsize=(4.2 * cols + 0.8, 3.4 * rows), squeeze=False)
    for ax, name in zip(axs.flat, names):
        data, lost = [], []
        for c in labels:
            vals = [value(rec, m) for r, rec in groups[name] if r.params["controller"] == c]
            data.append([k * v for v in vals if v is not None and math.isfinite(v)])
            lost.append(sum(1 for v in vals if v is not None and math.isinf(v)))
        ax.boxplot([d if d else [math.nan] for d in data], whis=(5, 95), showfliers=True)
        ax.set_xticks(range(1, len(labels) + 1),
                      [f"{c}\n({n} lost)" if n else c for c, n in zip(labels, lost)], fontsize=7)
        if any(d and min(d) > 0 for d in data):
            ax.set_yscale("log")
        ax.set_title(name, fontsize=8)
        ax.set_ylabel(f"{m} ({unit})" if unit else m, fontsize=8)
    for ax in list(axs.flat)[len(names):]:
        ax.axis("off")
    fig.suptitle(f"{spec.name}: {m} per controller (box 25-75 %, whiskers 5-95 %)", fontsize=9)
    fig.tight_layout()
    path = out / f"dist_{m}.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    made.append(path)

    # paired ratios
    if spec.compare:
        by = {c: {} for c in labels}
        for r, rec in done:
            by[r.params["controller"]][r.pair] = rec
        fig, ax = plt.subplots(figsize=(7, 4))
        for i, (a, b) in enumerate(spec.compare):
            rs = []
            for pid in set(by[a]) & set(by[b]):
                va, vb = value(by[a][pid], m), value(by[b][pid], m)
                if va is None or vb is None:
                    continue
                q = ratio(va, vb)
                if not math.isnan(q):
                    rs.append(q)
            rs.sort()
            if not rs:
                continue
            finite = [min(max(q, 1e-3), 1e3) for q in rs]         # lost flights drawn at the edge
            frac = [(j + 0.5) / len(rs) for j in range(len(rs))]
            wins = sum(q < 1.0 for q in rs)
            ax.plot(frac, finite, ".-", ms=3, lw=0.8, color=COLOURS[i % len(COLOURS)],
                    label=f"{a} / {b}: {a} better in {wins}/{len(rs)}")
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_yscale("log")
        ax.set_xlabel("fraction of draws (sorted by ratio)")
        ax.set_ylabel(f"paired ratio of {m}")
        ax.set_title(f"{spec.name}: paired ratio per draw (< 1: A better)", fontsize=9)
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = out / "ratio.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        made.append(path)

    # metric against each swept axis
    for axis in [a for a in spec.axes if a.kind != "const"]:
        fig, ax = plt.subplots(figsize=(7, 4))
        categorical = axis.kind == "grid" and not all(isinstance(v, (int, float)) for v in axis.values)
        cats = list(axis.values) if categorical else None
        for i, c in enumerate(labels):
            xs, ys = [], []
            for r, rec in done:
                if r.params["controller"] != c:
                    continue
                x = (dict(r.params["gains"]).get(axis.name[len("gains."):]) if axis.name.startswith("gains.")
                     else r.params["seed"] if axis.name == "seed" else r.params["axes"].get(axis.name))
                v = value(rec, m)
                if x is None or v is None:
                    continue
                if categorical:
                    x = cats.index(x) + (i - (len(labels) - 1) / 2) * 0.12
                elif axis.kind == "grid":
                    x = float(x) * (1.0 + (i - (len(labels) - 1) / 2) * 0.01)
                xs.append(x)
                ys.append(k * v if math.isfinite(v) else math.nan)
            lost_x = [x for x, y in zip(xs, ys) if math.isnan(y)]
            ax.scatter(xs, ys, s=8, alpha=0.6, color=COLOURS[i % len(COLOURS)], label=c)
            if lost_x:
                ax.scatter(lost_x, [0.0] * len(lost_x), marker="x", s=14, color=COLOURS[i % len(COLOURS)])
        if categorical:
            ax.set_xticks(range(len(cats)), [str(x) for x in cats])
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_xlabel(axis.name)
        ax.set_ylabel(f"{m} ({unit})" if unit else m)
        ax.set_title(f"{spec.name}: {m} against {axis.name} (x at 0: lost)", fontsize=9)
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = out / f"axis_{axis.name.replace('.', '_')}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        made.append(path)
    return made
