"""In-process closed-loop flights (no sockets) of the evaluation protocol, asserted on bands.

Bands are stated per airframe, case and controller; each is about twice the figure measured
when it was set (the measured figure is in the comment), so that it catches a regression and
fails for a known-worse controller (PID's 9.7 mm x RMSE on the calm spiral, its 284 mm in wind).
Metrics are those of closedloop.metrics (t > 2 s, against the raw reference).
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


# (airframe, case, controller): RMSE band per axis (m), max-error band per axis (m).
# Measured at 500 Hz (250 Hz within 5 %), in mm: RMSE x/y/z; max x/y/z.
TRACKING_BANDS = {
    # 2.5/0.7/4.1; 18/6/51
    ("iris", "spiral", "smc-aladrc"): ((0.006, 0.0015, 0.009), (0.040, 0.012, 0.105)),
    # 3.1/0.9/3.7; 22/8/48
    ("iris", "spiral", "ladrc"): ((0.007, 0.002, 0.008), (0.045, 0.016, 0.100)),
    # 23.6/19.8/6.2; 49/35/58
    ("iris", "spiral-wind", "smc-aladrc"): ((0.045, 0.040, 0.013), (0.100, 0.075, 0.120)),
    # 30.5/25.5/6.5; 64/46/54
    ("iris", "spiral-wind", "ladrc"): ((0.060, 0.050, 0.013), (0.130, 0.095, 0.110)),
    # the paper airframe catches up with the spiral's 1.8 m offset by about 3 s: hence max z.
    # 10.4/0.7/69.0; 103/4/623
    ("paper", "spiral", "smc-aladrc"): ((0.021, 0.0015, 0.140), (0.21, 0.008, 1.25)),
    ("paper", "spiral", "ladrc"): ((0.021, 0.002, 0.140), (0.21, 0.010, 1.25)),
    # 34.8/28.1/70.3; 97/50/630
    ("paper", "spiral-wind", "smc-aladrc"): ((0.070, 0.056, 0.140), (0.20, 0.10, 1.26)),
    # 43.3/35.8/70.5; 93/64/631
    ("paper", "spiral-wind", "ladrc"): ((0.087, 0.072, 0.141), (0.19, 0.13, 1.26)),
    # 34.3/27.5/70.2; 97/50/630 and 43.7/35.3/70.5; 93/64/631
    ("paper", "spiral-wind-noyaw", "smc-aladrc"): ((0.069, 0.055, 0.140), (0.20, 0.10, 1.26)),
    ("paper", "spiral-wind-noyaw", "ladrc"): ((0.087, 0.071, 0.141), (0.19, 0.13, 1.26)),
}


@pytest.mark.parametrize("rate", RATES)
@pytest.mark.parametrize("airframe,case,controller", sorted(TRACKING_BANDS))
def test_tracking_within_bands(airframe, case, controller, rate):
    m = metrics(airframe, controller, case, rate)
    assert not m["diverged"]
    rmse_band, max_band = TRACKING_BANDS[(airframe, case, controller)]
    for axis, band, mband in zip("xyz", rmse_band, max_band):
        assert m["rmse_m"][axis] < band, (axis, m["rmse_m"])
        assert m["max_err_m"][axis] < mband, (axis, m["max_err_m"])


def test_the_spiral_band_fails_for_pid():
    """The SMC&A-LADRC band tells it from PID (9.7 mm x RMSE)."""
    rmse_band = TRACKING_BANDS[("iris", "spiral", "smc-aladrc")][0]
    pid = metrics("iris", "pid", "spiral", 500.0)["rmse_m"]
    assert pid["x"] > rmse_band[0], pid


# (airframe, controller): first-step 2 % settling (s), overshoot (%), second level within 5 cm
# (s), disturbance peak x (m), recovery (s). Measured (500 Hz; 250 Hz alike):
#   iris smc-aladrc  2.27 s, 0.12 % (z), 2.07 s, 79 mm, 0.74 s
#   iris ladrc       2.40 s, 0.44 % (z), 2.22 s, 91 mm, 1.06 s
#   paper smc-aladrc 3.10 s, 0.34 % (z), 2.52 s, 222 mm, 2.79 s
#   paper ladrc      3.10 s, 0.27 % (z), 2.61 s, 230 mm, 2.92 s
STEP_BANDS = {
    ("iris", "smc-aladrc"): (2.9, 0.35, 2.8, 0.12, 1.6),
    ("iris", "ladrc"): (3.0, 1.3, 3.0, 0.14, 2.2),
    ("paper", "smc-aladrc"): (4.0, 1.0, 3.5, 0.45, 5.0),
    ("paper", "ladrc"): (4.0, 0.8, 3.5, 0.46, 5.0),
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


def test_pid_fails_the_disturbance_band():
    m = metrics("iris", "pid", "step", 500.0)
    assert m["disturbance"]["peak_dev_m"]["x"] > STEP_BANDS[("iris", "smc-aladrc")][3]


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
    # CONTROL.md: w0 = 20 rad/s tolerated 2 mm of position noise.
    tr = run("iris", "smc-aladrc", "spiral", noise_pos_m=0.002, seed=1)
    m = evaluate(tr, "spiral")
    assert not m["diverged"] and max(m["rmse_m"].values()) < 0.03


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
    """px4-gz sensors and the EKF (aligned on the known initial state). Measured: RMSE 33/28/21 mm
    (the estimate's GPS error, which the vehicle follows), horizontal estimation error 40 mm,
    roll/pitch 0.09 deg, velocity 0.028 m/s."""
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
