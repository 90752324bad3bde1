"""Airframe data: the physical description both the plant and the flight controller use.

The plant simulates it; the flight controller's mixer and feed-forward assume it. Files are YAML
with the unit in every key name (see `airframes/iris.yaml`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from quadcommon.config import Section, find_named, load_file

AIRFRAME_DIR = Path(__file__).parent / "airframes"


@dataclass(frozen=True)
class Rotor:
    name: str
    x_m: float       # body FLU position
    y_m: float
    yaw_sign: float  # +1: thrust makes a positive (counter-clockwise seen from above) reaction torque


@dataclass(frozen=True)
class Airframe:
    name: str
    mass_kg: float
    gravity_m_s2: float
    inertia_kg_m2: tuple[float, float, float]
    drag_trans_n_s_m: float
    drag_rot_n_m_s_rad: float
    yaw_moment_m: float
    thrust_max_n: float
    motor_tau_up_s: float
    motor_tau_down_s: float
    rotors: tuple[Rotor, Rotor, Rotor, Rotor]

    @property
    def hover_thrust_n(self) -> float:
        """Per-motor thrust at hover."""
        return self.mass_kg * self.gravity_m_s2 / len(self.rotors)

    @property
    def radius_m(self) -> float:
        """The vehicle's size as a sphere about its centre of mass (for collisions between
        vehicles): the longest rotor arm plus a propeller's radius, taken as half the distance
        between the two nearest rotors, the largest propellers that do not overlap (iris:
        0.256 m + 0.130 m; its real 10-inch propellers have 0.127 m)."""
        arm = max(math.hypot(r.x_m, r.y_m) for r in self.rotors)
        gap = min(math.hypot(a.x_m - b.x_m, a.y_m - b.y_m)
                  for k, a in enumerate(self.rotors) for b in self.rotors[k + 1:])
        return arm + 0.5 * gap

    def allocation(self) -> tuple[tuple[float, float, float, float], ...]:
        """Rows map motor thrusts (N) to [F (N), tau_x, tau_y, tau_z (N*m)] in body FLU."""
        r = self.rotors
        return (tuple(1.0 for _ in r),
                tuple(m.y_m for m in r),
                tuple(-m.x_m for m in r),
                tuple(self.yaw_moment_m * m.yaw_sign for m in r))


def lag_factors(tau_s: float, h_s: float) -> tuple[float, float]:
    """First-order motor lag dT/dt = (T_cmd - T)/tau solved exactly over an interval h_s with T_cmd
    held: returns (end, mean), the fractions of the way from T0 to T_cmd covered at the end of the
    interval and on average over it. tau_s = 0 means no lag. The plant (at its physics step) and
    the flight controller's actuator model (at its control step) both use this."""
    if tau_s <= 0.0:
        return 1.0, 1.0
    e = math.exp(-h_s / tau_s)
    return 1.0 - e, 1.0 - tau_s / h_s * (1.0 - e)


def load_airframe(name_or_path: str) -> Airframe:
    """Load a built-in airframe by name (`iris`, `paper`) or any airframe file by path."""
    return parse_airframe(load_file(find_named(name_or_path, AIRFRAME_DIR, "airframe")))


AIRFRAME_KEYS = ("name", "mass_kg", "gravity_m_s2", "inertia_kg_m2", "drag_trans_n_s_m",
                 "drag_rot_n_m_s_rad", "yaw_moment_m", "thrust_max_n", "motor_tau_up_s",
                 "motor_tau_down_s", "rotors")


def parse_airframe(s: Section) -> Airframe:
    s.allow_only(*AIRFRAME_KEYS)
    rotors = []
    sections = s.sections("rotors")
    if len(sections) != 4:
        raise s.error("rotors", f"must list exactly 4 rotors, got {len(sections)}")
    for r in sections:
        r.allow_only("name", "x_m", "y_m", "yaw_sign")
        sign = r.number("yaw_sign")
        if sign not in (-1.0, 1.0):
            raise r.error("yaw_sign", f"must be 1 or -1, got {sign:g}")
        rotors.append(Rotor(r.string("name"), r.number("x_m", lo=-10, hi=10),
                            r.number("y_m", lo=-10, hi=10), sign))
        r.reject_unknown()
    af = Airframe(
        name=s.string("name"),
        mass_kg=s.number("mass_kg", lo=0.0, lo_open=True, hi=1000.0),
        gravity_m_s2=s.number("gravity_m_s2", lo=0.0, lo_open=True, hi=100.0),
        inertia_kg_m2=s.vector("inertia_kg_m2", 3, lo=0.0, lo_open=True, hi=1000.0),
        drag_trans_n_s_m=s.number("drag_trans_n_s_m", lo=0.0),
        drag_rot_n_m_s_rad=s.number("drag_rot_n_m_s_rad", lo=0.0),
        yaw_moment_m=s.number("yaw_moment_m", lo=0.0, lo_open=True),
        thrust_max_n=s.number("thrust_max_n", lo=0.0, lo_open=True),
        motor_tau_up_s=s.number("motor_tau_up_s", lo=0.0, hi=1.0),
        motor_tau_down_s=s.number("motor_tau_down_s", lo=0.0, hi=1.0),
        rotors=tuple(rotors),
    )
    s.reject_unknown()
    if 4 * af.thrust_max_n <= af.mass_kg * af.gravity_m_s2:
        raise s.error("thrust_max_n", f"{af.thrust_max_n:g} N per motor cannot lift "
                      f"{af.mass_kg:g} kg (needs > {af.hover_thrust_n:g} N)")
    if abs(_det4(af.allocation())) < 1e-9:
        raise s.error("rotors", "rotor layout cannot produce independent roll, pitch and yaw torques")
    return af


def _det4(m) -> float:
    """Determinant by cofactor expansion (4x4, called once per load)."""
    def det3(a):
        return (a[0][0] * (a[1][1] * a[2][2] - a[1][2] * a[2][1])
                - a[0][1] * (a[1][0] * a[2][2] - a[1][2] * a[2][0])
                + a[0][2] * (a[1][0] * a[2][1] - a[1][1] * a[2][0]))
    total = 0.0
    for j in range(4):
        minor = [[m[i][k] for k in range(4) if k != j] for i in range(1, 4)]
        total += (-1) ** j * m[0][j] * det3(minor)
    return total
