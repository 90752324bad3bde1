"""The closed-loop runner: one flight of plant + cascade in simulated time, no I/O.

    trace = run(airframe="iris", cascade="smc-aladrc", reference="spiral", disturbance="eq38",
                control_hz=500, physics_hz=1000, duration_s=20, seed=0)

`mode="paper-literal"` flies the paper's eq. 8 taken literally (decoupled virtual inputs, nothing
saturating) with the `paper-table` gains: a reproduction of the paper's figures, not a flight.
By default the runner measures the plant's true state (optionally with seeded noise): it tests the
control law, not an estimator. `estimator="ekf"` flies on simulated sensors (`sensors`, a profile
name or file) and the EKF instead (closedloop.sensing). Either way the trace records the TRUE
state as pos/vel/att and what the cascade was given as est_pos/est_vel/est_att.

`failures` (quadcommon.failures.Scheduled entries) are injected at their simulated times where
the plant process injects them: into the sensors (so only with the EKF) or the motors. The
runner flies the cascade alone: there is no commander, so no failsafe reacts to a failure
(no RTL, no land, no motor-failure termination); the flight shows what the estimator and the
control law make of it.
"""
from __future__ import annotations

import gc
import math
import random
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Callable

import numpy as np

from quadcommon import failures as fl
from quadcommon.airframe import Airframe, load_airframe
from quadcommon.frames import quat_to_euler
from flightstack.control.cascade import Cascade, LiteralCascade, Measurement, Reference, check_cascade
from flightstack.control.gains import CascadeGains, load_preset
from sitl import disturbances
from sitl.plant import LiteralPlant, Plant, Status
from closedloop.cases import CASES
from closedloop.sensing import ESTIMATORS, SensingLoop
from flightstack.estimation import EkfParams
from sitl.sensor_profile import SensorProfile

MODES = ("physical", "paper-literal")
DIVERGED_ERROR_M = 20.0


@dataclass
class Trace:
    """Time series of one run, sampled once per control tick (after the tick's command)."""
    meta: dict
    status: str                 # "ok", or why the run stopped: nan_value, diverged, over_spin
    t: np.ndarray               # s, shape (n,)
    pos: np.ndarray             # ENU m, (n, 3)
    vel: np.ndarray             # ENU m/s, (n, 3)
    att: np.ndarray             # roll, pitch, yaw rad, (n, 3)
    ref_pos: np.ndarray         # raw reference, ENU m, (n, 3)
    ref_yaw: np.ndarray         # rad, (n,)
    target_att: np.ndarray      # attitude reference the inner loop tracked, rad, (n, 3)
    thrust_n: np.ndarray        # per-motor thrust over the interval, N, (n, 4)
    saturated: np.ndarray       # bool, (n,)
    z3: np.ndarray              # LESO total-disturbance estimates, x y z roll pitch yaw, (n, 6)
    dist_true: np.ndarray       # injected disturbance accelerations, (n, 6)
    est_pos: np.ndarray | None = None   # what the cascade was given: ENU m, (n, 3)
    est_vel: np.ndarray | None = None   # ENU m/s, (n, 3)
    est_att: np.ndarray | None = None   # roll, pitch, yaw rad, (n, 3)

    @property
    def diverged(self) -> bool:
        return self.status != "ok"

    @property
    def error(self) -> np.ndarray:
        return self.pos - self.ref_pos


def _reference(ref) -> tuple[Callable[[float], Reference], float | None, str | None]:
    if callable(ref):
        return ref, None, None
    if isinstance(ref, str):
        if ref not in CASES:
            raise ValueError(f"unknown reference {ref!r}; expected one of {', '.join(CASES)} or a function")
        c = CASES[ref]
        return c.reference, c.duration_s, c.disturbance
    raise ValueError(f"reference must be a case name or a function of time, got {ref!r}")


