"""Every frame conversion of the project lives here.

Inside both processes the convention is CONTROL.md's: world ENU (x east, y north, z up), body FLU
(x forward, y left, z up), ZYX Euler angles with R = Rz(psi) Ry(theta) Rx(phi), quaternions
w-x-y-z rotating body vectors into the world. MAVLink messages use world NED and body FRD; the
link modules convert with these functions and nothing else. Plain floats and tuples: these run
on the per-tick path, where numpy's per-call overhead costs more than the arithmetic.
"""
from __future__ import annotations

import math

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

_TWO_PI = 2.0 * math.pi
_S = math.sqrt(0.5)


def wrap_pi(a: float) -> float:
    """Wrap an angle in rad to [-pi, pi)."""
    return (a + math.pi) % _TWO_PI - math.pi


# -- vectors -------------------------------------------------------------------------------
def enu_to_ned(v: Vec3) -> Vec3:
    return (v[1], v[0], -v[2])


def ned_to_enu(v: Vec3) -> Vec3:
    return (v[1], v[0], -v[2])


def flu_to_frd(v: Vec3) -> Vec3:
    return (v[0], -v[1], -v[2])


def frd_to_flu(v: Vec3) -> Vec3:
    return (v[0], -v[1], -v[2])


# -- quaternions ---------------------------------------------------------------------------
def quat_mul(a: Quat, b: Quat) -> Quat:
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw)


# v_ned = M v_enu with M a rotation by pi about (1, 1, 0)/sqrt(2); v_flu = P v_frd with P a
# rotation by pi about x. Hence q_ned_frd = q_M * q_enu_flu * q_P (P is its own inverse).
_Q_M: Quat = (0.0, _S, _S, 0.0)
_Q_P: Quat = (0.0, 1.0, 0.0, 0.0)


def quat_enu_flu_to_ned_frd(q: Quat) -> Quat:
    return _canonical(quat_mul(quat_mul(_Q_M, q), _Q_P))


def quat_ned_frd_to_enu_flu(q: Quat) -> Quat:
    # M and P are both their own inverses (rotations by pi).
    return _canonical(quat_mul(quat_mul(_Q_M, q), _Q_P))


def _canonical(q: Quat) -> Quat:
    """Same rotation with w >= 0, so that conversions give one answer."""
    if q[0] < 0.0:
        return (-q[0], -q[1], -q[2], -q[3])
    return q


def quat_to_euler(q: Quat) -> Vec3:
    """ZYX Euler angles (roll, pitch, yaw) in rad of a unit quaternion, in its own frames."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return (roll, pitch, yaw)


def euler_to_quat(roll: float, pitch: float, yaw: float) -> Quat:
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy)


def quat_rotate(q: Quat, v: Vec3) -> Vec3:
    """Rotate body vector v into the world by unit quaternion q."""
    w, x, y, z = q
    vx, vy, vz = v
    # t = 2 q_vec x v ; v' = v + w t + q_vec x t
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return (vx + w * tx + y * tz - z * ty,
            vy + w * ty + z * tx - x * tz,
            vz + w * tz + x * ty - y * tx)


def quat_rotate_inverse(q: Quat, v: Vec3) -> Vec3:
    """Rotate world vector v into the body by unit quaternion q."""
    return quat_rotate((q[0], -q[1], -q[2], -q[3]), v)


# -- Euler angles and headings -------------------------------------------------------------
def euler_enu_flu_to_ned_frd(roll: float, pitch: float, yaw: float) -> Vec3:
    """ZYX angles of the same attitude expressed NED/FRD: roll kept, pitch negated, yaw from north."""
    return (roll, -pitch, wrap_pi(0.5 * math.pi - yaw))


def euler_ned_frd_to_enu_flu(roll: float, pitch: float, yaw: float) -> Vec3:
    return (roll, -pitch, wrap_pi(0.5 * math.pi - yaw))


def yaw_enu_to_ned(yaw: float) -> float:
    """ENU yaw (from east, counter-clockwise) to NED heading (from north, clockwise), rad."""
    return wrap_pi(0.5 * math.pi - yaw)


def yaw_ned_to_enu(yaw: float) -> float:
    return wrap_pi(0.5 * math.pi - yaw)


def euler_rates(att: Vec3, rates_body: Vec3) -> Vec3:
    """ZYX Euler-angle rates (roll', pitch', yaw') of body angular rates at attitude
    att = (roll, pitch, yaw), rad and rad/s, in one frame pair (ENU/FLU or NED/FRD). Singular
    at pitch = +-90 deg (the cosine is kept away from zero)."""
    sr, cr = math.sin(att[0]), math.cos(att[0])
    cp = math.cos(att[1])
    cp = cp if abs(cp) > 1e-6 else math.copysign(1e-6, cp)
    tp = math.sin(att[1]) / cp
    p, q, r = rates_body
    return (p + (q * sr + r * cr) * tp, q * cr - r * sr, (q * sr + r * cr) / cp)


def rates_flu_to_frd(v: Vec3) -> Vec3:
    return flu_to_frd(v)


def rates_frd_to_flu(v: Vec3) -> Vec3:
    return frd_to_flu(v)


# -- heading-aligned body frames (offboard setpoints in MAV_FRAME_BODY_*) ------------------
def frd_level_to_ned(v: Vec3, heading_ned: float) -> Vec3:
    """A vector in the level frame that turns with the vehicle's heading (forward, right,
    down; MAVLink's BODY_NED and BODY_OFFSET_NED) to local NED; heading in rad from north."""
    c, s = math.cos(heading_ned), math.sin(heading_ned)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])


def ned_to_frd_level(v: Vec3, heading_ned: float) -> Vec3:
    c, s = math.cos(heading_ned), math.sin(heading_ned)
    return (c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2])
