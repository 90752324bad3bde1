"""Sweeps (closedloop.sweep): the spec, the paired design, resume, engines that agree to the bit,
bad specs, runs that fail, and one run through the real SITL pair."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from closedloop.sweep import axes as ax
from closedloop.sweep import load_spec, run_sweep
from closedloop.sweep.__main__ import main
from closedloop.sweep.store import RESULTS, Store

ROOT = Path(__file__).resolve().parents[1]
SMALL = """\
name: small
cases: [spiral-wind]
duration_s: 6
controllers:
  - smc-aladrc
  - {name: ladrc-x1.3, cascade: ladrc, gain_scale: 1.3}
draws: 10
seed: 5
axes:
  mass_scale: {uniform: [0.8, 1.2]}
  motor_tau_scale: {log-uniform: [0.5, 2.0]}
  wind_scale: {uniform: [0.0, 0.3]}
  sensors: mocap
metrics: [rmse_m, rmse5_m, sat_fraction]
"""


def records(out: Path) -> dict:
    """The stored results without their timing fields (which differ run to run)."""
    got = {}
    for line in (out / RESULTS).read_text().splitlines():
        try:
            r = json.loads(line)
        except ValueError:          # the torn line a kill left (the store ignores it too)
            continue
        r.pop("wall_s")
        r.pop("cpu_s")
        got[r["key"]] = r
    return got


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The small spec flown once, uninterrupted, on the local pool."""
    d = tmp_path_factory.mktemp("small")
    spec_path = d / "small.yaml"
    spec_path.write_text(SMALL)
    out = d / "pool"
    t0 = time.monotonic()
    outcome = run_sweep(load_spec(spec_path), out, engine="pool", jobs=2, plots=True, progress=False,
                        log=lambda m: None)
    return spec_path, out, outcome, time.monotonic() - t0


def test_small_spec_on_the_pool_gives_every_run_once_in_the_paired_design(small):
    spec_path, out, outcome, _ = small
    assert outcome.runs == outcome.flown == 20 and outcome.skipped == 0
    recs = records(out)
    assert len(recs) == 20 and len((out / RESULTS).read_text().splitlines()) == 20
    by_pair = {}
    for r in recs.values():
        by_pair.setdefault(r["pair"], []).append(r)
    assert len(by_pair) == 10
    for pair in by_pair.values():
        assert sorted(r["params"]["controller"] for r in pair) == ["ladrc-x1.3", "smc-aladrc"]
        a, b = (dict(r["params"]) for r in pair)
        for p in (a, b):                     # what differs is the controller, nothing else
            for k in ("controller", "cascade", "gain_scale"):
                p.pop(k)
        assert a == b
    draws = [p[0]["params"]["axes"] for p in by_pair.values()]
    assert len({d["mass_scale"] for d in draws}) == 10
    assert all(0.8 <= d["mass_scale"] <= 1.2 and 0.5 <= d["motor_tau_scale"] <= 2.0 for d in draws)
    assert all(r["outcome"] == "ok" for r in recs.values())
    s = json.loads((out / "summary.json").read_text())
    assert s["complete"] and s["done"] == 20
    (g,) = s["groups"]
    (cmp,) = g["paired"]
    assert (cmp["a"], cmp["b"], cmp["pairs"]) == ("smc-aladrc", "ladrc-x1.3", 10)
    assert cmp["a_better"] + cmp["b_better"] + cmp["ties"] == 10
    lo, hi = cmp["ci95"]
    assert lo <= cmp["median_ratio"] <= hi
    assert sum(g["ranks"]["counts"]["smc-aladrc"]) == 10
    st = g["controllers"]["smc-aladrc"]["rmse_m"]
    assert 0.001 < st["median"] <= st["p95"] <= st["worst"] < 1.0
    md = (out / "summary.md").read_text()
    assert "smc-aladrc vs ladrc-x1.3 | 10 |" in md
    for name in ("dist_rmse_m.png", "ratio.png", "axis_mass_scale.png", "axis_wind_scale.png"):
        assert (out / name).stat().st_size > 5000


def test_a_finished_sweep_rerun_does_no_work_and_rewrites_the_same_summary(small):
    spec_path, out, _, _ = small
    before = (out / "summary.json").read_bytes(), (out / RESULTS).read_bytes()
    again = run_sweep(load_spec(spec_path), out, engine="pool", plots=False, progress=False, log=lambda m: None)
    assert again.flown == 0 and again.skipped == 20
    assert ((out / "summary.json").read_bytes(), (out / RESULTS).read_bytes()) == before