def run(airframe: str | Airframe = "iris", cascade: str = "smc-aladrc",
        reference: str | Callable[[float], Reference] = "spiral",
        disturbance: str | disturbances.Disturbance | None = None,
        control_hz: float = 500.0, physics_hz: float = 1000.0, duration_s: float | None = None,
        seed: int = 0, *, gain_scale: float = 1.0, mode: str = "physical",
        gains: str | CascadeGains | None = None, noise_pos_m: float = 0.0,
        noise_att_rad: float = 0.0, ground: bool = False, sensors: str | SensorProfile = "none",
        estimator: str = "truth", ekf_params: EkfParams | None = None,
        controller_airframe: str | Airframe | None = None, meas_delay_s: float = 0.0,
        failures: tuple[fl.Scheduled, ...] = ()) -> Trace:
    """Fly one closed loop. `reference` is a case name (spiral, spiral-wind, spiral-wind-noyaw,
    step, hover: it also sets the default disturbance and duration) or a function t -> Reference.
    `disturbance` is a name, a Disturbance, or None for the case's own.

    `airframe` is what the plant simulates; `controller_airframe` is the model the controller
    is built on (mixer, hover thrust, gain preset), by default the same. Sweeps pass the nominal
    airframe here and a perturbed one as `airframe`: the controller does not know the truth.
    `meas_delay_s` delays the measured state the controller sees by that many seconds (rounded
    to whole control ticks; until that much history exists it sees the initial state).
    The trace holds the true state (`pos`, `vel`, `att`: errors are the vehicle's, not the
    sensor's) and what the controller measured (`est_pos`, `est_vel`, `est_att`).

    The paper's vehicle starts at rest at the origin in free air, so by default there is no
    ground; `ground=True` adds it (z = 0, see sitl.plant).

    `estimator`: "truth" (the default: the plant's state, plus `noise_pos_m`/`noise_att_rad`) or
    "ekf" (the `sensors` profile and the EKF with `ekf_params`, aligned on the initial state).

    `failures`: Scheduled failures, each applied at the first control tick at or after its t_s
    (sensor failures need estimator="ekf"; the battery is the flight controller's, not here)."""
    check_cascade(cascade)
    if estimator not in ESTIMATORS:
        raise ValueError(f"unknown estimator {estimator!r}; expected one of {', '.join(ESTIMATORS)}")
    if mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; expected one of {', '.join(MODES)}")
    if not (meas_delay_s >= 0.0 and math.isfinite(meas_delay_s)):
        raise ValueError(f"meas_delay_s must be a finite number >= 0, got {meas_delay_s!r}")
    af = airframe if isinstance(airframe, Airframe) else load_airframe(airframe)
    if controller_airframe is None:
        ctl_af = af
    else:
        ctl_af = (controller_airframe if isinstance(controller_airframe, Airframe)
                  else load_airframe(controller_airframe))
    ref_fn, case_duration, case_dist = _reference(reference)
    duration_s = duration_s if duration_s is not None else (case_duration or 20.0)
    if isinstance(disturbance, disturbances.Disturbance):
        dist = disturbance
    else:
        dist = disturbances.from_name(disturbance or case_dist or "none", seed)
    literal = mode == "paper-literal"
    if gains is None:
        gains = "paper-table" if literal else ctl_af.name
    g = gains if isinstance(gains, CascadeGains) else load_preset(gains)
    if gain_scale != 1.0:
        g = CascadeGains(**{**g.__dict__, "pos_gain_scale": gain_scale})
    ratio = physics_hz / control_hz
    n_sub = int(round(ratio))
    if n_sub < 1 or abs(ratio - n_sub) > 1e-9:
        raise ValueError(f"physics rate ({physics_hz:g} Hz) must be an integer multiple of the "
                         f"control rate ({control_hz:g} Hz)")
    ctl = (LiteralCascade if literal else Cascade)(ctl_af, g, cascade, control_hz)
    plant = LiteralPlant(af, dist, physics_hz) if literal else Plant(af, dist, physics_hz, ground=ground)
    if not literal:
        plant.motors.reset(af.hover_thrust_n)   # at rest in the air: motors already at hover
    rng = random.Random(seed)
    noisy = noise_pos_m > 0.0 or noise_att_rad > 0.0
    delay_ticks = int(round(meas_delay_s * control_hz))
    delayed = deque(maxlen=delay_ticks + 1) if delay_ticks > 0 else None
    sensing = None
    if estimator == "ekf":
        if literal:
            raise ValueError("the paper-literal mode has no sensors: it flies on the truth only")
        sensing = SensingLoop(af, sensors, seed, control_hz, ekf_params)
        sensing.start(plant.snapshot())
    schedule = _failure_schedule(failures, sensing is not None, literal)

    channels = ctl.pos_channels + ctl.att_channels
    n = int(round(duration_s * control_hz))
    dt = 1.0 / control_hz
    rows = []
    append = rows.append
    status = "ok"
    with _cyclic_gc_paused():
        for k in range(n):
            t = k * dt
            if schedule is not None:
                for f in schedule.due(t):
                    if f.unit == fl.Unit.MOTOR:
                        plant.motors.working[f.instance - 1] = f.kind == fl.Kind.OK
                    else:
                        sensing.sensors.inject_failure(int(f.unit), int(f.kind), f.offset_ned_m)
            s = plant.s
            if literal:
                meas = Measurement((s[0], s[1], s[2]), (s[6], s[7], s[8]), (s[3], s[4], s[5]),
                                   (s[9], s[10], s[11]))
            else:
                meas = Measurement((s[0], s[1], s[2]), (s[3], s[4], s[5]),
                                   quat_to_euler((s[6], s[7], s[8], s[9])), (s[10], s[11], s[12]))
            true = meas
            if sensing is not None:
                meas = sensing.measure(plant.snapshot())
            elif noisy:
                gauss = rng.gauss
                meas = meas._replace(
                    pos_enu_m=tuple(v + gauss(0.0, noise_pos_m) for v in meas.pos_enu_m),
                    att_rad=tuple(v + gauss(0.0, noise_att_rad) for v in meas.att_rad))
            if delayed is not None:
                delayed.append(meas)
                meas = delayed[0]       # what the controller gets
            ref = ref_fn(t)
            if k == 0:
                ctl.reset(meas)
            cmd = ctl.update(meas, ref)
            for _ in range(n_sub):
                plant.step(cmd)
            if plant.status is not Status.OK:
                status = plant.status.value
            thrust = plant.motors.mean_n if not literal else ctl.thrust_cmd_n
            append((t, true.pos_enu_m, true.vel_enu_m_s, true.att_rad, ref.pos_enu_m, ref.yaw_rad, ctl.target_att, tuple(thrust),
                    ctl.saturated, [ch.snapshot().disturbance for ch in channels],
                    plant.last_disturbance, meas.pos_enu_m, meas.vel_enu_m_s, meas.att_rad))
            if status != "ok":
                break
            tp = true.pos_enu_m
            if (abs(tp[0] - ref.pos_enu_m[0]) > DIVERGED_ERROR_M or abs(tp[1] - ref.pos_enu_m[1]) > DIVERGED_ERROR_M
                    or abs(tp[2] - ref.pos_enu_m[2]) > DIVERGED_ERROR_M):
                status = "diverged"
                break
    meta = dict(airframe=af.name, controller=cascade, gain_scale=gain_scale, mode=mode,
                rate_hz=control_hz, physics_hz=physics_hz, duration_s=duration_s, seed=seed,
                disturbance=dist.describe(), gains=g.name, estimator=estimator,
                sensors=sensing.sensors.profile.name if sensing is not None else None,
                failures=[(e.t_s, fl.Unit(e.failure.unit).name.lower(), fl.Kind(e.failure.kind).name.lower(),
                           e.failure.instance) for e in failures],
                case=reference if isinstance(reference, str) else getattr(reference, "__name__", "custom"))
    return _trace(meta, status, rows)


