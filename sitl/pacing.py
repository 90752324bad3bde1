"""Wall-clock pacing of simulated time (docs/sim-link.md, "Pacing"); separate from the lockstep.

Step k is released at the absolute deadline wall0 + t_k / speed: deadlines never accumulate
error, however late one step is. The wait is the timeout of `select()` on the plant's socket, so
datagrams that arrive meanwhile are still served (a sleep loop misses 12-14 % of 1 kHz periods
here, and serves nothing). More than `stall_s` behind, the pacer re-anchors wall0 on the present
(a "slip") rather than racing through the backlog. `speed=None` is `--speed max`: no waiting.

Besides app.py's link-loss timers this is the only code in `sitl` that reads the wall clock; the
clock and select are injectable so tests need not sleep.
"""
from __future__ import annotations

import math
import select as _select
import time
from typing import Callable, NamedTuple

STALL_S = 1.0                  # re-anchor when more than this far behind
_BIN_S = 1e-6                  # lateness histogram resolution
_BINS = 100_000                # 1 us bins up to 100 ms; later steps are kept exactly


class PacingStats(NamedTuple):
    released: int              # steps released
    paced: bool                # False at --speed max (no deadlines, so no lateness)
    lateness_p50_s: float | None
    lateness_p99_s: float | None
    lateness_max_s: float | None
    missed_fraction: float | None  # share of steps released later than one control period
    slips: int                 # re-anchors after falling more than STALL_S behind


class LatenessRecord:
    """Lateness of released steps (s), in fixed memory: a 1 us histogram to 100 ms, with the
    rare later ones kept exactly. Percentiles are nearest-rank, exact to 1 us."""

    def __init__(self, missed_after_s: float):
        self.missed_after_s = missed_after_s
        self.count = 0
        self.missed = 0
        self.max_s = 0.0
        self._bins = [0] * _BINS
        self._late: list[float] = []

    def add(self, late_s: float) -> None:
        if late_s < 0.0:
            late_s = 0.0
        self.count += 1
        if late_s > self.missed_after_s:
            self.missed += 1
        if late_s > self.max_s:
            self.max_s = late_s
        i = int(late_s / _BIN_S)
        if i < _BINS:
            self._bins[i] += 1
        else:
            self._late.append(late_s)

    def percentile(self, p: float) -> float | None:
        """The smallest recorded lateness (s) that at least p % of the steps do not exceed;
        histogram values read as their bin's lower edge."""
        if self.count == 0:
            return None
        rank = max(1, math.ceil(p / 100.0 * self.count))
        seen = 0
        for i, n in enumerate(self._bins):
            if n:
                seen += n
                if seen >= rank:
                    return i * _BIN_S
        return sorted(self._late)[rank - seen - 1]


class Pacer:
    """Releases simulated times at their wall-clock deadlines.

    speed:    simulated seconds per wall second, or None for as fast as possible.
    period_s: the control period (simulated s); a step released later than period_s / speed
              of wall time counts as missed.
    clock:    wall clock in seconds (monotonic); select_fn: `select.select`'s signature.
    """

    def __init__(self, speed: float | None, period_s: float, *,
                 clock: Callable[[], float] = time.monotonic,
                 select_fn=_select.select, stall_s: float = STALL_S):
        if speed is not None and not (speed > 0.0 and math.isfinite(speed)):
            raise ValueError(f"speed must be a positive finite number or max, got {speed!r}")
        self.speed = speed
        self.clock = clock
        self.select_fn = select_fn
        self.stall_s = stall_s
        self.slips = 0
        self.released = 0
        self.waited_s = 0.0        # wall time spent waiting for deadlines
        self.lateness = LatenessRecord(period_s / speed if speed else math.inf)
        self._wall0 = 0.0

    def start(self, t_sim_s: float = 0.0) -> None:
        """Anchor the pacing so that simulated time t_sim_s is due now."""
        if self.speed is not None:
            self._wall0 = self.clock() - t_sim_s / self.speed

    def deadline(self, t_sim_s: float) -> float:
        """Wall time (clock's seconds) at which t_sim_s is due."""
        return self._wall0 + t_sim_s / self.speed if self.speed is not None else -math.inf

    def wait(self, t_sim_s: float, rlist, on_readable: Callable[[], None]) -> None:
        """Return when t_sim_s is due; meanwhile call on_readable() whenever select() finds
        something in rlist readable. Returns at once at --speed max or when already due."""
        if self.speed is None:
            return
        deadline = self._wall0 + t_sim_s / self.speed
        clock, select_fn = self.clock, self.select_fn
        while True:
            now = clock()
            remaining = deadline - now
            if remaining <= 0.0:
                return
            ready = select_fn(rlist, (), (), remaining)[0]
            self.waited_s += clock() - now
            if ready:
                on_readable()

    def release(self, t_sim_s: float) -> float:
        """Record that t_sim_s is being released now; returns its lateness (s, 0 at max speed).
        Re-anchors (a slip) when more than stall_s behind."""
        self.released += 1
        if self.speed is None:
            return 0.0
        now = self.clock()
        late = now - (self._wall0 + t_sim_s / self.speed)
        self.lateness.add(late)
        if late > self.stall_s:
            self._wall0 = now - t_sim_s / self.speed
            self.slips += 1
        return late

    def stats(self) -> PacingStats:
        r = self.lateness
        if self.speed is None or r.count == 0:
            return PacingStats(self.released, self.speed is not None, None, None, None, None, self.slips)
        return PacingStats(self.released, True, r.percentile(50.0), r.percentile(99.0), r.max_s,
                           r.missed / r.count, self.slips)
