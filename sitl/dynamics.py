"""Rigid-body 6-DOF quadrotor model and its fixed-step RK4 integrator.

State vector `s` (13 floats, world ENU, body FLU):
    0-2   position           m
    3-5   velocity           m/s
    6-9   attitude quaternion w, x, y, z (body -> world)
    10-12 body rates         rad/s

Model (CONTROL.md, from the paper's eqs. 5, 7, 8 with the rigid-body rotation):
    m a     = R [0, 0, F] - m g e3 - Js (v - v_wind) + m d_pos
    J w_dot = tau - w x (J w) - Js_rot w + J d_att

Written in scalar arithmetic: at 1 kHz numpy's per-call overhead costs more than the maths.
"""
from __future__ import annotations

from dataclasses import dataclass

from quadcommon.airframe import Airframe

STATE_SIZE = 13


@dataclass(frozen=True)
class BodyParams:
    """Floats the derivative needs, precomputed from an Airframe."""
    g: float            # m/s^2
    drag_m: float       # Js / m, 1/s
    jx: float           # kg m^2
    jy: float
    jz: float
    inv_m: float        # 1/kg
    drag_rot: float     # N m s / rad
    # for rk4_step, which would otherwise work them out at every call
    inv_j: tuple[float, float, float] = ()   # 1 / jx, 1 / jy, 1 / jz, 1/(kg m^2)
    gyro_j: tuple[float, float, float] = ()  # jz - jy, jx - jz, jy - jx, kg m^2

    def __post_init__(self):
        object.__setattr__(self, "inv_j", (1.0 / self.jx, 1.0 / self.jy, 1.0 / self.jz))
        object.__setattr__(self, "gyro_j", (self.jz - self.jy, self.jx - self.jz, self.jy - self.jx))

    @classmethod
    def from_airframe(cls, af: Airframe) -> "BodyParams":
        jx, jy, jz = af.inertia_kg_m2
        return cls(af.gravity_m_s2, af.drag_trans_n_s_m / af.mass_kg, jx, jy, jz,
                   1.0 / af.mass_kg, af.drag_rot_n_m_s_rad)


def derivatives(s, f_n, tx, ty, tz, dist, wind, p: BodyParams):
    """ds/dt for thrust f_n (N), body torques (N m), disturbance accelerations `dist`
    (ax, ay, az world m/s^2; roll, pitch, yaw rad/s^2 body) and wind velocity (ENU m/s)."""
    vx, vy, vz = s[3], s[4], s[5]
    qw, qx, qy, qz = s[6], s[7], s[8], s[9]
    wx, wy, wz = s[10], s[11], s[12]
    a = f_n * p.inv_m
    dm = p.drag_m
    ax = a * 2.0 * (qx * qz + qw * qy) - dm * (vx - wind[0]) + dist[0]
    ay = a * 2.0 * (qy * qz - qw * qx) - dm * (vy - wind[1]) + dist[1]
    az = a * (1.0 - 2.0 * (qx * qx + qy * qy)) - p.g - dm * (vz - wind[2]) + dist[2]
    jx, jy, jz = p.jx, p.jy, p.jz
    dr = p.drag_rot
    dwx = (tx - (wy * wz * (jz - jy)) - dr * wx) / jx + dist[3]
    dwy = (ty - (wz * wx * (jx - jz)) - dr * wy) / jy + dist[4]
    dwz = (tz - (wx * wy * (jy - jx)) - dr * wz) / jz + dist[5]
    return (vx, vy, vz, ax, ay, az,
            0.5 * (-qx * wx - qy * wy - qz * wz),
            0.5 * (qw * wx + qy * wz - qz * wy),
            0.5 * (qw * wy - qx * wz + qz * wx),
            0.5 * (qw * wz + qx * wy - qy * wx),
            dwx, dwy, dwz)


