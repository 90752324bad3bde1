"""Where a process's wall time goes, by phase: the `--profile` option of both processes.

The profiler is not in the hot path unless asked for: a process that profiles replaces a few
bound methods of its own objects (an instance attribute shadows the class's method) with timed
wrappers made here, before its loop starts; a process that does not runs its code untouched.

Time is attributed exclusively: at every moment exactly one phase is charged, the innermost
wrapped call running, or `other` outside all of them. So the phases add up to the wall time
from `start()` to `report()`, and a nested phase (decoding inside a wait loop, say) is not
counted twice. Each wrapped call costs two clock reads and a Python frame, about 0.3 us here:
with a dozen per step that is a few microseconds of a step of a hundred or more, and the
report carries the count of wrapped calls so that the overhead can be estimated.

`mark_steps` marks one call a step (the plant's exchange): the report then also gives the
distribution of the steps' wall times, which shows whether a mean is made by every step or by a
few slow ones.

This module is pure: the clock is injected (the processes pass time.perf_counter).
"""
from __future__ import annotations

from typing import Callable

OTHER = "other"
HIST_US = 20000                  # step intervals are binned to the µs up to 20 ms; longer ones share the last bin


class Profile:
    """Exclusive wall time and call counts per phase."""

    def __init__(self, clock: Callable[[], float]):
        self.clock = clock
        self.seconds: dict[str, float] = {OTHER: 0.0}
        self.calls: dict[str, int] = {OTHER: 0}
        self._stack = [OTHER]
        self._mark = clock()
        self._start = self._mark
        self._hist: list[int] | None = None      # step intervals, µs bins (mark_steps)
        self._last_step: float | None = None
        self._longest = 0.0

    def start(self) -> None:
        """Forget everything so far: measure from now (the first lockstep step, say)."""
        for k in self.seconds:
            self.seconds[k] = 0.0
            self.calls[k] = 0
        if self._hist is not None:
            self._hist = [0] * (HIST_US + 1)
        self._last_step, self._longest = None, 0.0
        self._mark = self._start = self.clock()

    def mark_steps(self, obj, name: str) -> None:
        """Take each call of `obj.name` (one a step) as the start of a step, and keep the
        distribution of the intervals between them: `report`'s "step_us". Its time is charged to
        whatever phase is running, as the rest of the caller's."""
        fn = getattr(obj, name)
        self._hist = [0] * (HIST_US + 1)
        clock, prof = self.clock, self

        def marked(*args, **kwargs):
            now = clock()
            last = prof._last_step
            prof._last_step = now
            if last is not None:
                dt = now - last
                us = round(dt * 1e6)
                prof._hist[us if us < HIST_US else HIST_US] += 1
                if dt > prof._longest:
                    prof._longest = dt
            return fn(*args, **kwargs)
        marked.__wrapped__ = fn
        setattr(obj, name, marked)

    def _step_distribution(self) -> dict | None:
        """Percentiles of the step intervals (µs, to the bin), the longest, the mean, and how
        much of the mean the slowest 1 % of steps make (their excess over the rest's mean)."""
        hist = self._hist
        n = sum(hist) if hist is not None else 0
        if not n:
            return None
        out: dict = {"steps": n}
        want = [("p50", 0.50), ("p90", 0.90), ("p99", 0.99), ("p99.9", 0.999)]
        seen, k = 0, 0
        total, slow_n, slow_sum = 0.0, 0, 0.0
        cut = n - max(1, n // 100)                # the steps ranked above this are the slowest 1 %
        for us, c in enumerate(hist):
            if not c:
                continue
            mid = us if us < HIST_US else self._longest * 1e6
            while k < len(want) and seen + c >= want[k][1] * n:
                out[want[k][0]] = float(us)
                k += 1
            above = max(0, seen + c - max(seen, cut))
            slow_n += above
            slow_sum += above * mid
            total += c * mid
            seen += c
        mean = total / n
        rest = (total - slow_sum) / (n - slow_n) if n > slow_n else mean
        out.update(max=self._longest * 1e6, mean=mean, slowest_1pct_of_mean=(slow_sum - slow_n * rest) / n)
        return out

    def wrap(self, fn: Callable, phase: str) -> Callable:
        """`fn`, charging its time (less that of wrapped calls inside it) to `phase`."""
        self.seconds.setdefault(phase, 0.0)
        self.calls.setdefault(phase, 0)
        clock, seconds, calls, stack = self.clock, self.seconds, self.calls, self._stack
        prof = self

        def timed(*args, **kwargs):
            now = clock()
            seconds[stack[-1]] += now - prof._mark
            stack.append(phase)
            prof._mark = now
            try:
                return fn(*args, **kwargs)
            finally:
                now = clock()
                seconds[phase] += now - prof._mark
                calls[phase] += 1
                stack.pop()
                prof._mark = now
        timed.__wrapped__ = fn
        return timed

    def patch(self, obj, name: str, phase: str) -> None:
        """Shadow `obj.name` (a bound method) with its timed wrapper."""
        setattr(obj, name, self.wrap(getattr(obj, name), phase))

    def report(self, steps: int) -> dict:
        """{"wall_s", "steps", "wrapped_calls", "per_step_us": {phase: us}} from start() to now."""
        now = self.clock()
        seconds = dict(self.seconds)
        seconds[self._stack[-1]] += now - self._mark
        wall = now - self._start
        n = max(steps, 1)
        return {
            "wall_s": wall,
            "steps": steps,
            "wrapped_calls": sum(self.calls.values()),
            "per_step_us": {k: v / n * 1e6 for k, v in sorted(seconds.items(), key=lambda kv: -kv[1])},
            "calls_per_step": {k: c / n for k, c in self.calls.items() if k != OTHER},
            "step_us": self._step_distribution(),
        }
