"""The summary of a sweep: summary.json and summary.md.

Per group (the spec's group_by fields; plus `all` when there are several groups) and per
controller, for every kept metric: runs, divergences, errors, median, p95 and worst. For the
primary metric, paired comparisons (wins of A over B out of the draws both flew, the median of
the per-draw ratio A/B with a bootstrap 95 % interval) and rank counts.

Conventions (printed in summary.md too): lower is better for every metric; a diverged run, or a
metric that is undefined for a run that finished (a step that never settled), counts as +inf,
worse than any finite value, in medians, p95s, wins and ranks; a run that raised (`error`) is
left out and counted. Quantiles interpolate linearly between order statistics, and are +inf when
a neighbour is. The bootstrap resamples draws with a fixed seed, so a given set of results
always gives the same summary, byte for byte, whichever engine produced it.
"""
from __future__ import annotations

import json
import math

import numpy as np

from closedloop.sweep.worker import METRICS

BOOT_SEED = 20230601
BOOT_N = 2000
INF = math.inf


def quantile(sorted_vals: list[float], q: float) -> float:
    n = len(sorted_vals)
    if n == 0:
        return math.nan
    pos = q * (n - 1)
    i = int(math.floor(pos))
    j = min(i + 1, n - 1)
    a, b = sorted_vals[i], sorted_vals[j]
    if math.isinf(a) or math.isinf(b):
        return b if pos > i else a
    return a + (b - a) * (pos - i)


def value(rec: dict, metric: str) -> float | None:
    """The metric of one record as a number to rank by: +inf for a lost flight, None for an error."""
    if rec["outcome"] == "error":
        return None
    if rec["outcome"] == "diverged":
        return INF
    v = rec["metrics"].get(metric)
    return INF if v is None else float(v)


def stats(recs: list[dict], metric: str) -> dict:
    vals = sorted(v for v in (value(r, metric) for r in recs) if v is not None)
    return dict(runs=len(recs), diverged=sum(r["outcome"] == "diverged" for r in recs),
                errors=sum(r["outcome"] == "error" for r in recs),
                median=_num(quantile(vals, 0.5)), p95=_num(quantile(vals, 0.95)),
                worst=_num(vals[-1] if vals else math.nan))


def ratio(a: float, b: float) -> float:
    """A/B per draw: +inf when only A was lost, 0 when only B was, undefined (nan) when both were."""
    if math.isinf(a) and math.isinf(b):
        return math.nan
    if math.isinf(a):
        return INF
    if math.isinf(b):
        return 0.0
    if b == 0.0:
        return 1.0 if a == 0.0 else INF
    return a / b


