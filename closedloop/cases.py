"""The paper's reference trajectories and disturbance cases (section 4), as functions of time.

Every reference returns `Reference` in world ENU (z up), the frame of the paper's figures.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

from flightstack.control.cascade import Reference

YAW_60 = math.radians(60.0)


def spiral(t: float) -> Reference:
    """Eq. 37: x = 0.8 cos(0.6t), y = 0.5 sin(0.3t), z = 1.8 + 0.8t, psi = 60 deg."""
    c6, s6 = math.cos(0.6 * t), math.sin(0.6 * t)
    c3, s3 = math.cos(0.3 * t), math.sin(0.3 * t)
    return Reference((0.8 * c6, 0.5 * s3, 1.8 + 0.8 * t),
                     (-0.48 * s6, 0.15 * c3, 0.8),
                     (-0.288 * c6, -0.045 * s3, 0.0),
                     YAW_60, 0.0)


def step_level(t: float) -> float:
    """Eq. 39: 1.2 for t < 5, 0.2 for t < 10, 3.7 after."""
    return 1.2 if t < 5.0 else (0.2 if t < 10.0 else 3.7)


def step(t: float) -> Reference:
    """The step reference on all three position axes; yaw held at 0."""
    v = step_level(t)
    return Reference((v, v, v))


def hover(t: float) -> Reference:
    return Reference((0.0, 0.0, 1.5))


STEP_TIMES_S = (0.0, 5.0, 10.0)
DISTURBANCE_T_S = 12.0


@dataclass(frozen=True)
class Case:
    name: str
    reference: Callable[[float], Reference]
    duration_s: float
    disturbance: str          # a sitl.disturbances name
    steps: tuple[float, ...] = ()
    disturbance_t_s: float | None = None


CASES = {
    "spiral": Case("spiral", spiral, 20.0, "none"),
    "spiral-wind": Case("spiral-wind", spiral, 20.0, "eq38"),
    "spiral-wind-noyaw": Case("spiral-wind-noyaw", spiral, 20.0, "eq38-noyaw"),
    "step": Case("step", step, 15.0, "step", STEP_TIMES_S, DISTURBANCE_T_S),
    "hover": Case("hover", hover, 10.0, "none"),
}


# The controllers every comparison flies: (cascade, position-gain scale). LADRC x1.3 is the
# baseline that shows how much of SMC&A-LADRC's advantage is gain rather than structure.
CONTROLLERS = (("smc-aladrc", 1.0), ("ladrc", 1.0), ("ladrc", 1.3), ("pid", 1.0))
_NAMES = {"smc-aladrc": "SMC&A-LADRC", "ladrc": "LADRC", "pid": "PID"}


def label(controller: str, gain_scale: float) -> str:
    return _NAMES[controller] + ("" if gain_scale == 1.0 else f" x{gain_scale:g}")
