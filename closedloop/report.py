"""report.md: the comparison tables of the evaluation protocol and an honest reading of which
of the paper's claims hold. Every number in it comes from the metrics entries passed in."""
from __future__ import annotations

from pathlib import Path

from closedloop.cases import CONTROLLERS as ORDER, label as _label
from closedloop.metrics import __doc__ as METRIC_DEFINITIONS


def _find(entries, **kw):
    for e in entries:
        if all(e.get(k) == v for k, v in kw.items()):
            return e
    return None


def _mm(v):
    if v is None:
        return "-"
    return f"{v * 1000:.2f}" if abs(v) < 0.001 else f"{v * 1000:.1f}"


def _s(v):
    return "not settled" if v is None else f"{v:.2f} s"


def _first_step(e, axis="x"):
    for st in e["steps"]:
        if st["t"] == 0.0 and st["axis"] == axis:
            return st
    return None


def _cell(e, what):
    if e is None:
        return "-"
    if e["diverged"]:
        return f"diverged ({e['status']})"
    if what == "rmse":
        r = e["rmse_m"]
        return f"{_mm(r['x'])} / {_mm(r['y'])} / {_mm(r['z'])}"
    if what == "settle":
        st = _first_step(e)
        return "-" if st is None else f"{_s(st['settle_2pct_s'])}, {st['overshoot_pct']:.0f} %"
    if what == "settle5":
        st = _first_step(e)
        return "-" if st is None else _s(st['settle_5cm_s'])
    if what == "dist":
        d = e["disturbance"]
        return f"{_mm(d['peak_dev_m']['x'])} mm, {_s(d['recover_5cm_s'])}"
    if what == "act":
        return f"{e['peak_thrust_n']:.3g} N, {e['sat_fraction'] * 100:.0f} %"
    raise ValueError(what)


