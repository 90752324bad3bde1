"""Wall-clock pacing (sitl.pacing), mostly with a fake clock whose select() advances time by its
timeout, so nothing here sleeps except the one check against the real clock."""
import math
import random
import socket
import time

import pytest

from sitl.pacing import LatenessRecord, Pacer

T = 0.002    # control period, s


class FakeClock:
    """A wall clock that only moves when told to, or when select() waits out its timeout."""

    def __init__(self, now=1000.0):
        self.now = now
        self.select_calls = 0
        self.readable_at: list[float] = []     # times at which select() reports input

    def __call__(self):
        return self.now

    def work(self, dt):
        self.now += dt

    def select(self, r, w, x, timeout):
        self.select_calls += 1
        due = [t for t in self.readable_at if t <= self.now + timeout]
        if due:
            t = min(due)
            self.readable_at.remove(t)
            self.now = max(self.now, t)
            return (list(r), [], [])
        self.now += timeout
        return ([], [], [])


def paced(speed=1.0, clock=None, **kw):
    clock = clock or FakeClock()
    return Pacer(speed, T, clock=clock, select_fn=clock.select, **kw), clock


def test_deadlines_are_absolute_and_do_not_drift():
    pacer, clock = paced(speed=1.0)
    rng = random.Random(0)
    pacer.start(0.0)
    wall0 = clock.now
    for k in range(20000):
        t = k * T
        pacer.wait(t, [], lambda: None)
        late = pacer.release(t)
        # released exactly at wall0 + t_k: nothing accumulates over 40 simulated seconds
        assert clock.now == pytest.approx(wall0 + t, abs=1e-9)
        assert late == pytest.approx(0.0, abs=1e-9)
        clock.work(rng.uniform(0.0, 0.9 * T))      # the step's own work, always in time
    assert pacer.stats().slips == 0 and pacer.stats().missed_fraction == 0.0


def test_speed_n_divides_the_wall_time():
    pacer, clock = paced(speed=4.0)
    pacer.start(0.0)
    wall0 = clock.now
    for k in range(1000):
        pacer.wait(k * T, [], lambda: None)
        pacer.release(k * T)
    assert clock.now - wall0 == pytest.approx(999 * T / 4.0, abs=1e-9)


def test_a_late_step_does_not_move_later_deadlines():
    pacer, clock = paced(speed=1.0)
    pacer.start(0.0)
    wall0 = clock.now
    late = []
    for k in range(12):
        pacer.wait(k * T, [], lambda: None)
        late.append(pacer.release(k * T))
        if k == 4:
            clock.work(0.0105)      # one slow step: 10.5 ms, about 5 periods
    # steps 5..9 fell due during the stall and go at once, each less late; 10 and 11 are on time
    assert late == pytest.approx([0.0] * 5 + [0.0085, 0.0065, 0.0045, 0.0025, 0.0005, 0.0, 0.0], abs=1e-9)
    assert clock.now == pytest.approx(wall0 + 11 * T, abs=1e-9)     # still the original grid
    assert pacer.slips == 0
    assert pacer.stats().missed_fraction == pytest.approx(4 / 12)    # 8.5, 6.5, 4.5 and 2.5 ms > T


def test_max_speed_never_waits():
    pacer, clock = paced(speed=None)
    pacer.start(0.0)
    for k in range(1000):
        pacer.wait(k * T, [object()], lambda: pytest.fail("served input while not waiting"))
        assert pacer.release(k * T) == 0.0
    assert clock.select_calls == 0
    s = pacer.stats()
    assert (s.released, s.paced, s.lateness_p50_s, s.missed_fraction) == (1000, False, None, None)


def test_reanchors_after_a_stall_of_more_than_a_second():
    pacer, clock = paced(speed=1.0)
    pacer.start(0.0)
    for k in range(100):
        pacer.wait(k * T, [], lambda: None)
        pacer.release(k * T)
    clock.work(3.0)                               # e.g. the process was stopped for 3 s
    stalled_at = clock.now
    pacer.wait(100 * T, [], lambda: None)
    late = pacer.release(100 * T)
    assert late == pytest.approx(3.0 - T, abs=1e-9) and pacer.slips == 1
    # the next deadline is one period after the re-anchored step, not 1500 periods in the past
    pacer.wait(101 * T, [], lambda: None)
    assert clock.now == pytest.approx(stalled_at + T, abs=1e-9)
    assert pacer.release(101 * T) == pytest.approx(0.0, abs=1e-9)


