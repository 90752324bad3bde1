"""In-process closed-loop flights (no sockets) of the evaluation protocol, asserted on bands.

Bands are stated per airframe, case and controller; each is about two to three times the figure
measured when it was set (the measured figure, the larger of 250 and 500 Hz, is in the comment),
so that it catches a regression and fails for a known-worse controller: every tracking band
fails for PID on the same case (test_every_tracking_band_fails_for_pid), every step band for PID's
disturbance rejection. Metrics are those of closedloop.metrics (against the raw reference, of the
true state), over t > 2 s and, after the start-up transient, t > 5 s. Measured 2026-12 with the
reduced-order position observer of the iris and paper presets.
"""
from functools import lru_cache

import pytest

from closedloop.metrics import evaluate
from closedloop.runner import run

RATES = (250.0, 500.0)
CTLS = ("smc-aladrc", "ladrc")


@lru_cache(maxsize=None)
def flight(airframe, controller, case, rate, mode="physical", disturbance=None, gain_scale=1.0):
    return run(airframe, controller, case, disturbance=disturbance, control_hz=rate, mode=mode,
               gain_scale=gain_scale)


@lru_cache(maxsize=None)
def metrics(airframe, controller, case, rate, mode="physical", gain_scale=1.0):
    tr = flight(airframe, controller, case, rate, mode, gain_scale=gain_scale)
    calm = flight(airframe, controller, case, rate, mode, "none", gain_scale) if case == "step" else None
    return evaluate(tr, case, calm)


# (airframe, case, controller): bands per axis x/y/z (m) on the RMSE over t > 2 s, the max error
# over t > 2 s and the RMSE over t > 5 s. Measured, in mm: RMSE; max; RMSE t > 5 s.
TRACKING_BANDS = {
    # 2.7/0.64/4.2; 19/5.7/52; 0.39/0.072/0.014
    ("iris", "spiral", "smc-aladrc"): ((0.0055, 0.0013, 0.0085), (0.040, 0.012, 0.105),
                                       (0.0009, 0.0002, 0.00004)),
    # 3.3/0.89/3.8; 23/7.5/48; 0.46/0.13/0.014
    ("iris", "spiral", "ladrc"): ((0.007, 0.0018, 0.008), (0.045, 0.015, 0.097),
                                  (0.001, 0.0003, 0.00004)),
    # 15.0/12.1/5.5; 31/21/58; 16.3/13.0/2.4
    ("iris", "spiral-wind", "smc-aladrc"): ((0.030, 0.025, 0.011), (0.062, 0.043, 0.116),
                                            (0.033, 0.026, 0.005)),
    # 19.6/15.8/5.4; 41/28/54; 21.2/17.0/3.1
    ("iris", "spiral-wind", "ladrc"): ((0.040, 0.032, 0.011), (0.082, 0.057, 0.108),
                                       (0.043, 0.034, 0.0062)),
    # the paper airframe catches up with the spiral's 1.8 m offset by about 3 s: hence z over
    # t > 2 s, and the t > 5 s window that tells the controllers apart on the calm spiral.
    # 10.5/0.72/69.0; 103/3.8/623; 0.79/0.13/0.003
    ("paper", "spiral", "smc-aladrc"): ((0.021, 0.0015, 0.140), (0.21, 0.008, 1.25),
                                        (0.0016, 0.0003, 0.00001)),
    # 10.4/0.98/69.0; 102/4.9/623; 0.97/0.20/0.001
    ("paper", "spiral", "ladrc"): ((0.021, 0.002, 0.140), (0.21, 0.010, 1.25),
                                   (0.002, 0.0004, 0.00001)),
    # 22.5/16.8/69.7; 99/30/627; 22.2/18.1/2.9
    ("paper", "spiral-wind", "smc-aladrc"): ((0.045, 0.034, 0.140), (0.20, 0.060, 1.26),
                                             (0.045, 0.037, 0.006)),
    # 27.8/21.8/69.8; 96/39/627; 28.7/23.6/3.6
    ("paper", "spiral-wind", "ladrc"): ((0.056, 0.044, 0.140), (0.19, 0.078, 1.26),
                                        (0.058, 0.048, 0.0073)),
    # 22.6/16.4/69.7; 100/29/627; 22.3/17.7/2.9 and 28.2/21.3/69.8; 96/38/627; 29.1/23.1/3.6
    ("paper", "spiral-wind-noyaw", "smc-aladrc"): ((0.046, 0.033, 0.140), (0.20, 0.059, 1.26),
                                                   (0.045, 0.036, 0.006)),
    ("paper", "spiral-wind-noyaw", "ladrc"): ((0.057, 0.043, 0.140), (0.19, 0.077, 1.26),
                                              (0.059, 0.047, 0.0073)),
}


def _violations(m, bands):
    """The (window, axis) pairs where metrics m exceed bands."""
    out = []
    for key, band in zip(("rmse_m", "max_err_m", "rmse_from_5s_m"), bands):
        out += [(key, a) for a, b in zip("xyz", band) if not m[key][a] < b]
    return out


