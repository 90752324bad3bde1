"""The Earth's magnetic field, shared by the plant's magnetometer and the estimator's heading.

One constant vector: the field at the default home (Zurich; about 21 uT north, 1.5 uT east,
43 uT down, as the World Magnetic Model gives there). It is used wherever home is: a SITL flight
covers a few kilometres, over which the real field barely changes, and both processes must agree
on it, as PX4's EKF2 agrees with its simulator through the same WMM tables. A real flight
controller looks the declination up for its position (EKF2_DECL_TYPE); ours looks it up here.
"""
from __future__ import annotations

import math

EARTH_FIELD_NED_GAUSS: tuple[float, float, float] = (0.21, 0.015, 0.43)


def declination_rad(field_ned_gauss=EARTH_FIELD_NED_GAUSS) -> float:
    """Angle from true north to magnetic north, positive east (rad)."""
    return math.atan2(field_ned_gauss[1], field_ned_gauss[0])


def inclination_rad(field_ned_gauss=EARTH_FIELD_NED_GAUSS) -> float:
    """Dip of the field below the horizontal (rad, positive down)."""
    n, e, d = field_ned_gauss
    return math.atan2(d, math.hypot(n, e))
