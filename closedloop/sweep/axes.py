"""The axes a sweep can vary, and how each one lands in a flight.

Three kinds of axis:
- airframe scale factors, applied to the plant's airframe with `dataclasses.replace` (the
  controller keeps the nominal airframe unless the spec says `controller_model: true`);
- numeric run settings (wind scale, white sensor noise, measurement delay);
- named settings (sensor profile, estimator, failure schedule), each looked up in NAMED below,
  which maps a name to `closedloop.runner.run()` keyword arguments.

NAMED is the one table to extend when the runner grows new keywords: one line per new name. A
name not in it is refused when the spec is read, with the list of known names. Sensing comes in
two kinds that do not mix: white noise on the true state (the truth estimator: truth, mocap, ...)
and the plant's sensor profiles flown on the EKF (none, px4-gz, adis16448, harsh); a profile
implies the EKF, and `estimator: ekf` alone flies px4-gz. `conflict` says when a combination
of values cannot be flown as written (it is refused when the spec is read).

Gain axes are not listed here: any `gains.<path>` axis sets one field of the controller's gain
preset (see closedloop.sweep.gainset).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

from quadcommon import failures as fl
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

# white noise (and a delay) on the TRUE state: the controller flies on the truth estimator
WHITE_NOISE = {
    "truth": {},
    "mocap": {"noise_pos_m": 0.001, "noise_att_rad": 0.0005},
    "mocap-noisy": {"noise_pos_m": 0.005, "noise_att_rad": 0.002, "meas_delay_s": 0.01},
    "gps-grade": {"noise_pos_m": 0.05, "noise_att_rad": 0.002, "meas_delay_s": 0.01},
}
# the plant's simulated sensor profiles (sitl/sensor_profiles): flown on the EKF
EKF_PROFILES = ("none", "px4-gz", "adis16448", "harsh")
EKF_DEFAULT_PROFILE = "px4-gz"          # the stack's default (sitl.sensor_profile.DEFAULT_PROFILE)


def _at(t_s: float, unit: fl.Unit, kind: fl.Kind, instance: int = 0) -> dict:
    return {"failures": (fl.Scheduled(t_s, fl.Failure(unit, kind, instance)),)}


# named axis -> name -> run() keyword arguments. Extend here (one line per name). Order matters:
# run_keywords applies the estimator, then the sensors (a profile names its own), then failures.
NAMED: dict[str, dict[str, dict]] = {
    "estimator": {
        "truth": {},
        "ekf": {"estimator": "ekf", "sensors": EKF_DEFAULT_PROFILE},
    },
    "sensors": {
        **WHITE_NOISE,
        **{name: {"estimator": "ekf", "sensors": name} for name in EKF_PROFILES},
    },
    # Failures at t = 10 s (mid-flight, after the 5 s start-up window of rmse5_m), applied where
    # the plant applies them. The runner flies the cascade alone: no commander, no failsafe
    # reacts (no RTL, no landing, no termination). Sensor failures need the EKF. Not offered:
    # accelerometer and gyro failures (the flight controller's sensor checks and its assumed
    # thrust model for a lost accelerometer are not in the runner, so the flight would not be
    # the vehicle's) and the battery (simulated by the flight controller).
    "failures": {
        "none": {},
        "gps-off-10s": _at(10.0, fl.Unit.GPS, fl.Kind.OFF),
        "gps-stuck-10s": _at(10.0, fl.Unit.GPS, fl.Kind.STUCK),
        "gps-wrong-10s": _at(10.0, fl.Unit.GPS, fl.Kind.WRONG),     # a 50 m jump north
        "mag-off-10s": _at(10.0, fl.Unit.MAG, fl.Kind.OFF),
        "baro-off-10s": _at(10.0, fl.Unit.BARO, fl.Kind.OFF),
        "motor1-off-10s": _at(10.0, fl.Unit.MOTOR, fl.Kind.OFF, 1),
    },
}
NAMED_DEFAULT = {"estimator": "truth", "sensors": "truth", "failures": "none"}
NAMED_LABEL = {"estimator": "estimator", "sensors": "sensor profile", "failures": "failure schedule"}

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


def on_ekf(values: dict) -> bool:
    """Whether these axis values fly on the EKF (an explicit estimator, or a sensor profile)."""
    return values.get("estimator") == "ekf" or values.get("sensors") in EKF_PROFILES


def conflict(values: dict, duration_s: float | None = None) -> tuple[str, str] | None:
    """(axis, problem) if the axis values of one run cannot be flown as written, else None.
    A random axis's value may be given as nan (drawn later: taken as non-zero)."""
    est, sens = values.get("estimator"), values.get("sensors")
    if est == "truth" and sens in EKF_PROFILES:
        return "sensors", (f"{sens!r} is a sensor profile, flown on the EKF: it cannot go with estimator "
                           "'truth' (white noise on the true state: " + ", ".join(WHITE_NOISE) + ")")
    if est == "ekf" and sens in WHITE_NOISE:
        return "sensors", (f"{sens!r} is white noise on the true state, which the EKF does not fly on; "
                           "with estimator 'ekf' name a sensor profile: " + ", ".join(EKF_PROFILES))
    ekf = on_ekf(values)
    if ekf:
        for axis in ("noise_pos_m", "noise_att_rad"):
            v = values.get(axis, 0.0)
            if v != 0.0:
                return axis, ("white noise on the true state does not apply to runs on the EKF (sensors "
                              f"{values.get('sensors', EKF_DEFAULT_PROFILE)!r}), which fly on their sensor "
                              "profile: exclude those combinations (see `exclude`) or set it to 0")
    name = values.get("failures", "none")
    for e in NAMED["failures"].get(name, {}).get("failures", ()):
        unit = fl.Unit(e.failure.unit)
        if unit is not fl.Unit.MOTOR and not ekf:
            return "failures", (f"{name!r} fails the {unit.name.lower()}, and only the EKF flies on sensors: "
                                "add estimator: ekf or a sensor profile (" + ", ".join(EKF_PROFILES) + ")")
        if duration_s is not None and e.t_s >= duration_s:
            return "failures", (f"{name!r} happens at t = {e.t_s:g} s, but the flight lasts {duration_s:g} s "
                                "(see duration_s)")
    return None


def run_keywords(values: dict) -> dict:
    """run() keyword arguments of the estimator, sensing and failure axes in `values`. A named
    profile's settings come first; explicit numeric axes override them."""
    kw: dict = {}
    for axis, table in NAMED.items():
        kw.update(table[values.get(axis, NAMED_DEFAULT[axis])])
    for axis, keyword in RUN_KEYWORD.items():
        if axis in values:
            kw[keyword] = values[axis]
    return kw