def rk4_step(s, h, f_n, tx, ty, tz, dist, wind, p: BodyParams):
    """One classical RK4 step of length h (s) with inputs held; returns the new state list with
    the quaternion renormalised. The same arithmetic as four `derivatives` calls, written out:
    the stages need only velocity, attitude and rates, and this runs 1000 times per simulated
    second, where function calls cost more than the arithmetic (tests/test_dynamics.py pins it
    to `rk4_step_reference`)."""
    ai = f_n * p.inv_m
    a2 = ai * 2.0           # `ai * 2.0 * x` is evaluated as `(ai * 2.0) * x`: the same numbers
    dm = p.drag_m
    dr = p.drag_rot
    ijx, ijy, ijz = p.inv_j
    cx, cy, cz = p.gyro_j
    ex = dm * wind[0] + dist[0]
    ey = dm * wind[1] + dist[1]
    ez = dm * wind[2] + dist[2] - p.g
    dx, dy, dz = dist[3], dist[4], dist[5]
    vx0, vy0, vz0, qw0, qx0, qy0, qz0, wx0, wy0, wz0 = s[3:13]
    vx_, vy_, vz_, qw_, qx_, qy_, qz_, wx_, wy_, wz_ = vx0, vy0, vz0, qw0, qx0, qy0, qz0, wx0, wy0, wz0
    hh = 0.5 * h
    # stage 1
    k1ax = a2 * (qx_ * qz_ + qw_ * qy_) - dm * vx_ + ex
    k1ay = a2 * (qy_ * qz_ - qw_ * qx_) - dm * vy_ + ey
    k1az = ai * (1.0 - 2.0 * (qx_ * qx_ + qy_ * qy_)) - dm * vz_ + ez
    k1qw = -0.5 * (qx_ * wx_ + qy_ * wy_ + qz_ * wz_)
    k1qx = 0.5 * (qw_ * wx_ + qy_ * wz_ - qz_ * wy_)
    k1qy = 0.5 * (qw_ * wy_ - qx_ * wz_ + qz_ * wx_)
    k1qz = 0.5 * (qw_ * wz_ + qx_ * wy_ - qy_ * wx_)
    k1wx = (tx - wy_ * wz_ * cx - dr * wx_) * ijx + dx
    k1wy = (ty - wz_ * wx_ * cy - dr * wy_) * ijy + dy
    k1wz = (tz - wx_ * wy_ * cz - dr * wz_) * ijz + dz
    vx_ = vx0 + hh * k1ax; vy_ = vy0 + hh * k1ay; vz_ = vz0 + hh * k1az
    qw_ = qw0 + hh * k1qw; qx_ = qx0 + hh * k1qx; qy_ = qy0 + hh * k1qy; qz_ = qz0 + hh * k1qz
    wx_ = wx0 + hh * k1wx; wy_ = wy0 + hh * k1wy; wz_ = wz0 + hh * k1wz
    v2x, v2y, v2z = vx_, vy_, vz_
    # stage 2
    k2ax = a2 * (qx_ * qz_ + qw_ * qy_) - dm * vx_ + ex
    k2ay = a2 * (qy_ * qz_ - qw_ * qx_) - dm * vy_ + ey
    k2az = ai * (1.0 - 2.0 * (qx_ * qx_ + qy_ * qy_)) - dm * vz_ + ez
    k2qw = -0.5 * (qx_ * wx_ + qy_ * wy_ + qz_ * wz_)
    k2qx = 0.5 * (qw_ * wx_ + qy_ * wz_ - qz_ * wy_)
    k2qy = 0.5 * (qw_ * wy_ - qx_ * wz_ + qz_ * wx_)
    k2qz = 0.5 * (qw_ * wz_ + qx_ * wy_ - qy_ * wx_)
    k2wx = (tx - wy_ * wz_ * cx - dr * wx_) * ijx + dx
    k2wy = (ty - wz_ * wx_ * cy - dr * wy_) * ijy + dy
    k2wz = (tz - wx_ * wy_ * cz - dr * wz_) * ijz + dz
    vx_ = vx0 + hh * k2ax; vy_ = vy0 + hh * k2ay; vz_ = vz0 + hh * k2az
    qw_ = qw0 + hh * k2qw; qx_ = qx0 + hh * k2qx; qy_ = qy0 + hh * k2qy; qz_ = qz0 + hh * k2qz
    wx_ = wx0 + hh * k2wx; wy_ = wy0 + hh * k2wy; wz_ = wz0 + hh * k2wz
    v3x, v3y, v3z = vx_, vy_, vz_
    # stage 3
    k3ax = a2 * (qx_ * qz_ + qw_ * qy_) - dm * vx_ + ex
    k3ay = a2 * (qy_ * qz_ - qw_ * qx_) - dm * vy_ + ey
    k3az = ai * (1.0 - 2.0 * (qx_ * qx_ + qy_ * qy_)) - dm * vz_ + ez
    k3qw = -0.5 * (qx_ * wx_ + qy_ * wy_ + qz_ * wz_)
    k3qx = 0.5 * (qw_ * wx_ + qy_ * wz_ - qz_ * wy_)
    k3qy = 0.5 * (qw_ * wy_ - qx_ * wz_ + qz_ * wx_)
    k3qz = 0.5 * (qw_ * wz_ + qx_ * wy_ - qy_ * wx_)
    k3wx = (tx - wy_ * wz_ * cx - dr * wx_) * ijx + dx
    k3wy = (ty - wz_ * wx_ * cy - dr * wy_) * ijy + dy
    k3wz = (tz - wx_ * wy_ * cz - dr * wz_) * ijz + dz
    vx_ = vx0 + h * k3ax; vy_ = vy0 + h * k3ay; vz_ = vz0 + h * k3az
    qw_ = qw0 + h * k3qw; qx_ = qx0 + h * k3qx; qy_ = qy0 + h * k3qy; qz_ = qz0 + h * k3qz
    wx_ = wx0 + h * k3wx; wy_ = wy0 + h * k3wy; wz_ = wz0 + h * k3wz
    v4x, v4y, v4z = vx_, vy_, vz_
    # stage 4
    k4ax = a2 * (qx_ * qz_ + qw_ * qy_) - dm * vx_ + ex
    k4ay = a2 * (qy_ * qz_ - qw_ * qx_) - dm * vy_ + ey
    k4az = ai * (1.0 - 2.0 * (qx_ * qx_ + qy_ * qy_)) - dm * vz_ + ez
    k4qw = -0.5 * (qx_ * wx_ + qy_ * wy_ + qz_ * wz_)
    k4qx = 0.5 * (qw_ * wx_ + qy_ * wz_ - qz_ * wy_)
    k4qy = 0.5 * (qw_ * wy_ - qx_ * wz_ + qz_ * wx_)
    k4qz = 0.5 * (qw_ * wz_ + qx_ * wy_ - qy_ * wx_)
    k4wx = (tx - wy_ * wz_ * cx - dr * wx_) * ijx + dx
    k4wy = (ty - wz_ * wx_ * cy - dr * wy_) * ijy + dy
    k4wz = (tz - wx_ * wy_ * cz - dr * wz_) * ijz + dz
    h6 = h / 6.0
    qw = qw0 + h6 * (k1qw + 2.0 * (k2qw + k3qw) + k4qw)
    qx = qx0 + h6 * (k1qx + 2.0 * (k2qx + k3qx) + k4qx)
    qy = qy0 + h6 * (k1qy + 2.0 * (k2qy + k3qy) + k4qy)
    qz = qz0 + h6 * (k1qz + 2.0 * (k2qz + k3qz) + k4qz)
    n = (qw * qw + qx * qx + qy * qy + qz * qz) ** -0.5
    return [s[0] + h6 * (vx0 + 2.0 * (v2x + v3x) + v4x),
            s[1] + h6 * (vy0 + 2.0 * (v2y + v3y) + v4y),
            s[2] + h6 * (vz0 + 2.0 * (v2z + v3z) + v4z),
            vx0 + h6 * (k1ax + 2.0 * (k2ax + k3ax) + k4ax),
            vy0 + h6 * (k1ay + 2.0 * (k2ay + k3ay) + k4ay),
            vz0 + h6 * (k1az + 2.0 * (k2az + k3az) + k4az),
            qw * n, qx * n, qy * n, qz * n,
            wx0 + h6 * (k1wx + 2.0 * (k2wx + k3wx) + k4wx),
            wy0 + h6 * (k1wy + 2.0 * (k2wy + k3wy) + k4wy),
            wz0 + h6 * (k1wz + 2.0 * (k2wz + k3wz) + k4wz)]


def rk4_step_reference(s, h, f_n, tx, ty, tz, dist, wind, p: BodyParams):
    """The plain RK4 over `derivatives`, kept as the oracle for the unrolled `rk4_step`."""
    k1 = derivatives(s, f_n, tx, ty, tz, dist, wind, p)
    hh = 0.5 * h
    k2 = derivatives([a + hh * b for a, b in zip(s, k1)], f_n, tx, ty, tz, dist, wind, p)
    k3 = derivatives([a + hh * b for a, b in zip(s, k2)], f_n, tx, ty, tz, dist, wind, p)
    k4 = derivatives([a + h * b for a, b in zip(s, k3)], f_n, tx, ty, tz, dist, wind, p)
    h6 = h / 6.0
    out = [a + h6 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
    n = sum(v * v for v in out[6:10]) ** -0.5
    out[6:10] = [v * n for v in out[6:10]]
    return out