def test_no_reanchor_when_less_than_a_second_behind():
    pacer, clock = paced(speed=1.0)
    pacer.start(0.0)
    clock.work(0.9)
    assert pacer.release(0.0) == pytest.approx(0.9) and pacer.slips == 0


def test_input_is_served_during_the_wait_and_the_deadline_still_holds():
    pacer, clock = paced(speed=1.0)
    pacer.start(0.0)
    wall0 = clock.now
    clock.readable_at = [wall0 + 0.0005, wall0 + 0.0012]
    served = []
    pacer.wait(T, ["sock"], lambda: served.append(clock.now))
    assert served == pytest.approx([wall0 + 0.0005, wall0 + 0.0012])
    assert clock.now == pytest.approx(wall0 + T, abs=1e-12)


def test_lateness_statistics():
    pacer, clock = paced(speed=1.0)
    pacer.start(0.0)
    wall0 = clock.now
    rng = random.Random(1)
    lateness = [rng.choice([0.0, 1e-5, 3e-4, 0.0015, 0.0025, 0.004, 0.2]) for _ in range(997)]
    lateness += [0.0, 0.0012345, 0.5]
    for k, late in enumerate(lateness):
        clock.now = wall0 + k * 1.0 + late      # steps one simulated second apart
        assert pacer.release(k * 1.0) == pytest.approx(late, abs=1e-9)
    s = pacer.stats()
    ranked = sorted(lateness)
    n = len(ranked)
    assert s.released == n and s.slips == 0
    assert s.lateness_p50_s == pytest.approx(ranked[math.ceil(0.5 * n) - 1], abs=1.01e-6)
    assert s.lateness_p99_s == pytest.approx(ranked[math.ceil(0.99 * n) - 1], abs=1.01e-6)
    assert s.lateness_max_s == pytest.approx(0.5)
    assert s.missed_fraction == pytest.approx(sum(v > T for v in lateness) / n)


def test_lateness_record_percentiles_across_the_histogram_edge():
    r = LatenessRecord(missed_after_s=0.05)
    values = [0.0001 * i for i in range(1, 901)] + [0.15, 0.3, 0.12]   # last three beyond 100 ms
    for v in values:
        r.add(v)
    ranked = sorted(values)
    for p in (1, 50, 90, 99, 99.9, 100):
        expect = ranked[max(1, math.ceil(p / 100 * len(ranked))) - 1]
        assert r.percentile(p) == pytest.approx(expect, abs=1.01e-6), p
    assert r.missed == sum(v > 0.05 for v in values)
    assert LatenessRecord(0.1).percentile(50) is None


def test_bad_speed_is_refused():
    for bad in (0.0, -1.0, math.inf, math.nan):
        with pytest.raises(ValueError, match="speed"):
            Pacer(bad, T)


def test_real_clock_and_real_select_keep_to_the_deadlines():
    """The only real-time check: 100 periods of 2 ms against time.monotonic and select()."""
    a, b = socket.socketpair()
    try:
        pacer = Pacer(1.0, T)
        b.send(b"x")                               # input waiting before the first wait
        served = []
        start = time.monotonic()
        pacer.start(0.0)
        for k in range(101):
            pacer.wait(k * T, [a], lambda: served.append(a.recv(16)))
            pacer.release(k * T)
        elapsed = time.monotonic() - start
        assert served == [b"x"]
        # absolute deadlines: the last release is due 100 periods after the first, however
        # late single wake-ups were; never early, and late only by the last wake-up (this VM
        # can deschedule a process for ~0.1 s when it is busy with other tests)
        assert 100 * T - 0.001 <= elapsed < 100 * T + 0.1, elapsed
        assert pacer.stats().released == 101 and pacer.stats().slips == 0
    finally:
        a.close()
        b.close()