@pytest.mark.parametrize("rate", RATES)
@pytest.mark.parametrize("airframe,case,controller", sorted(TRACKING_BANDS))
def test_tracking_within_bands(airframe, case, controller, rate):
    m = metrics(airframe, controller, case, rate)
    assert not m["diverged"]
    assert _violations(m, TRACKING_BANDS[(airframe, case, controller)]) == [], \
        (m["rmse_m"], m["max_err_m"], m["rmse_from_5s_m"])


@pytest.mark.parametrize("airframe,case", sorted({(a, c) for a, c, _ in TRACKING_BANDS}))
def test_every_tracking_band_fails_for_pid(airframe, case):
    """PID is the known-worse controller: on the calm iris spiral by its x RMSE (9.8 mm), on the
    calm paper spiral after the transient (3.6 mm x over t > 5 s), in wind by ten times."""
    m = metrics(airframe, "pid", case, 500.0)
    for ctl in CTLS:
        assert _violations(m, TRACKING_BANDS[(airframe, case, ctl)]), (ctl, m["rmse_m"], m["rmse_from_5s_m"])


def test_after_the_transient_the_ladrc_variants_track_the_calm_spiral_alike():
    """The calm-spiral advantage is the start-up transient: over t > 2 s SMC&A-LADRC's x RMSE is
    0.6 mm below LADRC's (2.6 against 3.2 mm at 500 Hz), over t > 5 s 0.06 mm (0.24 against 0.30)."""
    smc = metrics("iris", "smc-aladrc", "spiral", 500.0)
    lad = metrics("iris", "ladrc", "spiral", 500.0)
    early = lad["rmse_m"]["x"] - smc["rmse_m"]["x"]
    late = lad["rmse_from_5s_m"]["x"] - smc["rmse_from_5s_m"]["x"]
    assert early > 0.0004 and abs(late) < 0.00015, (early, late)


# (airframe, controller): first-step 2 % settling (s), overshoot (%), second level within 5 cm
# (s), disturbance peak x (m), recovery (s). Measured (the larger of 250 and 500 Hz):
#   iris smc-aladrc  2.29 s, 0.10 % (z), 2.08 s, 55 mm, 0.44 s
#   iris ladrc       2.44 s, 0.41 % (z), 2.23 s, 62 mm, 0.58 s
#   paper smc-aladrc 3.10 s, 0.28 % (z), 2.53 s, 185 mm, 2.57 s
#   paper ladrc      3.11 s, 0.25 % (z), 2.61 s, 193 mm, 2.74 s
# PID's peak deviation: 535 mm (iris), 539 mm (paper), and it does not recover within 5 cm.
STEP_BANDS = {
    ("iris", "smc-aladrc"): (2.9, 0.3, 2.8, 0.12, 1.2),
    ("iris", "ladrc"): (3.0, 1.2, 3.0, 0.14, 1.6),
    ("paper", "smc-aladrc"): (4.0, 0.8, 3.5, 0.45, 5.0),
    ("paper", "ladrc"): (4.0, 0.75, 3.5, 0.46, 5.0),
}


@pytest.mark.parametrize("rate", RATES)
@pytest.mark.parametrize("airframe,controller", sorted(STEP_BANDS))
def test_steps_settle_within_bands(airframe, controller, rate):
    m = metrics(airframe, controller, "step", rate)
    assert not m["diverged"]
    settle, overshoot, second, dev, recover = STEP_BANDS[(airframe, controller)]
    first = [s for s in m["steps"] if s["t"] == 0.0]
    assert len(first) == 3
    for s in first:
        assert s["settle_2pct_s"] is not None and s["settle_2pct_s"] < settle, s
        assert s["overshoot_pct"] < overshoot, s
    # the second level (0.2 m from 5 s) is reached and held within 5 cm before the next step
    for s in m["steps"]:
        if s["t"] == 5.0:
            assert s["settle_5cm_s"] is not None and s["settle_5cm_s"] < second, s
    assert m["disturbance"]["peak_dev_m"]["x"] < dev
    assert m["disturbance"]["recover_5cm_s"] is not None
    assert m["disturbance"]["recover_5cm_s"] < recover


@pytest.mark.parametrize("airframe", ("iris", "paper"))
def test_pid_fails_the_disturbance_bands(airframe):
    m = metrics(airframe, "pid", "step", 500.0)
    for ctl in CTLS:
        assert m["disturbance"]["peak_dev_m"]["x"] > STEP_BANDS[(airframe, ctl)][3]
    assert m["disturbance"]["recover_5cm_s"] is None


def test_smc_aladrc_beats_ladrc_and_pid_in_wind():
    smc = metrics("iris", "smc-aladrc", "spiral-wind", 500.0)["rmse_m"]["x"]
    ladrc = metrics("iris", "ladrc", "spiral-wind", 500.0)["rmse_m"]["x"]
    pid = metrics("iris", "pid", "spiral-wind", 500.0)["rmse_m"]["x"]
    assert smc < ladrc
    assert pid > smc and pid > ladrc


