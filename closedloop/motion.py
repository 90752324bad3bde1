"""Reference motions for estimator tests and benchmarks: the plant snapshots (sitl.plant.PlantState)
of a vehicle that moves along a given path, without any controller.

A motion is a function of time giving position, velocity and acceleration (ENU); the attitude is
a quadrotor's: body z along the specific force a + g (the thrust), the yaw as given, and the body
rates are the attitude's derivative (central difference of the quaternion, error O(h^2)). So the
IMU, GPS and barometer models see a physically consistent flight. Pure: no I/O.
"""
from __future__ import annotations

import math
from typing import Callable

from quadcommon.frames import euler_to_quat, quat_mul
from sitl.plant import PlantState

Vec3 = tuple[float, float, float]
Path = Callable[[float], tuple[Vec3, Vec3, Vec3]]     # t -> (pos, vel, acc), ENU

_H = 1e-4                                            # s, for the body rates


def _quat_from_thrust(f: Vec3, yaw: float):
    """Attitude (FLU -> ENU) whose body z is along f and whose heading is yaw."""
    n = math.sqrt(f[0] ** 2 + f[1] ** 2 + f[2] ** 2)
    b3 = (f[0] / n, f[1] / n, f[2] / n)
    xc = (math.cos(yaw), math.sin(yaw), 0.0)
    b2 = (b3[1] * xc[2] - b3[2] * xc[1], b3[2] * xc[0] - b3[0] * xc[2], b3[0] * xc[1] - b3[1] * xc[0])
    m = math.sqrt(b2[0] ** 2 + b2[1] ** 2 + b2[2] ** 2)
    b2 = (b2[0] / m, b2[1] / m, b2[2] / m)
    b1 = (b2[1] * b3[2] - b2[2] * b3[1], b2[2] * b3[0] - b2[0] * b3[2], b2[0] * b3[1] - b2[1] * b3[0])
    r = ((b1[0], b2[0], b3[0]), (b1[1], b2[1], b3[1]), (b1[2], b2[2], b3[2]))
    tr = r[0][0] + r[1][1] + r[2][2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (0.25 * s, (r[2][1] - r[1][2]) / s, (r[0][2] - r[2][0]) / s, (r[1][0] - r[0][1]) / s)
    else:                                            # not reached by the gentle paths used here
        i = max(range(3), key=lambda k: r[k][k])
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * math.sqrt(1.0 + r[i][i] - r[j][j] - r[k][k])
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (r[j][i] + r[i][j]) / s
        v[k] = (r[k][i] + r[i][k]) / s
        q = ((r[k][j] - r[j][k]) / s, v[0], v[1], v[2])
    return q if q[0] >= 0.0 else (-q[0], -q[1], -q[2], -q[3])


class Motion:
    """Snapshots along `path` with heading `yaw_rad(t)`; gravity g; on_ground marks a resting
    vehicle (the path must then be still)."""

    def __init__(self, path: Path, yaw_rad: Callable[[float], float], g: float = 9.81,
                 on_ground: bool = False, thrust_n: tuple[float, float, float, float] = (0.0,) * 4):
        self.path = path
        self.yaw_rad = yaw_rad
        self.g = g
        self.on_ground = on_ground
        self.thrust_n = thrust_n

    def _quat(self, t: float):
        _, _, a = self.path(t)
        return _quat_from_thrust((a[0], a[1], a[2] + self.g), self.yaw_rad(t))

    def at(self, t: float) -> PlantState:
        pos, vel, acc = self.path(t)
        q = self._quat(t)
        q0, q1 = self._quat(t - _H), self._quat(t + _H)
        # body rates: 2 vec(q0^-1 q1) / (2 h)
        d = quat_mul((q0[0], -q0[1], -q0[2], -q0[3]), q1)
        sgn = 1.0 if d[0] >= 0.0 else -1.0
        rates = (sgn * d[1] / _H, sgn * d[2] / _H, sgn * d[3] / _H)
        return PlantState(t, pos, vel, q, rates, acc, self.thrust_n, (0.0,) * 6, self.on_ground)

    def states(self, duration_s: float, dt_s: float) -> list[PlantState]:
        return [self.at(k * dt_s) for k in range(int(round(duration_s / dt_s)) + 1)]


def static(pos_enu: Vec3 = (0.0, 0.0, 0.0), roll: float = 0.0, pitch: float = 0.0, yaw: float = 0.0,
           g: float = 9.81, on_ground: bool = True) -> "StaticMotion":
    """A vehicle at rest (on the ground by default) with the given ENU/FLU attitude."""
    return StaticMotion(pos_enu, euler_to_quat(roll, pitch, yaw), on_ground)


class StaticMotion:
    def __init__(self, pos_enu: Vec3, q, on_ground: bool):
        self.pos, self.q, self.on_ground = pos_enu, q, on_ground

    def at(self, t: float) -> PlantState:
        return PlantState(t, self.pos, (0.0, 0.0, 0.0), self.q, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                          (0.0,) * 4, (0.0,) * 6, self.on_ground)

    def states(self, duration_s: float, dt_s: float) -> list[PlantState]:
        return [self.at(k * dt_s) for k in range(int(round(duration_s / dt_s)) + 1)]


def spiral_eq37(t: float):
    """CONTROL.md's eq. 37 spiral (the paper's case 1), moving from t = 0."""
    c6, s6, c3, s3 = math.cos(0.6 * t), math.sin(0.6 * t), math.cos(0.3 * t), math.sin(0.3 * t)
    return ((0.8 * c6, 0.5 * s3, 1.8 + 0.8 * t), (-0.48 * s6, 0.15 * c3, 0.8), (-0.288 * c6, -0.045 * s3, 0.0))


def spiral() -> Motion:
    return Motion(spiral_eq37, lambda t: math.radians(60.0))


def weave(z0: float = 10.0, t0: float = 2.0) -> Motion:
    """At rest in the air until t0, then a smooth 3-D weave (sin^3 profiles: zero velocity and
    acceleration at the start) with a slowly turning heading: every state is excited, so every
    error state is observable (the consistency test's motion)."""
    def axis(tau, amp, w):
        if tau <= 0.0:
            return 0.0, 0.0, 0.0
        s, c = math.sin(w * tau), math.cos(w * tau)
        return amp * s ** 3, 3.0 * amp * w * s * s * c, 3.0 * amp * w * w * (2.0 * s * c * c - s ** 3)

    def path(t):
        x, y, z = axis(t - t0, 3.0, 0.5), axis(t - t0, 2.0, 0.35), axis(t - t0, 1.0, 0.6)
        return ((x[0], y[0], z0 + z[0]), (x[1], y[1], z[1]), (x[2], y[2], z[2]))

    return Motion(path, lambda t: 0.3 + (0.0 if t < t0 else 0.6 * math.sin(0.2 * (t - t0)) ** 3))
