"""The axes a sweep can vary, and how each one lands in a flight.

Three kinds of axis:
- airframe scale factors, applied to the plant's airframe with `dataclasses.replace` (the
  controller keeps the nominal airframe unless the spec says `controller_model: true`);
- numeric run settings (wind scale, white sensor noise, measurement delay);
- named settings (sensor profile, estimator, failure schedule), each looked up in NAMED below,
  which maps a name to `closedloop.runner.run()` keyword arguments.

NAMED is the one table to extend when the runner grows new keywords (an EKF estimator, sensor
models, failure schedules): one line per new name. A name not in it is refused when the spec is
read, with the list of known names.

Gain axes are not listed here: any `gains.<path>` axis sets one field of the controller's gain
preset (see closedloop.sweep.gainset).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from quadcommon.airframe import Airframe


@dataclass(frozen=True)
class NumericAxis:
    name: str
    lo: float
    hi: float
    lo_open: bool
    unit: str
    doc: str
    integer: bool = False

    def check(self, v: float) -> str | None:
        """None if v is a legal value, else the problem."""
        if self.integer and (isinstance(v, bool) or not isinstance(v, int)):
            return f"must be an integer, got {v!r}"
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            return f"must be a finite number, got {v!r}"
        if (v <= self.lo if self.lo_open else v < self.lo) or v > self.hi:
            left = "(" if self.lo_open else "["
            return f"must be in {left}{self.lo:g}, {self.hi:g}], got {v:g}"
        return None


# airframe scale factors: axis -> (Airframe fields it multiplies)
AIRFRAME_SCALES = {
    "mass_scale": ("mass_kg",),
    "inertia_scale": ("inertia_kg_m2",),
    "motor_tau_scale": ("motor_tau_up_s", "motor_tau_down_s"),
    "thrust_scale": ("thrust_max_n",),       # the thrust coefficient: +-10 % -> 0.9..1.1
}

NUMERIC = {a.name: a for a in (
    NumericAxis("mass_scale", 0.0, 10.0, True, "", "multiplies the plant's mass"),
    NumericAxis("inertia_scale", 0.0, 10.0, True, "", "multiplies the plant's inertia (all three axes)"),
    NumericAxis("motor_tau_scale", 0.0, 20.0, False, "", "multiplies the plant's motor time constants"),
    NumericAxis("thrust_scale", 0.0, 10.0, True, "", "multiplies the plant's maximum motor thrust"),
    NumericAxis("wind_scale", 0.0, 10.0, False, "", "the eq. 38 wind at this scale (0 = calm)"),
    NumericAxis("noise_pos_m", 0.0, 10.0, False, "m", "white noise on the measured position (std)"),
    NumericAxis("noise_att_rad", 0.0, 1.0, False, "rad", "white noise on the measured attitude (std)"),
    NumericAxis("delay_s", 0.0, 1.0, False, "s", "delay of the measured state (whole control ticks)"),
    NumericAxis("seed", 0.0, 2.0 ** 31 - 1, False, "", "the run's seed (default: derived per draw)",
                integer=True),
)}

# numeric axis -> the run() keyword it sets
RUN_KEYWORD = {"noise_pos_m": "noise_pos_m", "noise_att_rad": "noise_att_rad", "delay_s": "meas_delay_s"}

# named axis -> name -> run() keyword arguments. Extend here (one line per name).
NAMED: dict[str, dict[str, dict]] = {
    "sensors": {
        "truth": {},
        "mocap": {"noise_pos_m": 0.001, "noise_att_rad": 0.0005},
        "mocap-noisy": {"noise_pos_m": 0.005, "noise_att_rad": 0.002, "meas_delay_s": 0.01},
        "gps-grade": {"noise_pos_m": 0.05, "noise_att_rad": 0.002, "meas_delay_s": 0.01},
    },
    "estimator": {
        "truth": {},               # "ekf": {"estimator": "ekf"} once the runner has one
    },
    "failure": {
        "none": {},                # failure schedules, once the runner has them
    },
}
NAMED_DEFAULT = {"sensors": "truth", "estimator": "truth", "failure": "none"}

ALL = tuple(NUMERIC) + tuple(NAMED)


def is_gain_axis(name: str) -> bool:
    return name.startswith("gains.")


def known_axes_text() -> str:
    return ", ".join(ALL) + ", gains.<path>"


def perturb(af: Airframe, values: dict) -> Airframe:
    """The plant's airframe: `af` with the airframe scale axes in `values` applied."""
    changes = {}
    for axis, fields in AIRFRAME_SCALES.items():
        k = values.get(axis, 1.0)
        if k == 1.0:
            continue
        for f in fields:
            v = getattr(af, f)
            changes[f] = tuple(k * x for x in v) if isinstance(v, tuple) else k * v
    return replace(af, **changes) if changes else af


def run_keywords(values: dict) -> dict:
    """run() keyword arguments of the sensing, estimator and failure axes in `values`. A named
    profile's settings come first; explicit numeric axes override them."""
    kw: dict = {}
    for axis, table in NAMED.items():
        kw.update(table[values.get(axis, NAMED_DEFAULT[axis])])
    for axis, keyword in RUN_KEYWORD.items():
        if axis in values:
            kw[keyword] = values[axis]
    return kw