def paired(recs_a: dict, recs_b: dict, metric: str) -> dict:
    """recs_*: pair id -> record. Compares the draws both controllers flew without error."""
    wins = losses = ties = 0
    ratios = []
    for pid in sorted(set(recs_a) & set(recs_b)):
        a, b = value(recs_a[pid], metric), value(recs_b[pid], metric)
        if a is None or b is None:
            continue
        if a < b:
            wins += 1
        elif a > b:
            losses += 1
        else:
            ties += 1
        r = ratio(a, b)
        if not math.isnan(r):
            ratios.append(r)
    n = wins + losses + ties
    out = dict(pairs=n, a_better=wins, b_better=losses, ties=ties, ratios=len(ratios),
               median_ratio=_num(math.nan), ci95=[_num(math.nan), _num(math.nan)])
    if ratios:
        r = np.array(ratios)
        out["median_ratio"] = _num(quantile(sorted(ratios), 0.5))
        rng = np.random.default_rng(BOOT_SEED)
        idx = rng.integers(0, len(r), size=(BOOT_N, len(r)))
        boot = np.sort(r[idx], axis=1)
        lo, hi = boot[:, (len(r) - 1) // 2], boot[:, len(r) // 2]     # the median's neighbours
        with np.errstate(invalid="ignore"):
            meds = np.where(np.isinf(hi), hi, lo + (hi - lo) * 0.5)
        meds = sorted(meds.tolist())
        out["ci95"] = [_num(quantile(meds, 0.025)), _num(quantile(meds, 0.975))]
    return out


def ranks(by_ctl: dict[str, dict], labels: list[str], metric: str) -> dict:
    """How often each controller came 1st, 2nd, ... over the draws all of them flew without error
    (equal values share the better rank)."""
    counts = {c: [0] * len(labels) for c in labels}
    common = set.intersection(*(set(by_ctl[c]) for c in labels)) if labels else set()
    n = 0
    for pid in sorted(common):
        vals = {c: value(by_ctl[c][pid], metric) for c in labels}
        if any(v is None for v in vals.values()):
            continue
        n += 1
        for c in labels:
            counts[c][sum(vals[o] < vals[c] for o in labels)] += 1
    return dict(draws=n, counts=counts)


def _num(x: float):
    """JSON-safe: finite numbers to 6 significant digits, else the strings 'inf' / 'nan'."""
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return float(f"{x:.6g}")


def summarize(spec, runs: list, store) -> dict:
    """runs: the spec's resolved runs; store: their results (any subset of them may be done)."""
    labels = [c.label for c in spec.controllers]
    done = [(r, store.get(r.key)) for r in runs if store.get(r.key) is not None]
    groups: dict[str, dict] = {}
    for run, rec in done:
        g = spec.group_of(run.params)
        gid = json.dumps(g, sort_keys=True)
        groups.setdefault(gid, dict(group=g, recs={c: {} for c in labels}))
        groups[gid]["recs"][run.params["controller"]][run.pair] = rec
    ordered = list(groups.values())
    if len(ordered) > 1:
        merged = {c: {} for c in labels}
        for grp in ordered:
            for c in labels:
                for pid, rec in grp["recs"][c].items():
                    merged[c][json.dumps([grp["group"], pid], sort_keys=True)] = rec
        ordered.append(dict(group={"all": True}, recs=merged))
    out_groups = []
    for grp in ordered:
        recs = grp["recs"]
        entry = dict(group=grp["group"], label=group_label(grp["group"]),
                     controllers={c: {m: stats(list(recs[c].values()), m) for m in spec.metrics}
                                  for c in labels},
                     paired=[dict(a=a, b=b, metric=spec.primary, **paired(recs[a], recs[b], spec.primary))
                             for a, b in spec.compare],
                     ranks=ranks(recs, labels, spec.primary) if spec.paired else None)
        out_groups.append(entry)
    outcomes = {}
    for _, rec in done:
        outcomes[rec["outcome"]] = outcomes.get(rec["outcome"], 0) + 1
    return dict(spec=spec.name, spec_sha=spec.text_sha, runs=len(runs), done=len(done),
                complete=len(done) == len(runs), outcomes=dict(sorted(outcomes.items())),
                controllers=labels, metrics=list(spec.metrics), primary=spec.primary,
                paired_design=spec.paired, draws=spec.draws,
                axes=[describe_axis(a) for a in spec.axes], groups=out_groups,
                conventions=__doc__.split("Conventions (printed in summary.md too): ")[1].split("\n\n")[0]
                .replace("\n", " "))


def group_label(g: dict) -> str:
    if g.get("all"):
        return "all groups"
    return ", ".join(f"{k} = {v}" for k, v in g.items()) or "all runs"


def describe_axis(a) -> str:
    if a.kind == "const":
        return f"{a.name} = {a.values[0]}"
    if a.kind == "grid":
        return f"{a.name} in {{{', '.join(str(v) for v in a.values)}}}"
    p, q = a.params
    if a.kind == "normal":
        return f"{a.name} ~ normal({p:g}, {q:g})" + (f" clipped to [{a.clip[0]:g}, {a.clip[1]:g}]" if a.clip else "")
    return f"{a.name} ~ {a.kind}[{p:g}, {q:g}]"


# -- markdown -------------------------------------------------------------------------------
def _fmt(v, metric: str) -> str:
    if isinstance(v, str):
        return {"inf": "∞", "nan": "-"}.get(v, v)
    unit = METRICS[metric][0]
    if unit == "m":
        return f"{1000.0 * v:.3g}"
    return f"{v:.3g}"


def _unit(metric: str) -> str:
    unit = METRICS[metric][0]
    return "mm" if unit == "m" else unit


def _ratio(v) -> str:
    if isinstance(v, str):
        return {"inf": "inf", "nan": "-"}.get(v, v)
    return f"{v:.3f}"


def markdown(summary: dict, runner: str, source: str) -> str:
    s = summary
    lines = [f"# Sweep `{s['spec']}`", ""]
    state = "complete" if s["complete"] else "INCOMPLETE"
    lines.append(f"Spec `{source}` (sha256 {s['spec_sha']}), {s['done']} of {s['runs']} runs ({state}), "
                 f"runner {runner}; outcomes: " + ", ".join(f"{v} {k}" for k, v in s["outcomes"].items()) + ".")
    lines.append("")
    design = "paired (every controller flies the same draws)" if s["paired_design"] else "unpaired"
    lines.append(f"Design: {s['draws']} draws, {design}; controllers: {', '.join(s['controllers'])}.")
    if s["axes"]:
        lines.append("Axes: " + "; ".join(s["axes"]) + ".")
    lines.append("")
    lines.append("Metrics: " + "; ".join(f"`{m}` = {METRICS[m][1]}" + (f" ({_unit(m)})" if _unit(m) else "")
                                         for m in s["metrics"]) + ".")
    lines.append("")
    lines.append(s["conventions"] + " In the tables, ∞ is such a value; `lost` counts the diverged runs.")
    for g in s["groups"]:
        lines += ["", f"## {g['label']}", ""]
        for m in s["metrics"]:
            lines.append(f"**{m}**" + (f" ({_unit(m)})" if _unit(m) else ""))
            lines.append("")
            lines.append("| controller | runs | lost | errors | median | p95 | worst |")
            lines.append("|---|---|---|---|---|---|---|")
            for c, per in g["controllers"].items():
                st = per[m]
                lines.append(f"| {c} | {st['runs']} | {st['diverged']} | {st['errors']} | {_fmt(st['median'], m)} | "
                             f"{_fmt(st['p95'], m)} | {_fmt(st['worst'], m)} |")
            lines.append("")
        if g["paired"]:
            lines.append(f"**Paired comparisons by {s['primary']}** (A better = lower; ratio A/B per draw)")
            lines.append("")
            lines.append("| A vs B | draws | A better | B better | ties | median A/B | bootstrap 95 % CI |")
            lines.append("|---|---|---|---|---|---|---|")
            for p in g["paired"]:
                lines.append(f"| {p['a']} vs {p['b']} | {p['pairs']} | {p['a_better']} | {p['b_better']} | "
                             f"{p['ties']} | {_ratio(p['median_ratio'])} | "
                             f"[{_ratio(p['ci95'][0])}, {_ratio(p['ci95'][1])}] |")
            lines.append("")
        if g["ranks"] and g["ranks"]["draws"]:
            k = len(s["controllers"])
            lines.append(f"**Ranks by {s['primary']}** over {g['ranks']['draws']} draws (1 = best)")
            lines.append("")
            lines.append("| controller | " + " | ".join(str(i + 1) for i in range(k)) + " |")
            lines.append("|---|" + "---|" * k)
            for c, cnt in g["ranks"]["counts"].items():
                lines.append(f"| {c} | " + " | ".join(str(x) for x in cnt) + " |")
            lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def write(out_dir, summary: dict, runner: str, source: str) -> None:
    from pathlib import Path
    out = Path(out_dir)
    (out / "summary.json").write_text(json.dumps(summary, indent=1, sort_keys=False) + "\n")
    (out / "summary.md").write_text(markdown(summary, runner, source))