def _failure_schedule(failures, on_sensors: bool, literal: bool) -> fl.Schedule | None:
    """Check a failure schedule against what this run can apply; None when it is empty."""
    if not failures:
        return None
    for e in failures:
        if not isinstance(e, fl.Scheduled):
            raise ValueError(f"failures must be quadcommon.failures.Scheduled entries, got {e!r}")
        f = e.failure
        why = fl.check(f.unit, f.kind, f.instance)
        if why:
            raise ValueError(why)
        if literal:
            raise ValueError("the paper-literal mode has no motors or sensors to fail")
        if f.unit == fl.Unit.BATTERY:
            raise ValueError("the battery is simulated by the flight controller, which the runner does not fly")
        if f.unit != fl.Unit.MOTOR and not on_sensors:
            raise ValueError(f"a {fl.Unit(f.unit).name.lower()} failure needs estimator='ekf': the truth estimator "
                             "flies on no sensors")
    return fl.Schedule(tuple(sorted(failures, key=lambda e: e.t_s)))


@contextmanager
def _cyclic_gc_paused():
    """The loop allocates a few small objects per tick and keeps them all (the trace); the cyclic
    garbage collector would rescan that growing heap again and again (about 10 % of the run) for
    cycles there are none of. Reference counting still frees everything else."""
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def _trace(meta: dict, status: str, rows: list) -> Trace:
    cols = list(zip(*rows)) if rows else [()] * 14
    arr = lambda i, w: np.array(cols[i], dtype=float).reshape(-1, w) if w > 1 else np.array(cols[i], dtype=float)
    return Trace(meta=meta, status=status, t=arr(0, 1), pos=arr(1, 3), vel=arr(2, 3), att=arr(3, 3),
                 ref_pos=arr(4, 3), ref_yaw=arr(5, 1), target_att=arr(6, 3), thrust_n=arr(7, 4),
                 saturated=np.array(cols[8], dtype=bool), z3=arr(9, 6), dist_true=arr(10, 6),
                 est_pos=arr(11, 3), est_vel=arr(12, 3), est_att=arr(13, 3))