def test_killed_halfway_then_resumed_gives_the_uninterrupted_summary(small, tmp_path):
    spec_path, ref, _, _ = small
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "closedloop.sweep", str(spec_path), "--out", str(out),
                             "--jobs", "1", "--batch", "1", "--quiet", "--no-plots"],
                            cwd=ROOT, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            p = out / RESULTS
            if p.exists() and len(p.read_bytes().splitlines()) >= 6:
                break
            time.sleep(0.005)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(10)
    done = len((out / RESULTS).read_bytes().splitlines())
    assert 6 <= done < 20, "the sweep was not interrupted halfway"
    with (out / RESULTS).open("a") as f:
        f.write('{"key": "torn line of a kill mid-wri')      # a write cut short
    resumed = run_sweep(load_spec(spec_path), out, engine="pool", jobs=2, plots=False, progress=False,
                        log=lambda m: None)
    assert resumed.flown == 20 - done and resumed.skipped == done
    assert (out / "summary.json").read_bytes() == (ref / "summary.json").read_bytes()
    assert (out / "summary.md").read_text().split("\n", 3)[3] == (ref / "summary.md").read_text().split("\n", 3)[3]
    assert records(out) == records(ref)


def test_the_same_spec_on_a_local_ray_cluster_gives_bit_identical_results(small, tmp_path):
    pytest.importorskip("ray")
    spec_path, ref, _, _ = small
    out = tmp_path / "ray"
    outcome = run_sweep(load_spec(spec_path), out, engine="ray", jobs=2, plots=False, progress=False,
                        log=lambda m: None)
    assert outcome.flown == 20
    assert records(out) == records(ref)
    assert (out / "summary.json").read_bytes() == (ref / "summary.json").read_bytes()
    import ray
    assert not ray.is_initialized()                  # the local cluster is stopped


def test_dry_run_prints_every_run_and_the_cpu_estimate_and_limit_flies_only_n(small, tmp_path, capsys):
    spec_path = small[0]
    assert main([str(spec_path), "--out", str(tmp_path / "d"), "--dry-run"]) == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 + 20 + 1 and out[0].startswith("key\t")
    assert out[-1].startswith("20 runs (20 to fly, 0 already done)") and "of CPU" in out[-1]
    assert not (tmp_path / "d" / RESULTS).exists()
    assert main([str(spec_path), "--out", str(tmp_path / "d"), "--limit", "3", "--engine", "serial",
                 "--no-plots", "--quiet"]) == 0
    assert len(Store(tmp_path / "d").records) == 3
    s = json.loads((tmp_path / "d" / "summary.json").read_text())
    assert not s["complete"] and s["done"] == 3
    assert "INCOMPLETE" in (tmp_path / "d" / "summary.md").read_text()


BAD = [
    ("draw: 10\n", "small.yaml:{n}: draw: unknown key (did you mean draws?)"),
    ("axes:\n  mass_scal: {uniform: [0.8, 1.2]}\n", "axes.mass_scal: unknown axis (did you mean mass_scale?)"),
    ("axes:\n  mass_scale: {uniform: [1.2, 0.8]}\n", "axes.mass_scale.uniform: impossible range [1.2, 0.8]"),
    ("axes:\n  mass_scale: {gaussian: [1, 0.1]}\n", "axes.mass_scale.gaussian: unknown key"),
    ("axes:\n  motor_tau_scale: {log-uniform: [0, 2]}\n", "a log-uniform range must be > 0"),
    ("axes:\n  mass_scale: {normal: [1, 0.5]}\n", "can leave mass_scale's legal range: add clip"),
    ("axes:\n  mass_scale: {uniform: [-1, 1.2]}\n", "axes.mass_scale: uniform low: must be in (0, 10], got -1"),
    ("axes:\n  sensors: lidar\n", "axes.sensors: unknown sensor profile 'lidar'; expected one of truth"),
    ("axes:\n  estimator: kalman\n", "axes.estimator: unknown estimator 'kalman'; expected one of truth, ekf"),
    ("axes:\n  gains.channels.x.wc: {grid: [1, -2]}\n", "axes.gains.channels.x.wc: grid: channels.x.wc: must be > 0"),
    ("axes:\n  gains.channels.x.wcc: 2\n", "channels.x.wcc: unknown key (did you mean wc?)"),
    ("axes:\n  noise_pos_m: [0, 0.01]\n", "axes.noise_pos_m: a list is ambiguous"),
]


