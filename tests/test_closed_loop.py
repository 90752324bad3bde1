"""In-process closed-loop flights (no sockets) of the evaluation protocol, asserted on bands.

Bands are stated per airframe and case; each is about twice the figure measured when they were
set, so they catch regressions without pinning noise. Metrics are those of closedloop.metrics.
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


# (airframe, case): RMSE band per axis (m), max-error band (m)
TRACKING_BANDS = {
    ("iris", "spiral"): ((0.015, 0.015, 0.015), 0.10),
    ("iris", "spiral-wind"): ((0.050, 0.050, 0.020), 0.20),
    ("paper", "spiral"): ((0.025, 0.025, 0.100), 0.80),   # catches up with the 1.8 m offset by 3 s
    ("paper", "spiral-wind"): ((0.070, 0.070, 0.100), 0.80),
    ("paper", "spiral-wind-noyaw"): ((0.070, 0.070, 0.100), 0.80),
}


@pytest.mark.parametrize("rate", RATES)
@pytest.mark.parametrize("controller", CTLS)
@pytest.mark.parametrize("airframe,case", sorted(TRACKING_BANDS))
def test_tracking_within_bands(airframe, case, controller, rate):
    m = metrics(airframe, controller, case, rate)
    assert not m["diverged"]
    rmse_band, max_band = TRACKING_BANDS[(airframe, case)]
    for axis, band in zip("xyz", rmse_band):
        assert m["rmse_m"][axis] < band, (axis, m["rmse_m"])
        assert m["max_err_m"][axis] < max_band, (axis, m["max_err_m"])


# airframe: first-step 2 % settling (s), overshoot (%), disturbance peak x (m), recovery (s)
STEP_BANDS = {"iris": (3.0, 5.0, 0.12, 2.5), "paper": (4.5, 5.0, None, None)}


@pytest.mark.parametrize("rate", RATES)
@pytest.mark.parametrize("controller", CTLS)
@pytest.mark.parametrize("airframe", sorted(STEP_BANDS))
def test_steps_settle_within_bands(airframe, controller, rate):
    m = metrics(airframe, controller, "step", rate)
    assert not m["diverged"]
    settle, overshoot, dev, recover = STEP_BANDS[airframe]
    first = [s for s in m["steps"] if s["t"] == 0.0]
    assert len(first) == 3
    for s in first:
        assert s["settle_2pct_s"] is not None and s["settle_2pct_s"] < settle, s
        assert s["overshoot_pct"] < overshoot, s
    # the second level (0.2 m from 5 s) is reached and held within 5 cm before the next step
    for s in m["steps"]:
        if s["t"] == 5.0:
            assert s["settle_5cm_s"] is not None and s["settle_5cm_s"] < 5.0, s
    if dev is not None:
        assert m["disturbance"]["peak_dev_m"]["x"] < dev
        assert m["disturbance"]["recover_5cm_s"] is not None
        assert m["disturbance"]["recover_5cm_s"] < recover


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