def test_pid_tracks_the_spiral_worse_than_both():
    smc = metrics("iris", "smc-aladrc", "spiral", 500.0)["rmse_m"]["x"]
    ladrc = metrics("iris", "ladrc", "spiral", 500.0)["rmse_m"]["x"]
    pid = metrics("iris", "pid", "spiral", 500.0)["rmse_m"]["x"]
    assert pid > smc and pid > ladrc


@pytest.mark.parametrize("rate", RATES)
def test_paper_literal_smc_settles_first_step_fast(rate):
    m = metrics("paper", "smc-aladrc", "step", rate, mode="paper-literal")
    first_x = next(s for s in m["steps"] if s["t"] == 0.0 and s["axis"] == "x")
    assert first_x["settle_2pct_s"] is not None and first_x["settle_2pct_s"] < 0.3
    lad = metrics("paper", "ladrc", "step", rate, mode="paper-literal")
    lad_x = next(s for s in lad["steps"] if s["t"] == 0.0 and s["axis"] == "x")
    assert lad_x["overshoot_pct"] > 30.0        # the paper's LADRC rings; its cascade does not
    # ...and it is a reproduction, not a flight: a motor would need thousands of newtons
    assert m["peak_thrust_n"] > 1000.0


def test_paper_gains_diverge_on_the_coupled_vehicle():
    tr = run("paper", "ladrc", "spiral", gains="paper-table")
    assert tr.diverged


def test_runs_are_deterministic():
    a = run("iris", "smc-aladrc", "spiral", disturbance="gusts", duration_s=3.0, seed=3,
            noise_pos_m=0.002)
    b = run("iris", "smc-aladrc", "spiral", disturbance="gusts", duration_s=3.0, seed=3,
            noise_pos_m=0.002)
    assert (a.pos == b.pos).all() and (a.thrust_n == b.thrust_n).all()


def test_position_observer_tolerates_sensor_noise():
    """CONTROL.md: w0 = 20 rad/s tolerated 2 mm of position noise. Measured with it: RMSE
    2.7/0.67/4.3 mm, x 0.31 mm over t > 5 s (PID: 9.7 mm, 8.6 mm over t > 5 s)."""
    tr = run("iris", "smc-aladrc", "spiral", noise_pos_m=0.002, seed=1)
    m = evaluate(tr, "spiral")
    assert not m["diverged"]
    assert [m["rmse_m"][a] < b for a, b in zip("xyz", (0.006, 0.0015, 0.010))] == [True] * 3, m["rmse_m"]
    assert m["rmse_from_5s_m"]["x"] < 0.001, m["rmse_from_5s_m"]


# -- flying on sensors (closedloop.sensing) --------------------------------------------------
def test_the_trace_records_the_true_state_and_the_estimate_apart():
    """With 50 mm of position noise the cascade is given noisy positions (est_pos), but the trace's
    pos is the plant's own, smooth path: the tracking error no longer contains the noise."""
    import numpy as np
    tr = run("iris", "pid", "spiral", duration_s=4.0, noise_pos_m=0.05, seed=2)
    assert np.std(tr.est_pos - tr.pos, axis=0) == pytest.approx([0.05] * 3, rel=0.1)
    assert np.abs(np.diff(tr.pos, axis=0)).max() < 0.01           # a few v dt; the noise steps 0.07
    clean = run("iris", "pid", "spiral", duration_s=1.0)
    assert (clean.est_pos == clean.pos).all() and (clean.est_att == clean.att).all()


def test_flies_on_the_sensors_and_the_ekf():
    """px4-gz sensors and the EKF (aligned on the known initial state). Measured: RMSE 41/37/16 mm
    (the estimate's GPS error, which the vehicle follows), horizontal estimation error 40 mm,
    roll/pitch 0.096 deg, velocity 0.028 m/s."""
    from closedloop.sensing import estimation_errors
    tr = run("iris", "smc-aladrc", "spiral", duration_s=10.0, sensors="px4-gz", estimator="ekf")
    m = evaluate(tr, "spiral")
    assert not m["diverged"] and max(m["rmse_m"].values()) < 0.07, m["rmse_m"]
    est = estimation_errors(tr)
    assert est["pos_h_m"] < 0.08 and est["roll_pitch_deg"] < 0.2 and est["vel_m_s"] < 0.06, est
    assert (tr.meta["estimator"], tr.meta["sensors"]) == ("ekf", "px4-gz")


def test_unknown_estimators_and_literal_sensing_are_refused():
    with pytest.raises(ValueError, match="unknown estimator 'kalman'"):
        run("iris", "pid", "spiral", estimator="kalman")
    with pytest.raises(ValueError, match="paper-literal mode has no sensors"):
        run("paper", "ladrc", "spiral", mode="paper-literal", estimator="ekf")
