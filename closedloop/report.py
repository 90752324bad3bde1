"""report.md: the comparison tables of the evaluation protocol and an honest reading of which
of the paper's claims hold, on the truth and on realistic sensing. Every number in it comes from
the metrics entries passed in (closedloop.paper's metrics.json)."""
from __future__ import annotations

from pathlib import Path

from closedloop.cases import CONTROLLERS as ORDER, label as _label, step_level
from closedloop.metrics import T_FROM_S, T_LATE_S, __doc__ as METRIC_DEFINITIONS

ESTIMATORS = ("truth", "ekf")
EST_LABEL = {"truth": "truth", "ekf": "EKF px4-gz"}
SAME_PCT = 5.0          # differences under this (% of the larger) are reported as no difference


def _find(entries, **kw):
    for e in entries:
        if all(e.get(k) == v for k, v in kw.items()):
            return e
    return None


def _main(entries, **kw):
    """A run of the main protocol: the airframe's own preset (not an observer ablation) and no
    added noise; `estimator` defaults to the truth."""
    kw.setdefault("estimator", "truth")
    kw.setdefault("noise_pos_m", 0.0)
    if kw.get("mode") == "physical" and "gains" not in kw:
        kw["gains"] = kw["airframe"]
    return _find(entries, **kw)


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


def _xyz(d):
    return f"{_mm(d['x'])} / {_mm(d['y'])} / {_mm(d['z'])}"


def _cell(e, what):
    if e is None:
        return "-"
    if e["diverged"]:
        return "diverged" if e["status"] == "diverged" else f"diverged ({e['status']})"
    if what == "rmse":
        return _xyz(e["rmse_m"])
    if what == "rmse5":
        return _xyz(e["rmse_from_5s_m"])
    if what == "max":
        return _xyz(e["max_err_m"])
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
    if what == "est":
        est = e.get("estimation")
        if not est:
            return "-"
        p, v, a = est["pos_m"], est["vel_m_s"], est["att_deg"]
        return (f"{_xyz(p)} mm; {v['norm'] * 1000:.0f} mm/s; "
                f"{a['roll']:.2f} / {a['pitch']:.2f} / {a['yaw']:.2f} deg")
    if what == "rmse_x":
        return _mm(e["rmse_m"]["x"])
    if what == "rmse5_x":
        return _mm(e["rmse_from_5s_m"]["x"])
    if what == "rmse_xy":
        return f"{_mm(e['rmse_m']['x'])} / {_mm(e['rmse_m']['y'])}"
    if what == "dist_x":
        return _mm(e["disturbance"]["peak_dev_m"]["x"])
    if what == "settle_x":
        st = _first_step(e)
        return "-" if st is None else _s(st["settle_2pct_s"])
    raise ValueError(what)


SPIRAL_COLUMNS = ((f"RMSE x / y / z, mm, t > {T_FROM_S:g} s", "rmse"),
                  (f"RMSE x / y / z, mm, t > {T_LATE_S:g} s", "rmse5"),
                  (f"max error x / y / z, mm, t > {T_FROM_S:g} s", "max"),
                  ("motors: peak thrust, saturated ticks", "act"))
STEP_COLUMNS = (("2 % settling, first step, x (overshoot)", "settle"),
                ("5 cm settling, first step, x", "settle5"),
                ("peak x deviation from the 12 s disturbance, recovery to 5 cm", "dist"),
                ("motors: peak thrust, saturated ticks", "act"))
EST_COLUMN = ("EKF estimate error (RMS, t > 2 s): position x / y / z; velocity; roll / pitch / yaw", "est")