@pytest.mark.parametrize("extra,message", BAD)
def test_a_bad_spec_exits_2_with_one_line_naming_the_field(tmp_path, capsys, extra, message):
    if extra.startswith("axes:"):       # the bad axes section in place of the good one
        head, _, rest = SMALL.partition("axes:\n")
        text = head + extra + rest[rest.index("metrics:"):]
    else:
        text = SMALL + extra
    p = tmp_path / "small.yaml"
    p.write_text(text)
    with pytest.raises(SystemExit) as exc:
        main([str(p), "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    n = text.splitlines().index(extra.splitlines()[-1]) + 1
    assert f"small.yaml:{n}:" in err[0] and message.format(n=n) in err[0], err[0]
    assert not (tmp_path / "o").exists()


def test_bad_controllers_and_cases_are_refused_by_name(tmp_path):
    from quadcommon.config import ConfigError
    cases = [
        (SMALL.replace("  - smc-aladrc\n", "  - smc\n"), "controllers[0]: unknown controller 'smc'"),
        (SMALL.replace("gain_scale: 1.3}", "gain_scale: 1.3, gains: {smc: {kapa: 1}}}"),
         "controllers[1].gains: smc.kapa: unknown key (did you mean kappa?)"),
        (SMALL.replace("[spiral-wind]", "[spiral-windy]"), "cases[0]: unknown case 'spiral-windy'"),
        (SMALL.replace("[spiral-wind]", "[../missions/hover.yaml]"), "mission file ../missions/hover.yaml not found"),
        (SMALL.replace("duration_s: 6", "duration_s: 4"), "metrics: rmse5_m needs flights longer than 5 s"),
    ]
    for text, message in cases:
        p = tmp_path / "s.yaml"
        p.write_text(text)
        with pytest.raises(ConfigError, match=None) as exc:
            load_spec(p).runs()
        assert message in str(exc.value) and str(exc.value).startswith(f"{p}:"), str(exc.value)
    p.write_text(SMALL.replace("[spiral-wind]", f"[{ROOT / 'missions' / 'hover.yaml'}]"))
    with pytest.raises(ConfigError, match="mission files fly only through the SITL pair"):
        load_spec(p).runs("in-process")


def _boom(params):
    if params["draw"] == 2:
        raise RuntimeError("injected failure")
    return _real_fly(params)


from closedloop.sweep import worker as _worker  # noqa: E402

_real_fly = _worker.fly_in_process


def test_a_run_that_raises_or_diverges_is_a_recorded_outcome_not_the_end_of_the_sweep(tmp_path, monkeypatch):
    p = tmp_path / "s.yaml"
    p.write_text(SMALL.replace("draws: 10", "draws: 4").replace("duration_s: 6", "duration_s: 5.5")
                 .replace("  sensors: mocap\n", "  sensors: mocap\n  thrust_scale: {grid: [1.0, 0.3]}\n"))
    # thrust x0.3 cannot lift the vehicle: it falls and is lost
    monkeypatch.setattr(_worker, "fly_in_process", _boom)            # the forked workers inherit it
    outcome = run_sweep(load_spec(p), tmp_path / "o", engine="pool", jobs=2, plots=True, progress=False,
                        log=lambda m: None)
    recs = list(records(tmp_path / "o").values())
    assert outcome.flown == len(recs) == 16
    errors = [r for r in recs if r["outcome"] == "error"]
    assert len(errors) == 4 and all(r["params"]["draw"] == 2 for r in errors)
    assert errors[0]["reason"] == "RuntimeError: injected failure"
    lost = [r for r in recs if r["outcome"] == "diverged"]
    assert {r["params"]["axes"]["thrust_scale"] for r in lost} == {0.3} and len(lost) == 6
    assert all(r["reason"].startswith("diverged at t = ") for r in lost)
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    g = {json.dumps(x["group"], sort_keys=True): x for x in s["groups"]}
    weak = g[json.dumps({"case": "spiral-wind", "thrust_scale": 0.3}, sort_keys=True)]
    st = weak["controllers"]["smc-aladrc"]["rmse_m"]
    assert (st["runs"], st["diverged"], st["errors"], st["median"]) == (4, 3, 1, "inf")
    assert weak["paired"][0]["pairs"] == 3 and weak["paired"][0]["ties"] == 3
    # errors fly again on request
    monkeypatch.setattr(_worker, "fly_in_process", _real_fly)
    again = run_sweep(load_spec(p), tmp_path / "o", engine="serial", plots=False, progress=False,
                      log=lambda m: None, retry_errors=True)
    assert again.flown == 4
    assert sum(r["outcome"] == "error" for r in records(tmp_path / "o").values()) == 0


def test_draws_are_independent_of_order_other_axes_and_the_number_of_draws(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(SMALL)
    a = load_spec(p).runs()
    p.write_text(SMALL.replace("draws: 10", "draws: 12").replace("  sensors: mocap\n",
                                                                  "  sensors: mocap\n  inertia_scale: {uniform: [0.7, 1.3]}\n"))
    b = load_spec(p).runs()
    for ra, rb in zip(a, b[:20]):
        assert ra.params["axes"]["mass_scale"] == rb.params["axes"]["mass_scale"]
        assert ra.params["seed"] == rb.params["seed"]
    p.write_text(SMALL.replace("draws: 10", "draws: 12"))
    c = load_spec(p).runs()
    assert [r.key for r in c[:20]] == [r.key for r in a]          # growing draws keeps the first runs
    p.write_text(SMALL.replace("seed: 5", "seed: 6"))
    assert load_spec(p).runs()[0].params["axes"]["mass_scale"] != a[0].params["axes"]["mass_scale"]
    p.write_text(SMALL + "paired: false\ncompare: []\n")
    un = load_spec(p).runs()
    assert un[0].params["axes"] != un[1].params["axes"] and un[0].pair != un[1].pair


def test_axes_map_onto_the_plant_airframe_and_run_keywords():
    from quadcommon.airframe import load_airframe
    af = load_airframe("iris")
    p = ax.perturb(af, dict(mass_scale=1.2, inertia_scale=0.5, motor_tau_scale=2.0, thrust_scale=0.9))
    assert p.mass_kg == pytest.approx(1.8) and p.inertia_kg_m2[2] == pytest.approx(0.5 * af.inertia_kg_m2[2])
    assert p.motor_tau_up_s == pytest.approx(2 * af.motor_tau_up_s) and p.thrust_max_n == pytest.approx(5.4)
    assert ax.perturb(af, {}) is af
    assert ax.run_keywords({}) == {}
    assert ax.run_keywords({"sensors": "mocap-noisy"}) == dict(noise_pos_m=0.005, noise_att_rad=0.002,
                                                              meas_delay_s=0.01)
    assert ax.run_keywords({"sensors": "mocap-noisy", "delay_s": 0.0})["meas_delay_s"] == 0.0


def test_runner_keywords_for_sweeps_keep_the_default_flight_and_do_what_they_say():
    from closedloop.runner import run
    from quadcommon.airframe import load_airframe
    af = load_airframe("iris")
    base = run("iris", "ladrc", "step", duration_s=1.0)
    same = run(af, "ladrc", "step", duration_s=1.0, controller_airframe=af, meas_delay_s=0.0)
    assert (base.pos == same.pos).all() and (base.thrust_n == same.thrust_n).all()
    heavy = ax.perturb(af, {"mass_scale": 1.2})
    unknown = run(heavy, "ladrc", "step", duration_s=1.0, controller_airframe=af)
    known = run(heavy, "ladrc", "step", duration_s=1.0)
    assert not (unknown.thrust_n == known.thrust_n).all()
    late = run("iris", "ladrc", "step", duration_s=1.0, meas_delay_s=0.02)
    assert late.status == "ok" and not (late.pos == base.pos).all()
    noisy = run("iris", "ladrc", "hover", duration_s=0.5, noise_pos_m=0.01, seed=1)
    step = lambda a: float(abs(a[1:, 0] - a[:-1, 0]).max())         # per-tick jumps
    assert step(noisy.est_pos) > 0.01 and step(noisy.pos) < 1e-3     # measured noisy, recorded true
    with pytest.raises(ValueError, match="meas_delay_s"):
        run("iris", "ladrc", "hover", duration_s=0.1, meas_delay_s=-1.0)


@pytest.mark.slow
def test_one_run_through_the_real_sitl_pair(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(f"name: sitl\ncases: [{ROOT / 'missions' / 'hover.yaml'}]\ncontrollers: [smc-aladrc]\n"
                 "axes:\n  mass_scale: 1.1\n  wind_scale: 0.05\nmetrics: [rmse_m, max_err_m]\n")
    spec = load_spec(p)
    with pytest.raises(Exception, match="in-process metrics"):
        bad = tmp_path / "b.yaml"
        bad.write_text(p.read_text().replace("[rmse_m, max_err_m]", "[rmse5_m]"))
        load_spec(bad).runs("sitl")
    outcome = run_sweep(spec, tmp_path / "o", runner="sitl", engine="serial", plots=False, progress=False,
                        log=lambda m: None)
    (rec,) = records(tmp_path / "o").values()
    assert rec["outcome"] == "ok", rec["reason"]
    assert rec["params"]["runner"] == "sitl" and outcome.flown == 1
    assert 0.0 < rec["metrics"]["rmse_m"] < 0.05 and rec["metrics"]["max_err_m"] < 0.2
