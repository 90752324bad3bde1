"""Fixed-rate scheduling in simulated time: tasks run at integer divisors of the base tick.

The base tick is the control rate (one tick per HIL_SENSOR). Rates are checked at start-up, so a
task can never drift or alias against the tick.
"""
from __future__ import annotations


class RateError(ValueError):
    pass


class Scheduler:
    def __init__(self, base_hz: float, tasks: dict[str, float]):
        if not base_hz > 0:
            raise RateError(f"control rate must be positive, got {base_hz:g} Hz")
        self.base_hz = base_hz
        self.divisors: dict[str, int] = {}
        for name, hz in tasks.items():
            ratio = base_hz / hz
            div = int(round(ratio))
            if div < 1 or abs(ratio - div) > 1e-9:
                raise RateError(f"{name} rate {hz:g} Hz is not an integer divisor of the control rate "
                                f"{base_hz:g} Hz")
            self.divisors[name] = div
        self.tick = 0

    def due(self, name: str) -> bool:
        """Whether task `name` runs on the current tick."""
        return self.tick % self.divisors[name] == 0

    def advance(self) -> None:
        self.tick += 1