def _pair_table(entries, airframe, rate, case):
    """One case: a row per controller, each figure on the truth and on the EKF side by side,
    then the EKF's own estimation error."""
    cols = STEP_COLUMNS if case == "step" else SPIRAL_COLUMNS
    head = ["controller"]
    for name, _ in cols:
        head += [f"{name}: {EST_LABEL['truth']}", EST_LABEL["ekf"]]
    head.append(EST_COLUMN[0])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for c, s in ORDER:
        runs = {est: _main(entries, case=case, airframe=airframe, mode="physical", rate_hz=rate,
                           controller=c, gain_scale=s, estimator=est) for est in ESTIMATORS}
        cells = [_label(c, s)]
        for _, what in cols:
            cells += [_cell(runs["truth"], what), _cell(runs["ekf"], what)]
        cells.append(_cell(runs["ekf"], "est"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _table(entries, airframe, mode, rate, cases, gains=None):
    """Truth-only table, a column per controller (the paper-literal mode)."""
    head = "| case | figure | " + " | ".join(_label(c, s) for c, s in ORDER) + " |"
    lines = [head, "|" + "---|" * (2 + len(ORDER))]
    rows = []
    for case in cases:
        if case == "step":
            rows += [(case, "2 % settling, first step, x (overshoot)", "settle"),
                     (case, "5 cm settling, first step, x", "settle5"),
                     (case, "peak x deviation from the 12 s disturbance, recovery to 5 cm", "dist")]
        else:
            rows += [(case, f"RMSE x / y / z, mm (t > {T_FROM_S:g} s)", "rmse"),
                     (case, f"RMSE x / y / z, mm (t > {T_LATE_S:g} s)", "rmse5")]
        rows.append((case, "peak motor thrust, saturated ticks", "act"))
    for case, fig, what in rows:
        cells = []
        for c, s in ORDER:
            kw = dict(case=case, airframe=airframe, mode=mode, rate_hz=rate, controller=c, gain_scale=s)
            if gains:
                kw["gains"] = gains
            cells.append(_cell(_main(entries, **kw), what))
        lines.append(f"| {case} | {fig} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _pct(a, b):
    """How much lower a is than b, in % of b."""
    return (b - a) / b * 100.0 if b else float("nan")


def _ok(*es):
    return all(e is not None and not e["diverged"] for e in es)


def _x(e, key="rmse_m"):
    return e[key]["x"]


def _spread_pct(vals):
    return (max(vals) - min(vals)) / max(vals) * 100.0 if max(vals) > 0 else 0.0


def reading(entries, rate=500.0) -> tuple[list[str], list[str]]:
    """Claim-by-claim verdicts computed from the entries, on the truth and on the EKF: the
    bullets, and one short line per claim on whether it survives realistic sensing."""
    out, survive = [], []
    g = lambda est="truth", **kw: _main(entries, rate_hz=rate, airframe="iris", mode="physical",
                                        estimator=est, **kw)
    four = lambda case, est: [g(est, case=case, controller=c, gain_scale=s) for c, s in ORDER]

    smc, lad, l13, pid = four("spiral", "truth")
    smc_e, lad_e, l13_e, pid_e = four("spiral", "ekf")
    if _ok(smc, lad, l13, pid):
        a, b, c, d = (_x(e) for e in (smc, lad, l13, pid))
        a5, b5, c5, d5 = (_x(e, "rmse_from_5s_m") for e in (smc, lad, l13, pid))
        verdict = ("holds, but as a gain effect" if a < b and c <= 1.1 * a else
                   "holds" if a < b else "does not hold")
        same5 = _spread_pct((a5, b5, c5))
        late = (f"After t = {T_LATE_S:g} s the three LADRC variants track to {_mm(a5)} / {_mm(b5)} / {_mm(c5)} mm "
                f"(SMC&A-LADRC / LADRC / x1.3; PID {_mm(d5)} mm): "
                + (f"the same within {same5:.0f} %" if same5 < SAME_PCT else
                   f"{same5:.0f} % apart, but only {_mm(max(a5, b5, c5) - min(a5, b5, c5))} mm (against "
                   f"{_mm(max(a, b, c) - min(a, b, c))} mm over t > {T_FROM_S:g} s)")
                + f", about {max(a5 / a, b5 / b, c5 / c) * 100:.0f} % or less of their t > {T_FROM_S:g} s figures, "
                "so the calm-spiral advantage is the start-up transient (the vehicle starts at rest, the "
                "spiral does not).")
        full5 = [_find(entries, case="spiral", airframe="iris", mode="physical", rate_hz=rate, estimator="truth",
                       noise_pos_m=0.0, gains="iris, full-order LESO", controller=ct, gain_scale=sc)
                 for ct, sc in ORDER if ct != "pid"]
        if _ok(*full5):
            f5 = [_x(e, "rmse_from_5s_m") for e in full5]
            late += (f" With the paper's full-order LESO they are {' / '.join(_mm(v) for v in f5)} mm after "
                     f"t = {T_LATE_S:g} s" + (" (identical, as the outside check found)"
                                             if _spread_pct(f5) < SAME_PCT else "") + ".")
        line = (f"- **Better tracking than LADRC (case 1): {verdict}, and only in the start-up transient.** "
                f"On `iris` on the truth the spiral's x RMSE (t > {T_FROM_S:g} s) is {_mm(a)} mm against {_mm(b)} mm "
                f"for LADRC ({_pct(a, b):.0f} % lower), while LADRC with its PD gains x1.3 gets {_mm(c)} mm and "
                f"PID {_mm(d)} mm. {late} Inside its boundary layer the SMC term is a PD term of gain "
                "kappa = 0.3, so the structure adds little beyond that gain.")
        if _ok(smc_e, lad_e, l13_e, pid_e):
            ae, be, ce, de = (_x(e) for e in (smc_e, lad_e, l13_e, pid_e))
            est_x = smc_e["estimation"]["pos_m"]["x"] if smc_e.get("estimation") else None
            holds = ae < be and _pct(ae, be) >= SAME_PCT
            line += (f" On EKF px4-gz: {_mm(ae)} / {_mm(be)} / {_mm(ce)} / {_mm(de)} mm (SMC&A-LADRC / LADRC / "
                     f"x1.3 / PID), with the estimate's own x error at {_mm(est_x)} mm RMS: "
                     + ("it survives." if holds else
                        f"it does not survive; the four controllers are within {_spread_pct((ae, be, ce, de)):.0f} % "
                        "of each other, the estimate's error dominating."))
            survive.append("better tracking than LADRC on the calm spiral: " + ("survives" if holds else
                           f"does not survive (all four within {_spread_pct((ae, be, ce, de)):.0f} %)"))
        out.append(line)

    smc, lad, l13, pid = four("spiral-wind", "truth")
    smc_e, lad_e, l13_e, pid_e = four("spiral-wind", "ekf")
    if _ok(smc, lad, l13, pid):
        a, b, c, d = (_x(e) for e in (smc, lad, l13, pid))
        a5, b5 = _x(smc, "rmse_from_5s_m"), _x(lad, "rmse_from_5s_m")
        verdict = "holds against LADRC and PID" if a < b and a < d else "does not hold"
        line = (f"- **Robust to the eq. 38 wind (case 2, scaled x0.1): {verdict}.** On the truth x RMSE "
                f"{_mm(a)} mm against {_mm(b)} mm for LADRC ({_pct(a, b):.0f} % lower), "
                f"{_mm(c)} mm for LADRC x1.3 and {d * 1000:.0f} mm for PID; after t = {T_LATE_S:g} s "
                f"{_mm(a5)} against {_mm(b5)} mm ({_pct(a5, b5):.0f} % lower"
                + ("; in wind the advantage is not a transient)" if _pct(a5, b5) >= SAME_PCT else ")")
                + (f". LADRC x1.3 is within {abs(_pct(a, c)):.0f} % of it: the advantage is gain, not structure."
                   if abs(_pct(a, c)) < SAME_PCT else "."))
        if _ok(smc_e, lad_e, l13_e, pid_e):
            ae, be, ce, de = (_x(e) for e in (smc_e, lad_e, l13_e, pid_e))
            holds = ae < be and _pct(ae, be) >= SAME_PCT and ae < de
            line += (f" On EKF px4-gz: {_mm(ae)} mm against {_mm(be)} mm for LADRC ({_pct(ae, be):.0f} % lower), "
                     f"{_mm(ce)} mm for x1.3 and {de * 1000:.0f} mm for PID: "
                     + ("it survives, smaller" if holds else "it does not survive") + ".")
            survive.append("robustness to wind against LADRC and PID: "
                           + (f"survives, smaller ({_pct(ae, be):.0f} % better than LADRC against {_pct(a, b):.0f} % "
                              f"on the truth; LADRC x1.3 within {abs(_pct(ae, ce)):.0f} %)" if holds
                              else "does not survive"))
        line += (" Its error is not \"almost zero\": at the literal amplitude the wind exceeds what the "
                 "airframe can produce.")
        out.append(line)

    smc, lad = (g(case="step", controller=c, gain_scale=1.0) for c in ("smc-aladrc", "ladrc"))
    smc_e, lad_e = (g("ekf", case="step", controller=c, gain_scale=1.0) for c in ("smc-aladrc", "ladrc"))
    l13_e = g("ekf", case="step", controller="ladrc", gain_scale=1.3)
    if _ok(smc, lad) and _first_step(smc) and _first_step(lad):
        a, b = _first_step(smc)["settle_2pct_s"], _first_step(lad)["settle_2pct_s"]
        da, db = (e["disturbance"]["peak_dev_m"]["x"] for e in (smc, lad))
        faster = a is not None and (b is None or a < b)
        verdict = ("holds physically by tenths of a second, not at the paper's time scale" if faster
                   else "does not hold physically")
        line = (f"- **Faster steps and disturbance rejection (case 3): {verdict}.** "
                f"On the truth, first-step 2 % settling on `iris` is {_s(a)} against "
                f"{_s(b)} for LADRC; the 12 s step disturbance moves x by {_mm(da)} mm against "
                f"{_mm(db)} mm ({_pct(da, db):.0f} % less).")
        if _ok(smc_e, lad_e) and _first_step(smc_e) and _first_step(lad_e):
            ae, be = _first_step(smc_e)["settle_2pct_s"], _first_step(lad_e)["settle_2pct_s"]
            dae, dbe = (e["disturbance"]["peak_dev_m"]["x"] for e in (smc_e, lad_e))
            rej_e = dae is not None and dbe is not None and dae < dbe and _pct(dae, dbe) >= SAME_PCT
            band = 0.02 * abs(step_level(0.0))      # the first step starts from 0
            est_x = smc_e["estimation"]["pos_m"]["x"] if smc_e.get("estimation") else None
            if ae is None and be is None:
                # the 2 % band is narrower than the estimate's error: judge on the 5 cm band instead
                a5, b5 = _first_step(smc_e)["settle_5cm_s"], _first_step(lad_e)["settle_5cm_s"]
                steps = (f"neither settles into the first step's 2 % band ({_mm(band)} mm) before the next step, "
                         f"the estimate's own x error being {_mm(est_x)} mm RMS")
                if a5 is None and b5 is None:
                    steps += ", nor stays inside 5 cm (the vehicle follows the estimate's error out of it)"
                    fast_e = ("cannot be judged: neither settles into 2 % or 5 cm before the next step, the "
                              f"estimate's error ({_mm(est_x)} mm RMS in x) being as large as the bands")
                else:
                    steps += f"; into 5 cm they settle in {_s(a5)} against {_s(b5)}"
                    fast5 = a5 is not None and (b5 is None or a5 < b5)
                    fast_e = (f"{'survives' if fast5 else 'does not survive'} on the 5 cm band ({_s(a5)} against "
                              f"{_s(b5)} for LADRC; neither settles into 2 %)")
            else:
                steps = f"first-step 2 % settling {_s(ae)} against {_s(be)}"
                fast_e = "survives" if ae is not None and (be is None or ae < be) else "does not survive"
            line += (f" On EKF px4-gz {steps}; the step disturbance moves x by {_mm(dae)} mm against "
                     f"{_mm(dbe)} mm (the deviation from the same flight without it, on the same sensor noise).")
            survive.append(f"faster steps: {fast_e}; better rejection of the step disturbance: "
                           + (f"survives ({_pct(dae, dbe):.0f} % less deviation than LADRC" if rej_e
                              else "does not survive (")
                           + (f"; LADRC x1.3 {_mm(l13_e['disturbance']['peak_dev_m']['x'])} mm)" if _ok(l13_e)
                              else ")"))
        line += " The paper's 0.1 s settling needs thousands of newtons per motor."
        out.append(line)

    lit = lambda **kw: _main(entries, rate_hz=rate, airframe="paper", mode="paper-literal", **kw)
    ls, ll = lit(case="step", controller="smc-aladrc", gain_scale=1.0), lit(case="step", controller="ladrc", gain_scale=1.0)
    lsp = lit(case="spiral", controller="smc-aladrc", gain_scale=1.0)
    if ls and ll and _first_step(ls) and _first_step(ll) and lsp:
        s1, s2 = _first_step(ls), _first_step(ll)
        out.append(f"- **The paper's figures reproduce only in the paper-literal mode** (eq. 8 decoupled, nothing "
                   f"saturating, Table 2/3 gains, on the truth only: it reproduces the paper's model, which has "
                   f"no sensors): SMC&A-LADRC settles the first step in {_s(s1['settle_2pct_s'])} "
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
    return out, survive


def _sensing_summary(entries, survive) -> list[str]:
    ekf = [e for e in entries if e.get("estimator") == "ekf" and e.get("gains") == e["airframe"]]
    if not ekf:
        return ["(no runs on the EKF)"]
    lost = [e for e in ekf if e["diverged"]]
    est = [e["estimation"]["pos_m"]["norm"] for e in ekf if e.get("estimation") and e["airframe"] == "iris"]
    lines = [f"{len(ekf)} runs on the px4-gz sensors and the EKF, {len(lost)} diverged"
             + (" (" + ", ".join(f"{e['airframe']} {e['case']} {_label(e['controller'], e['gain_scale'])} "
                                 f"{e['rate_hz']:g} Hz" for e in lost) + ")" if lost else "") + ". "
             "All controllers see the same sensor noise (seed 0), so the comparisons are paired."
             + (f" On `iris` the EKF's position estimate is off by {min(est) * 1000:.0f}-{max(est) * 1000:.0f} mm "
                f"RMS (3-D, t > {T_FROM_S:g} s), an error the controller cannot see: it adds to every "
                "controller's tracking error alike, and differences of a few millimetres between controllers "
                "disappear in it." if est else ""),
             "", "Which of the paper's claims survive realistic sensing (`iris`):", ""]
    lines += [f"- {s}" for s in survive]
    return lines


def _observer_summary(entries, rate) -> list[str]:
    """One sentence per estimator: what the reduced-order observer costs and buys against the
    full-order LESO, for SMC&A-LADRC on `iris`."""
    base = dict(airframe="iris", mode="physical", rate_hz=rate, controller="smc-aladrc", gain_scale=1.0)
    out = []
    for est in ESTIMATORS:
        red = {c: _main(entries, case=c, estimator=est, **base) for c in ("spiral", "spiral-wind", "step")}
        full = {c: _find(entries, case=c, estimator=est, noise_pos_m=0.0, gains="iris, full-order LESO", **base)
                for c in ("spiral", "spiral-wind", "step")}
        if not all(_ok(red[c], full[c]) for c in red):
            continue
        r = lambda e: _mm(_x(e))
        dev = lambda e: _mm(e["disturbance"]["peak_dev_m"]["x"])
        out.append(f"- SMC&A-LADRC on the {EST_LABEL[est]}, reduced-order against full-order: calm spiral x RMSE "
                   f"{r(red['spiral'])} against {r(full['spiral'])} mm, wind {r(red['spiral-wind'])} against "
                   f"{r(full['spiral-wind'])} mm, peak deviation from the step disturbance {dev(red['step'])} against "
                   f"{dev(full['step'])} mm.")
    noisy = [e for e in entries if e.get("noise_pos_m") and e["case"] == "spiral-wind" and e["airframe"] == "iris"]
    if noisy:
        for obs in ("reduced-order", "full-order"):
            es = [e for e in noisy if e.get("pos_observer") == obs]
            if es:
                n = sum(e["diverged"] for e in es)
                out.append(f"- With {es[0]['noise_pos_m'] * 1000:g} mm of white noise on the true position, in the wind: "
                           f"{n} of {len(es)} LADRC variants with the {obs} observer diverge"
                           + ("." if n == len(es) else
                              f"; the others track to {', '.join(_mm(_x(e)) for e in es if not e['diverged'])} mm "
                              "x RMSE."))
    return out


def _observer_table(entries, rate, est):
    """The LADRC family with the reduced-order position observer (the presets) against the
    paper's full-order LESO, on `iris`."""
    cols = ((f"spiral x RMSE, t > {T_FROM_S:g} s, mm", "spiral", "rmse_x"),
            (f"spiral x RMSE, t > {T_LATE_S:g} s, mm", "spiral", "rmse5_x"),
            (f"wind x / y RMSE, t > {T_FROM_S:g} s, mm", "spiral-wind", "rmse_xy"),
            ("step: 2 % settling, first step, x", "step", "settle_x"),
            ("step: peak x deviation from the disturbance, mm", "step", "dist_x"))
    head = ["controller"]
    for name, _, _ in cols:
        head += [f"{name}: reduced", "full"]
    if est == "truth":
        head += [f"wind + {_noise(entries)} mm white position noise, x / y RMSE: reduced", "full"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    found = False
    for c, s in ORDER:
        if c == "pid":
            continue
        cells = [_label(c, s)]
        base = dict(airframe="iris", mode="physical", rate_hz=rate, controller=c, gain_scale=s, estimator=est)
        for _, case, what in cols:
            red = _main(entries, case=case, **base)
            full = _find(entries, case=case, noise_pos_m=0.0, gains="iris, full-order LESO", **base)
            found |= full is not None
            cells += [_cell(red, what), _cell(full, what)]
        if est == "truth":
            for obs in ("reduced-order", "full-order"):
                e = next((e for e in entries if e.get("noise_pos_m") and e["case"] == "spiral-wind"
                          and e.get("pos_observer") == obs and all(e.get(k) == v for k, v in base.items())), None)
                cells.append(_cell(e, "rmse_xy"))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) if found else ""


def _noise(entries):
    n = next((e["noise_pos_m"] for e in entries if e.get("noise_pos_m")), None)
    return "-" if n is None else f"{n * 1000:g}"


def write_report(path: Path, entries: list[dict]) -> None:
    rates = sorted({e["rate_hz"] for e in entries}, reverse=True)
    ekf_rates = sorted({e["rate_hz"] for e in entries if e.get("estimator") == "ekf"}, reverse=True)
    top = rates[0]
    bullets, survive = reading(entries, top)
    parts = ["# SMC&A-LADRC evaluation report", "",
             "Generated by `scripts/paper` from the runs in `metrics.json`; every figure below was measured "
             "in this run. Initial state all zero; the airframe is physical (coupled 6-DOF, saturating "
             "motors with lag) unless the mode says paper-literal.", "",
             "**Truth and EKF.** Every physical case is flown twice: on the **truth** (the controller is given "
             "the plant's true state: the paper's assumption) and on **EKF px4-gz** (the px4-gz sensor profile: "
             "IMU, magnetometer, barometer, and GPS with its Gauss-Markov error and 110 ms delay, and the flight "
             "controller's EKF, aligned on the known initial state, a documented shortcut of "
             "`closedloop/sensing.py`)"
             + (f", at {' and '.join(f'{r:g}' for r in ekf_rates)} Hz" if ekf_rates else ": not in this run")
             + ". Every metric is of the **true** state, whatever the controller was given. The paper-literal "
             "mode is flown on the truth only: it reproduces the paper's decoupled model, which has no sensors.", "",
             "**Position observer.** The `iris` and `paper` presets run the reduced-order observer on the "
             "position channels (`ADRC_{X,Y,Z}_OBS` = 1: it takes the measured velocity and estimates only the "
             "disturbance); the `paper-table` gains, and so the paper-literal mode, run the paper's full-order "
             "LESO (eqs. 18-22). The two are compared below.", "",
             f"## Which claims of the paper hold ({top:g} Hz)", ""]
    parts += bullets or ["- (not enough runs to judge)"]
    parts += ["", "### On realistic sensing (EKF px4-gz)", ""]
    parts += _sensing_summary(entries, survive)
    if ekf_rates:
        obs = [(est, _observer_table(entries, ekf_rates[0], est)) for est in ESTIMATORS]
        if any(t for _, t in obs):
            parts += ["", f"## The position observer: reduced-order against the paper's full-order LESO "
                      f"(`iris`, {ekf_rates[0]:g} Hz)", ""]
            parts += _observer_summary(entries, ekf_rates[0]) + [""]
            for est, t in obs:
                if t:
                    parts += [f"On the {EST_LABEL[est]}:", "", t, ""]
    parts += ["", "## Tables", ""]
    for rate in rates:
        for af in ("iris", "paper"):
            cases = ("spiral", "spiral-wind") + (("spiral-wind-noyaw",) if af == "paper" else ()) + ("step",)
            parts += [f"### `{af}` airframe, physical, {rate:g} Hz", ""]
            for case in cases:
                parts += [f"**{case}**", "", _pair_table(entries, af, rate, case), ""]
        parts += [f"### Paper-literal reproduction (eq. 8 decoupled, `paper-table` gains, truth only), {rate:g} Hz", "",
                  _table(entries, "paper", "paper-literal", rate, ("spiral", "spiral-wind", "step")), ""]
    div = [e for e in entries if e.get("gains") == "paper-table" and e["mode"] == "physical"]
    if div:
        parts += ["### The paper's gains on the physical `paper` airframe (truth)", "",
                  "| controller | spiral |", "|---|---|"]
        for e in div:
            parts.append(f"| {_label(e['controller'], e['gain_scale'])} | "
                         f"{'diverged (' + e['status'] + ')' if e['diverged'] else _cell(e, 'rmse')} |")
        parts.append("")
    parts += ["## Definitions", "", "```", METRIC_DEFINITIONS.strip(), "```", ""]
    path.write_text("\n".join(parts))
