"""The simulated vehicle: motors -> forces -> RK4 integration -> ground contact, per physics step.

`Plant` is the physical model every flight uses. `LiteralPlant` is the paper's eq. 8 taken
literally: six decoupled channels driven directly by virtual accelerations, with nothing
saturating; it exists only for the reproduction mode (CONTROL.md, finding 2).
"""
from __future__ import annotations

import math
from enum import Enum
from typing import NamedTuple

from quadcommon.airframe import Airframe
from quadcommon.frames import euler_to_quat, quat_to_euler
from sitl.disturbances import Calm, Disturbance
from sitl.dynamics import STATE_SIZE, BodyParams, rk4_step
from sitl.motors import MotorBank

POSITION_LIMIT_M = 1.0e4
RATE_LIMIT_RAD_S = 200.0
GEAR_DECEL_M_S2 = 100.0        # the landing gear and the ground stop the vehicle at most this hard
LEVEL_TAU_S = 0.05             # a vehicle at rest but tilted rocks level on its gear in about this
LEVEL_RAD = 1e-4               # ... until this close to level


class Status(str, Enum):
    OK = "ok"
    NAN_VALUE = "nan_value"    # a state became non-finite
    DIVERGED = "diverged"      # left the +-10 km box
    OVER_SPIN = "over_spin"    # body rate above 200 rad/s


class PlantState(NamedTuple):
    """A snapshot for sensors, links and logs. World ENU, body FLU, SI units. A named tuple,
    not a frozen dataclass: one is made every control step, and a frozen dataclass's __init__
    (one object.__setattr__ per field) took 1.1 us of it against 0.3 us."""
    t_s: float
    pos_enu_m: tuple[float, float, float]
    vel_enu_m_s: tuple[float, float, float]
    quat_enu_flu: tuple[float, float, float, float]
    rates_flu_rad_s: tuple[float, float, float]
    accel_enu_m_s2: tuple[float, float, float]   # mean kinematic acceleration since the last snapshot
    thrust_n: tuple[float, float, float, float]
    disturbance: tuple[float, ...]              # accelerations applied over the last step
    on_ground: bool


def initial_state(pos_enu_m=(0.0, 0.0, 0.0), yaw_rad: float = 0.0) -> list[float]:
    s = [0.0] * STATE_SIZE
    s[0], s[1], s[2] = pos_enu_m
    s[6:10] = euler_to_quat(0.0, 0.0, yaw_rad)
    return s


class Plant:
    """Rigid-body quadrotor of an airframe, integrated with RK4 at `physics_hz`."""

    def __init__(self, airframe: Airframe, disturbance: Disturbance | None = None,
                 physics_hz: float = 1000.0, state: list[float] | None = None,
                 ground: bool = True):
        if not (physics_hz > 0.0 and math.isfinite(physics_hz)):
            raise ValueError(f"physics rate must be a positive number of Hz, got {physics_hz}")
        self.airframe = airframe
        self.params = BodyParams.from_airframe(airframe)
        self.disturbance = disturbance or Calm()
        self.h_s = 1.0 / physics_hz
        self.motors = MotorBank(airframe, self.h_s)
        self.s = list(state) if state is not None else initial_state()
        self.steps = 0
        self.t_s = 0.0
        self.status = Status.OK
        self._accel = (0.0, 0.0, 0.0)
        self._t_snap = 0.0
        self._v_snap = (self.s[3], self.s[4], self.s[5])
        self.last_disturbance = (0.0,) * 6
        self.ground = ground
        self.on_ground = ground and self.s[2] <= 0.0
        self.touchdown_m_s: float | None = None   # descent speed of the last touchdown (for the world)

    def step(self, cmd) -> Status:
        """Advance one physics step with normalised motor commands (4 finite floats in 0..1)."""
        if self.status is not Status.OK:
            return self.status
        h = self.h_s
        f_n, tx, ty, tz = self.motors.step(cmd)
        t_mid = self.t_s + 0.5 * h
        dist = self.disturbance.accel(t_mid)
        wind = self.disturbance.wind(t_mid)
        s0 = self.s
        s = rk4_step(s0, h, f_n, tx, ty, tz, dist, wind, self.params)
        self.steps += 1
        self.t_s = self.steps * h
        if s[2] <= 0.0 and self.ground:
            if s0[2] > 0.0:            # a touchdown: its speed, before the gear absorbs it
                self.touchdown_m_s = -s[5]
            s = self._ground(s, f_n, dist)
        else:
            self.on_ground = False
        self.last_disturbance = dist
        self.s = s
        self._check()
        return self.status

    def _ground(self, s: list[float], f_n: float, dist) -> list[float]:
        """The vehicle rests on z = 0 and cannot fall through it. The landing gear absorbs a
        touchdown within GEAR_DECEL_M_S2 (about 10 g: an impact is spread over milliseconds, as
        on real legs, so the accelerometer sees it within its range and its delta velocity is
        the true one); while thrust cannot lift the vehicle, friction stops it within the same
        bound, the gear rocks it level at rates the gyro senses, and then holds it level and
        still (yaw kept). Nothing here changes the state faster than a real IMU would see."""
        s[2] = 0.0
        dv = GEAR_DECEL_M_S2 * self.h_s
        if s[5] < 0.0:
            s[5] = min(0.0, s[5] + dv)
        qw, qx, qy, qz = s[6], s[7], s[8], s[9]
        lift = f_n * self.params.inv_m * (1.0 - 2.0 * (qx * qx + qy * qy)) - self.params.g + dist[2]
        if lift <= 0.0:
            for i in (3, 4):
                v = s[i]
                s[i] = 0.0 if -dv <= v <= dv else (v - dv if v > 0.0 else v + dv)
            if s[3] == 0.0 and s[4] == 0.0 and s[5] == 0.0:
                roll, pitch, yaw = quat_to_euler((qw, qx, qy, qz))
                if abs(roll) < LEVEL_RAD and abs(pitch) < LEVEL_RAD:
                    s[6:10] = euler_to_quat(0.0, 0.0, yaw)
                    s[10:13] = (0.0, 0.0, 0.0)
                    self.on_ground = True
                    return s
                # the gear rocks the vehicle level (at rates the gyro senses), not in one step
                k = 1.0 / LEVEL_TAU_S
                s[10], s[11], s[12] = -k * roll, -k * pitch, 0.0
        self.on_ground = False
        return s

    def _check(self) -> None:
        s = self.s
        if not math.isfinite(sum(s)):      # any NaN or inf makes the sum non-finite
            self.status = Status.NAN_VALUE
        elif not (-POSITION_LIMIT_M < s[0] < POSITION_LIMIT_M and -POSITION_LIMIT_M < s[1] < POSITION_LIMIT_M
                  and -POSITION_LIMIT_M < s[2] < POSITION_LIMIT_M):
            self.status = Status.DIVERGED
        elif not (-RATE_LIMIT_RAD_S < s[10] < RATE_LIMIT_RAD_S and -RATE_LIMIT_RAD_S < s[11] < RATE_LIMIT_RAD_S
                  and -RATE_LIMIT_RAD_S < s[12] < RATE_LIMIT_RAD_S):
            self.status = Status.OVER_SPIN

    def snapshot(self) -> PlantState:
        """The state now; its acceleration is the mean since the previous snapshot (the velocity
        change over that time), so that an IMU sampled once per snapshot integrates to the true
        delta velocity even across a touchdown."""
        s = self.s
        dt = self.t_s - self._t_snap
        if dt > 0.0:
            v0 = self._v_snap
            k = 1.0 / dt
            self._accel = ((s[3] - v0[0]) * k, (s[4] - v0[1]) * k, (s[5] - v0[2]) * k)
            self._t_snap, self._v_snap = self.t_s, (s[3], s[4], s[5])
        return PlantState(self.t_s, (s[0], s[1], s[2]), (s[3], s[4], s[5]),
                          (s[6], s[7], s[8], s[9]), (s[10], s[11], s[12]), self._accel,
                          tuple(self.motors.thrust_n), self.last_disturbance, self.on_ground)


