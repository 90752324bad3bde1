"""Disturbances: a property of the simulated world, separate from the rigid body.

Each disturbance gives, at simulated time t (s):
  accel(t) -> (ax, ay, az, roll, pitch, yaw): accelerations added to each channel,
              world ENU m/s^2 for translation and body rad/s^2 for rotation;
  wind(t)  -> (wx, wy, wz): air velocity, world ENU m/s, which the drag term acts against.
They are pure functions of time (the gust model is seeded), so a flight is the same every run.
"""
from __future__ import annotations

import math
import random
from dataclasses import dataclass, field
from pathlib import Path

from quadcommon.config import ConfigError, Section, load_file, load_text

ZERO6 = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
ZERO3 = (0.0, 0.0, 0.0)


class Disturbance:
    name = "none"

    def accel(self, t: float) -> tuple[float, ...]:
        return ZERO6

    def wind(self, t: float) -> tuple[float, float, float]:
        return ZERO3

    def describe(self) -> str:
        return self.name


class Calm(Disturbance):
    name = "none"


@dataclass
class Eq38Wind(Disturbance):
    """The paper's eq. 38 gusts on all six channels, times `scale`.

    Text extraction dropped the minus signs and parentheses of eq. 38. We read every dropped
    operator as part of the sine's argument (a phase), which keeps each channel zero-mean:
      x = 10 cos(0.5t - 3.0403) + 7 sin(0.7t + pi/3)     y = 6 sin(0.5t - 1) + 6 cos(0.8t)
      z = 5 sin(0.6t + 3.08)                              pitch = 13 cos(0.6t - 0.4)
      roll = 4 sin(0.5t - 0.1) + cos(0.1t - 0.65)         yaw = 2 sin(0.3t + 1)
    At scale 1 the x term alone (17 m/s^2) exceeds what any airframe here can produce, so the
    evaluation uses scale 0.1. `yaw=False` drops the yaw term (the paper airframe's yaw authority
    is only 0.196 rad/s^2).
    """
    scale: float = 0.1
    yaw: bool = True
    name: str = "eq38"

    def accel(self, t: float) -> tuple[float, ...]:
        k = self.scale
        return (k * (10.0 * math.cos(0.5 * t - 3.0403) + 7.0 * math.sin(0.7 * t + math.pi / 3.0)),
                k * (6.0 * math.sin(0.5 * t - 1.0) + 6.0 * math.cos(0.8 * t)),
                k * (5.0 * math.sin(0.6 * t + 3.08)),
                k * (4.0 * math.sin(0.5 * t - 0.1) + math.cos(0.1 * t - 0.65)),
                k * (13.0 * math.cos(0.6 * t - 0.4)),
                k * (2.0 * math.sin(0.3 * t + 1.0)) if self.yaw else 0.0)

    def describe(self) -> str:
        return f"{self.name} x{self.scale:g}" + ("" if self.yaw else " (no yaw term)")


