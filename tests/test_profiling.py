"""The --profile measurement (quadcommon.profiling): exclusive phases, the steps' wall-time
distribution, and the plant's report of both (nothing is wrapped without the option)."""
import pytest

from quadcommon.profiling import HIST_US, OTHER, Profile
from tests.test_plant_process import PERIOD_US, connect, fc_factory, fly, start_plant  # noqa: F401


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class Work:
    def __init__(self, clock, inner=None):
        self.clock, self.inner = clock, inner

    def run(self, s, inner_s=0.0):
        self.clock.t += s
        if self.inner is not None:
            self.inner.run(inner_s)
        return "done"


def test_phases_are_exclusive_and_add_up_to_the_wall_time():
    clock = Clock()
    prof = Profile(clock)
    inner = Work(clock)
    outer = Work(clock, inner)
    prof.patch(inner, "run", "inner")
    prof.patch(outer, "run", "outer")
    prof.start()
    clock.t += 1e-3                                  # outside everything: other
    assert outer.run(2e-3, 5e-3) == "done"           # 2 ms its own, 5 ms in the nested call
    r = prof.report(steps=2)
    us = r["per_step_us"]
    assert us["outer"] == pytest.approx(1000.0) and us["inner"] == pytest.approx(2500.0)
    assert us[OTHER] == pytest.approx(500.0)
    assert sum(us.values()) * 2 == pytest.approx(r["wall_s"] * 1e6)
    assert r["calls_per_step"] == {"outer": 0.5, "inner": 0.5} and r["wrapped_calls"] == 2
    assert r["step_us"] is None                      # no step marker was set


def test_step_distribution_names_the_slow_steps_share_of_the_mean():
    clock = Clock()
    prof = Profile(clock)
    w = Work(clock)
    prof.mark_steps(w, "run")
    prof.start()
    # 990 steps of 100 us and 10 of 5 ms (the last interval ends at the 1001st call)
    for k in range(1001):
        w.run(5e-3 if k % 100 == 99 else 100e-6)
    d = prof.report(1000)["step_us"]
    assert d["steps"] == 1000
    assert (d["p50"], d["p90"], d["p99"]) == (100.0, 100.0, 100.0) and d["p99.9"] == 5000.0
    assert d["max"] == pytest.approx(5000.0)
    assert d["mean"] == pytest.approx((990 * 100 + 10 * 5000) / 1000)
    # without the slowest 1 % (the ten long ones) the mean would be 100 us: 49 us is theirs
    assert d["slowest_1pct_of_mean"] == pytest.approx(49.0)
    prof.start()                                     # start() forgets the steps so far
    w.run(0.0)
    assert prof.report(0)["step_us"] is None


def test_a_step_longer_than_the_histogram_counts_at_its_real_length():
    clock = Clock()
    prof = Profile(clock)
    w = Work(clock)
    prof.mark_steps(w, "run")
    w.run(0.5)                                       # 500 ms, past HIST_US
    w.run(0.0)
    d = prof.report(1)["step_us"]
    assert HIST_US < 500_000 and d["max"] == pytest.approx(500_000.0) and d["mean"] == pytest.approx(500_000.0)


def test_the_plant_reports_its_phases_and_steps_only_when_asked(start_plant, fc_factory):
    plant, fc = connect(start_plant, fc_factory, "--speed", "max", "--profile")
    fly(fc, 200)
    assert plant.stop() == 0
    p = plant.stats()["profile"]
    us = p["per_step_us"]
    for phase in ("physics", "sensors", "encode", "send", "decode", "wait for the flight controller"):
        assert us[phase] > 0.0, phase
    d = p["step_us"]
    assert d["steps"] >= 199 and 0 < d["p50"] <= d["p90"] <= d["p99"] <= d["max"]
    # the plant's steps at --speed max are paced by this test's FakeFC: nowhere near 20 ms
    assert d["mean"] == pytest.approx(p["wall_s"] / p["steps"] * 1e6, rel=0.2)

    plant, fc = connect(start_plant, fc_factory, "--speed", "max")
    fly(fc, 20)
    assert plant.stop() == 0
    assert plant.stats()["profile"] is None