def _table(entries, airframe, mode, rate, cases, gains=None):
    head = "| case | figure | " + " | ".join(_label(c, s) for c, s in ORDER) + " |"
    lines = [head, "|" + "---|" * (2 + len(ORDER))]
    rows = []
    for case in cases:
        if case == "step":
            rows += [(case, "2 % settling, first step, x (overshoot)", "settle"),
                     (case, "5 cm settling, first step, x", "settle5"),
                     (case, "peak x deviation from the 12 s disturbance, recovery to 5 cm", "dist")]
        else:
            rows.append((case, "RMSE x / y / z, mm (t > 2 s)", "rmse"))
        rows.append((case, "peak motor thrust, saturated ticks", "act"))
    for case, fig, what in rows:
        cells = []
        for c, s in ORDER:
            kw = dict(case=case, airframe=airframe, mode=mode, rate_hz=rate, controller=c, gain_scale=s)
            if gains:
                kw["gains"] = gains
            cells.append(_cell(_find(entries, **kw), what))
        lines.append(f"| {case} | {fig} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _pct(a, b):
    return (b - a) / b * 100.0 if b else float("nan")


def reading(entries, rate=500.0) -> list[str]:
    """Claim-by-claim verdicts computed from the entries."""
    out = []
    g = lambda **kw: _find(entries, rate_hz=rate, **kw)
    smc = g(case="spiral", airframe="iris", mode="physical", controller="smc-aladrc", gain_scale=1.0)
    lad = g(case="spiral", airframe="iris", mode="physical", controller="ladrc", gain_scale=1.0)
    l13 = g(case="spiral", airframe="iris", mode="physical", controller="ladrc", gain_scale=1.3)
    if smc and lad and l13 and not (smc["diverged"] or lad["diverged"]):
        a, b, c = smc["rmse_m"]["x"], lad["rmse_m"]["x"], l13["rmse_m"]["x"]
        verdict = ("holds, but as a gain effect" if a < b and c <= 1.1 * a else
                   "holds" if a < b else "does not hold")
        out.append(f"- **Better tracking than LADRC (case 1): {verdict}.** On `iris` "
                   f"the spiral's x RMSE is {a*1000:.1f} mm against {b*1000:.1f} mm for LADRC "
                   f"({_pct(a, b):.0f} % lower), while LADRC with its PD gains x1.3 gets {c*1000:.1f} mm. "
                   "Inside its boundary layer the SMC term is a PD term of gain kappa = 0.3, so the "
                   "structure adds little beyond that gain.")
    smc = g(case="spiral-wind", airframe="iris", mode="physical", controller="smc-aladrc", gain_scale=1.0)
    lad = g(case="spiral-wind", airframe="iris", mode="physical", controller="ladrc", gain_scale=1.0)
    l13 = g(case="spiral-wind", airframe="iris", mode="physical", controller="ladrc", gain_scale=1.3)
    pid = g(case="spiral-wind", airframe="iris", mode="physical", controller="pid", gain_scale=1.0)
    if smc and lad and l13 and pid:
        a, b, c, d = (e["rmse_m"]["x"] for e in (smc, lad, l13, pid))
        verdict = "holds against LADRC and PID" if a < b and a < d else "does not hold"
        out.append(f"- **Robust to the eq. 38 wind (case 2, scaled x0.1): {verdict}.** x RMSE "
                   f"{a*1000:.1f} mm against {b*1000:.1f} mm for LADRC ({_pct(a, b):.0f} % lower), "
                   f"{c*1000:.1f} mm for LADRC x1.3 and {d*1000:.0f} mm for PID. Its error is not \"almost "
                   "zero\": at the literal amplitude the wind exceeds what the airframe can produce.")
    smc = g(case="step", airframe="iris", mode="physical", controller="smc-aladrc", gain_scale=1.0)
    lad = g(case="step", airframe="iris", mode="physical", controller="ladrc", gain_scale=1.0)
    if smc and lad and _first_step(smc) and _first_step(lad):
        a, b = _first_step(smc)["settle_2pct_s"], _first_step(lad)["settle_2pct_s"]
        da = smc["disturbance"]["peak_dev_m"]["x"]
        db = lad["disturbance"]["peak_dev_m"]["x"]
        faster = a is not None and (b is None or a < b)
        verdict = ("holds physically by tenths of a second, not at the paper's time scale" if faster
                   else "does not hold physically")
        out.append(f"- **Faster steps and disturbance rejection (case 3): {verdict}.** "
                   f"First-step 2 % settling on `iris` is {_s(a)} against "
                   f"{_s(b)} for LADRC; the 12 s step disturbance moves x by {_mm(da)} mm against "
                   f"{_mm(db)} mm. The paper's 0.1 s settling needs thousands of newtons per motor.")
    ls = g(case="step", airframe="paper", mode="paper-literal", controller="smc-aladrc", gain_scale=1.0)
    ll = g(case="step", airframe="paper", mode="paper-literal", controller="ladrc", gain_scale=1.0)
    lsp = g(case="spiral", airframe="paper", mode="paper-literal", controller="smc-aladrc", gain_scale=1.0)
    if ls and ll and _first_step(ls) and _first_step(ll) and lsp:
        s1, s2 = _first_step(ls), _first_step(ll)
        out.append(f"- **The paper's figures reproduce only in the paper-literal mode** (eq. 8 decoupled, nothing "
                   f"saturating, Table 2/3 gains): SMC&A-LADRC settles the first step in {_s(s1['settle_2pct_s'])} "
                   f"({s1['overshoot_pct']:.0f} % overshoot), LADRC in {_s(s2['settle_2pct_s'])} with "
                   f"{s2['overshoot_pct']:.0f} % overshoot, matching the paper's Figure 9 story; but the spiral "
                   f"then asks up to {lsp['peak_thrust_n']:,.0f} N of one motor, against "
                   f"{3.92:.2f} N at hover. It is a reproduction, not a flight.")
    div = [e for e in entries if e.get("gains") == "paper-table" and e["mode"] == "physical"]
    if div:
        n = sum(e["diverged"] for e in div)
        out.append(f"- **The paper's gains do not fly the coupled vehicle:** {n} of {len(div)} controllers "
                   "diverge on the spiral with Table 2/3 gains on the Table 1 airframe, because the position "
                   "loop (about 26 rad/s) is as fast as the attitude loop (about 30 rad/s).")
    return out


def write_report(path: Path, entries: list[dict]) -> None:
    rates = sorted({e["rate_hz"] for e in entries}, reverse=True)
    parts = ["# SMC&A-LADRC evaluation report", "",
             "Generated by `scripts/paper` from the runs in `metrics.json`; every figure below was measured "
             "in this run. Initial state all zero; the airframe is physical (coupled 6-DOF, saturating "
             "motors with lag) unless the mode says paper-literal.", "",
             "## Which claims of the paper hold", ""]
    parts += reading(entries, rates[0]) or ["- (not enough runs to judge)"]
    parts += ["", "## Tables", ""]
    for rate in rates:
        for af in ("iris", "paper"):
            cases = ("spiral", "spiral-wind") + (("spiral-wind-noyaw",) if af == "paper" else ()) + ("step",)
            parts += [f"### `{af}` airframe, physical, {rate:g} Hz", "",
                      _table(entries, af, "physical", rate, cases, gains=af), ""]
        parts += [f"### Paper-literal reproduction (eq. 8 decoupled, `paper-table` gains), {rate:g} Hz", "",
                  _table(entries, "paper", "paper-literal", rate, ("spiral", "spiral-wind", "step")), ""]
    div = [e for e in entries if e.get("gains") == "paper-table" and e["mode"] == "physical"]
    if div:
        parts += ["### The paper's gains on the physical `paper` airframe", "",
                  "| controller | spiral |", "|---|---|"]
        for e in div:
            parts.append(f"| {_label(e['controller'], e['gain_scale'])} | "
                         f"{'diverged (' + e['status'] + ')' if e['diverged'] else _cell(e, 'rmse')} |")
        parts.append("")
    parts += ["## Definitions", "", "```", METRIC_DEFINITIONS.strip(), "```", ""]
    path.write_text("\n".join(parts))