@dataclass
class StepDisturbance(Disturbance):
    """Constant accelerations switched on at t0_s. The paper's case 3 uses a 2 m/s^2 step at
    12 s without naming its channel; by default it acts on x, the axis its error is reported on."""
    t0_s: float = 12.0
    values: tuple[float, ...] = (2.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    name: str = "step"

    def accel(self, t: float) -> tuple[float, ...]:
        return self.values if t >= self.t0_s else ZERO6

    def describe(self) -> str:
        return f"step {self.values[:3]} m/s^2 at {self.t0_s:g} s"


@dataclass
class ConstantWind(Disturbance):
    """Steady wind (ENU m/s); it pushes the vehicle through the drag term."""
    velocity: tuple[float, float, float] = (3.0, 0.0, 0.0)
    name: str = "wind"

    def wind(self, t: float) -> tuple[float, float, float]:
        return self.velocity

    def describe(self) -> str:
        return f"wind {self.velocity} m/s"


@dataclass
class Gusts(Disturbance):
    """Seeded random gusts: a first-order Gauss-Markov (Ornstein-Uhlenbeck) process per axis on
    the wind velocity, sampled on a fixed 10 ms grid and interpolated, plus a mean wind."""
    sigma_m_s: float = 1.5
    tau_s: float = 2.0
    mean: tuple[float, float, float] = (0.0, 0.0, 0.0)
    seed: int = 0
    name: str = "gusts"
    dt_s: float = 0.01
    _samples: list = field(default_factory=list, repr=False)

    def __post_init__(self):
        self._rng = random.Random(self.seed)
        self._a = math.exp(-self.dt_s / self.tau_s)
        self._b = self.sigma_m_s * math.sqrt(1.0 - self._a * self._a)
        self._samples = [tuple(self.sigma_m_s * self._rng.gauss(0.0, 1.0) for _ in range(3))]

    def _extend(self, n: int) -> None:
        a, b, rng, samples = self._a, self._b, self._rng, self._samples
        while len(samples) <= n:
            w = samples[-1]
            samples.append((a * w[0] + b * rng.gauss(0.0, 1.0),
                            a * w[1] + b * rng.gauss(0.0, 1.0),
                            a * w[2] + b * rng.gauss(0.0, 1.0)))

    def wind(self, t: float) -> tuple[float, float, float]:
        if t <= 0.0:
            g = self._samples[0]
            return (self.mean[0] + g[0], self.mean[1] + g[1], self.mean[2] + g[2])
        x = t / self.dt_s
        i = int(x)
        f = x - i
        if i + 1 >= len(self._samples):
            self._extend(i + 1)
        g0, g1 = self._samples[i], self._samples[i + 1]
        m = self.mean
        return (m[0] + g0[0] + f * (g1[0] - g0[0]),
                m[1] + g0[1] + f * (g1[1] - g0[1]),
                m[2] + g0[2] + f * (g1[2] - g0[2]))

    def describe(self) -> str:
        return f"gusts sigma {self.sigma_m_s:g} m/s, tau {self.tau_s:g} s, seed {self.seed}"


class Combined(Disturbance):
    """Several disturbances at once: accelerations and winds add."""

    def __init__(self, parts: list[Disturbance]):
        self.parts = parts
        self.name = "+".join(p.name for p in parts)

    def accel(self, t: float) -> tuple[float, ...]:
        out = [0.0] * 6
        for p in self.parts:
            for i, v in enumerate(p.accel(t)):
                out[i] += v
        return tuple(out)

    def wind(self, t: float) -> tuple[float, float, float]:
        out = [0.0, 0.0, 0.0]
        for p in self.parts:
            for i, v in enumerate(p.wind(t)):
                out[i] += v
        return tuple(out)

    def describe(self) -> str:
        return " + ".join(p.describe() for p in self.parts)


NAMES = ("none", "eq38", "eq38-noyaw", "step", "wind", "gusts")


def from_section(s: Section, seed: int = 0) -> Disturbance:
    """Build one disturbance from a mapping such as `{type: eq38, scale: 0.1}`."""
    kind = s.string("type", choices=NAMES)
    if kind == "none":
        d: Disturbance = Calm()
    elif kind in ("eq38", "eq38-noyaw"):
        d = Eq38Wind(scale=s.number("scale", 0.1, lo=0.0, hi=10.0),
                     yaw=s.boolean("yaw", kind == "eq38"), name=kind)
    elif kind == "step":
        raw = s.raw("accel", [2.0, 0.0, 0.0])
        n = 6 if isinstance(raw, list) and len(raw) == 6 else 3
        vals = s.vector("accel", n, (2.0, 0.0, 0.0), lo=-50.0, hi=50.0) + (0.0,) * (6 - n)
        d = StepDisturbance(t0_s=s.number("t_s", 12.0, lo=0.0), values=vals)
    elif kind == "wind":
        d = ConstantWind(velocity=s.vector("velocity_m_s", 3, (3.0, 0.0, 0.0), lo=-50.0, hi=50.0))
    else:
        d = Gusts(sigma_m_s=s.number("sigma_m_s", 1.5, lo=0.0, hi=30.0),
                  tau_s=s.number("tau_s", 2.0, lo=0.01, hi=1000.0),
                  mean=s.vector("mean_m_s", 3, (0.0, 0.0, 0.0), lo=-50.0, hi=50.0),
                  seed=s.integer("seed", seed))
    s.reject_unknown()
    return d


def from_sections(sections: list[Section], seed: int = 0) -> Disturbance:
    parts = [from_section(s, seed) for s in sections]
    if not parts:
        return Calm()
    return parts[0] if len(parts) == 1 else Combined(parts)


def from_name(name: str, seed: int = 0) -> Disturbance:
    """A named disturbance with its default settings (see NAMES)."""
    if name not in NAMES:
        raise ConfigError(f"unknown disturbance {name!r}; expected one of "
                          f"{', '.join(NAMES)} or a .yaml file")
    return from_section(load_text(f"type: {name}\n", name), seed)


def in_file(root: Section, seed: int = 0) -> Disturbance:
    """The `disturbance:` entry of a loaded file: a name, a mapping, or a list of mappings."""
    raw = root.raw("disturbance")
    if isinstance(raw, str):
        try:
            return from_name(raw, seed)
        except ConfigError as exc:
            raise root.error("disturbance", str(exc)) from None
    if isinstance(raw, list):
        return from_sections(root.sections("disturbance"), seed)
    return from_section(root.section("disturbance"), seed)


def load(name_or_file: str, seed: int = 0) -> Disturbance:
    """A disturbance by name, or from a YAML file that holds a `disturbance:` entry."""
    path = Path(name_or_file)
    if path.suffix in (".yaml", ".yml") or path.exists():
        return in_file(load_file(path), seed)
    return from_name(name_or_file, seed)