class LiteralPlant:
    """The paper's eq. 8 as printed, for the reproduction mode only.

    State [x, y, z, phi, theta, psi] and their rates; input the virtual accelerations
    (Gx, Gy, Gz, G_phi, G_theta, G_psi) with Gz including gravity compensation:
        x'' = Gx - Js x'/m,  y'' = Gy - Js y'/m,  z'' = Gz - g - Js z'/m
        phi''   = G_phi   - Js phi'/h1   + (h2 - h3)/h1 theta' psi'
        theta'' = G_theta - Js theta'/h2 + (h3 - h1)/h2 phi' psi'
        psi''   = G_psi   - Js psi'/h3   + (h1 - h2)/h3 theta' phi'
    No limits and no ground: the controller's command is realised exactly.
    """

    def __init__(self, airframe: Airframe, disturbance: Disturbance | None = None,
                 physics_hz: float = 1000.0):
        self.airframe = airframe
        self.disturbance = disturbance or Calm()
        self.h_s = 1.0 / physics_hz
        self.s = [0.0] * 12
        self.steps = 0
        self.t_s = 0.0
        self.status = Status.OK
        h1, h2, h3 = airframe.inertia_kg_m2
        m = airframe.mass_kg
        self._k = (airframe.drag_trans_n_s_m / m,) * 3 + (
            airframe.drag_rot_n_m_s_rad / h1, airframe.drag_rot_n_m_s_rad / h2,
            airframe.drag_rot_n_m_s_rad / h3)
        self._c = ((h2 - h3) / h1, (h3 - h1) / h2, (h1 - h2) / h3)
        self._g = airframe.gravity_m_s2
        self.last_disturbance = (0.0,) * 6

    def _deriv(self, s, u, d):
        k, c = self._k, self._c
        return (s[6], s[7], s[8], s[9], s[10], s[11],
                u[0] - k[0] * s[6] + d[0],
                u[1] - k[1] * s[7] + d[1],
                u[2] - self._g - k[2] * s[8] + d[2],
                u[3] - k[3] * s[9] + c[0] * s[10] * s[11] + d[3],
                u[4] - k[4] * s[10] + c[1] * s[9] * s[11] + d[4],
                u[5] - k[5] * s[11] + c[2] * s[10] * s[9] + d[5])

    def step(self, virtual) -> Status:
        if self.status is not Status.OK:
            return self.status
        h = self.h_s
        d = self.disturbance.accel(self.t_s + 0.5 * h)
        s = self.s
        k1 = self._deriv(s, virtual, d)
        k2 = self._deriv([a + 0.5 * h * b for a, b in zip(s, k1)], virtual, d)
        k3 = self._deriv([a + 0.5 * h * b for a, b in zip(s, k2)], virtual, d)
        k4 = self._deriv([a + h * b for a, b in zip(s, k3)], virtual, d)
        self.s = [a + h / 6.0 * (b1 + 2.0 * (b2 + b3) + b4) for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)]
        self.last_disturbance = d
        self.steps += 1
        self.t_s = self.steps * h
        if not all(math.isfinite(v) for v in self.s):
            self.status = Status.NAN_VALUE
        elif max(abs(v) for v in self.s[:3]) > POSITION_LIMIT_M:
            self.status = Status.DIVERGED
        return self.status
