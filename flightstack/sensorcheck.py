"""Stuck-sensor detection (pure).

A failed sensor often does not go quiet: its driver goes on publishing the last reading with
fresh timestamps. PX4's data validator (src/lib/sensor_calibration, DataValidator) catches this
by counting repeats: a reading exactly equal to the one before, VALUE_EQUAL_COUNT (100) times in
a row, is stale. A live sensor never repeats that long in flight: its noise and its least
significant bit move every sample.

Here:
- gyro and accelerometer: a noise-free simulated IMU (the `none` profile) repeats exactly on
  the ground and even in a symmetric vertical climb (zero rates, one thrust), and such a reading
  is true. So an IMU sensor is stale when it has repeated IMU_REPEATS times while the flight
  controller's actuator model says it must have changed: the motors' angular acceleration,
  integrated since the gyro last changed, reaches GYRO_MOVED_RAD_S; their specific force has
  moved ACCEL_MOVED_M_S2 from what it was when the accelerometer last changed.
- GPS, barometer and magnetometer: a noise-free sensor repeats in a hover too, and a frozen
  reading that still agrees with the estimate misleads nobody. So an aiding sensor is stale
  when its reading has repeated AIDING_REPEATS times and the estimator is rejecting it: it
  disagrees with the motion the IMU sees. A GPS fix that repeats while the vehicle moves (it
  reports a speed of MOVING_M_S or more, or the motors have changed the velocity by that much
  since the fix last changed) contradicts itself, and is stale after MOVING_REPEATS: its
  frozen velocity would otherwise drag the estimate along until the position is rejected.

A stale sensor becomes live again at its first changed reading.
"""
from __future__ import annotations

IMU_REPEATS = 100             # PX4's VALUE_EQUAL_COUNT_DEFAULT; 0.4 s at 250 Hz
GYRO_MOVED_RAD_S = 0.05       # about 3 deg/s
ACCEL_MOVED_M_S2 = 0.5
AIDING_REPEATS = 5            # GPS fixes (1 s at 5 Hz), baro and mag samples
MOVING_REPEATS = 2            # GPS fixes that repeat while reporting a speed
MOVING_M_S = 0.5              # (the speed noise of a receiver is a few cm/s)

NAMES = ("accelerometer", "gyroscope", "magnetometer", "barometer", "gps")   # as core.SENSOR_FIELDS


class _Repeats:
    __slots__ = ("last", "count")

    def __init__(self):
        self.last = None
        self.count = 0

    def add(self, value) -> int:
        if value == self.last:
            self.count += 1
        else:
            self.last, self.count = value, 0
        return self.count


class StuckCheck:
    """Feed each new reading; `stale` holds the names of the sensors found stuck."""

    def __init__(self):
        self._rep = {n: _Repeats() for n in NAMES}
        self.stale: set[str] = set()

    def reset(self) -> None:
        self.__init__()

    def last(self, name: str):
        """The last reading of this sensor (None before the first)."""
        return self._rep[name].last

    def imu(self, name: str, value, moved: bool) -> bool:
        """A gyroscope or accelerometer reading, and whether the actuator model says it must
        have changed since it last did (module docstring); True if that sensor is stale."""
        r = self._rep[name]                  # _Repeats.add and _mark, inline: every IMU sample
        if value == r.last:
            n = r.count = r.count + 1
        else:
            r.last, r.count = value, 0
            self.stale.discard(name)
            return False
        stale = name in self.stale or (moved and n >= IMU_REPEATS)
        if stale:
            self.stale.add(name)
        else:
            self.stale.discard(name)
        return stale

    def aiding(self, name: str, value, rejected: bool, moving: bool = False) -> bool:
        """A GPS, baro or mag reading and whether the estimator rejected that sensor's last
        measurement; for GPS also whether the vehicle is moving (see the module docstring).
        True if stale."""
        n = self._rep[name].add(value)
        if n == 0:
            return self._mark(name, False)
        return self._mark(name, name in self.stale or (rejected and n >= AIDING_REPEATS)
                          or (moving and n >= MOVING_REPEATS))

    def _mark(self, name: str, stale: bool) -> bool:
        if stale:
            self.stale.add(name)
        else:
            self.stale.discard(name)
        return stale
