"""The named cascades: position loops -> attitude reference -> attitude loops -> mixer.

    smc-aladrc  outer SMC + inner adaptive LADRC on x, y, z; LADRC on roll, pitch, yaw
    ladrc       LADRC on all six channels (gain_scale multiplies the position PD gains)
    pid         PID on all six channels, same pre-filters and mixer

The roll and pitch references are computed each tick from the position loops' output; their
rate (a filtered backward difference) is fed forward to the attitude loops, which removes most
of the attitude loop's lag from the position response (not in the paper; see README).

Every LESO is fed the input realised over the last interval: for attitude channels the torque of
the mixed, clipped and lag-modelled thrusts divided by inertia; for position channels the
acceleration that this thrust produces at the measured attitude. Frames: world ENU, body FLU,
ZYX Euler angles, SI units.

Every channel has the one interface of flightstack/control/channels.py; the cascade kind only
chooses their classes. The paper-literal reproduction is its own class, `LiteralCascade`.

A reference may instead carry an `AttitudeTarget` (offboard SET_ATTITUDE_TARGET): then the
position loops and the attitude reference are bypassed and the attitude loops track it directly,
with the collective thrust it gives. The position channels' observers are still fed the realised
acceleration and their pre-filters follow the measurement, so position control resumes bumplessly.
"""
from __future__ import annotations

import math
from enum import Enum
from typing import NamedTuple

from quadcommon.airframe import Airframe
from flightstack.control.attitude_ref import (AttitudeReference, ReferenceRate,
                                              literal_attitude_reference)
from flightstack.control.channels import LadrcChannel, PidChannel, SmcAladrcChannel
from flightstack.control.gains import ATTITUDE_CHANNELS, POSITION_CHANNELS, CascadeGains
from flightstack.control.mixer import ActuatorModel, Mixer


class CascadeKind(Enum):
    """The named cascades: (position channel class, attitude channel class)."""
    SMC_ALADRC = "smc-aladrc"
    LADRC = "ladrc"
    PID = "pid"

    @classmethod
    def parse(cls, kind: "str | CascadeKind") -> "CascadeKind":
        if isinstance(kind, CascadeKind):
            return kind
        try:
            return cls(kind)
        except ValueError:
            raise ValueError(f"unknown cascade {kind!r}; expected one of {', '.join(CASCADES)}") from None


CASCADES = tuple(k.value for k in CascadeKind)
_CHANNEL_CLASSES = {
    CascadeKind.SMC_ALADRC: (SmcAladrcChannel, LadrcChannel),
    CascadeKind.LADRC: (LadrcChannel, LadrcChannel),
    CascadeKind.PID: (PidChannel, PidChannel),
}


class Measurement(NamedTuple):
    pos_enu_m: tuple[float, float, float]
    vel_enu_m_s: tuple[float, float, float]
    att_rad: tuple[float, float, float]          # roll, pitch, yaw (ZYX, ENU/FLU)
    rates_flu_rad_s: tuple[float, float, float]


class AttitudeTarget(NamedTuple):
    """What the attitude loops track when the position loops are bypassed."""
    att_rad: tuple[float, float, float]          # roll, pitch, yaw (ZYX, ENU/FLU); roll and pitch
                                                 # are clipped to the tilt limit (MC_TILT_MAX)
    rate_rad_s: tuple[float, float, float]       # their rates (Euler-angle rates), fed forward
    thrust: float                                # collective thrust as a fraction of the airframe's
                                                 # full thrust (4 motors at thrust_max_n), 0..1


class Reference(NamedTuple):
    pos_enu_m: tuple[float, float, float]
    vel_enu_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    acc_enu_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0                         # ENU (from east, counter-clockwise)
    yaw_rate_rad_s: float = 0.0
    attitude: AttitudeTarget | None = None       # given: fly it, bypassing the position loops


class Snapshot(NamedTuple):
    """What telemetry shows of the controller (one call per telemetry period, not per tick)."""
    disturbance: tuple[float, ...]       # per channel x, y, z, roll, pitch, yaw (LESO z3; PID: integral)
    target_pos: tuple[float, float, float]
    target_vel: tuple[float, float, float]
    target_acc: tuple[float, float, float]
    target_att: tuple[float, float, float]
    kp: tuple[float, float, float]       # current position PD gains (adapted, for smc-aladrc)
    kd: tuple[float, float, float]
    surface: tuple[float, float, float]  # sliding variable S per position axis (0 if none)
    thrust_n: tuple[float, float, float, float]
    saturated: bool


def check_cascade(kind: str) -> str:
    return CascadeKind.parse(kind).value


class Cascade:
    """The full controller for one vehicle. Call `reset` at start, then `update` once per tick;
    `update` returns the four normalised motor commands."""

    def __init__(self, airframe: Airframe, gains: CascadeGains, kind: "str | CascadeKind" = "smc-aladrc",
                 rate_hz: float = 500.0):
        self.kind = CascadeKind.parse(kind)
        if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
            raise ValueError(f"control rate must be a positive number of Hz, got {rate_hz}")
        self.airframe = airframe
        self.dt = dt = 1.0 / rate_hz
        self.mass = airframe.mass_kg
        self.g = airframe.gravity_m_s2
        self.inertia = airframe.inertia_kg_m2
        self.mixer = Mixer(airframe)
        self.actuators = ActuatorModel(airframe, dt)
        self.tmax = airframe.thrust_max_n
        self._inv_tmax = 1.0 / self.tmax
        self.gains = gains
        self.attref = AttitudeReference(self.mass, self.g, 4.0 * self.tmax, gains.tilt_max_deg)
        self.tilt_max_rad = math.radians(gains.tilt_max_deg)
        self.roll_rate_ff = ReferenceRate(gains.att_ff_tau_s, dt)
        self.pitch_rate_ff = ReferenceRate(gains.att_ff_tau_s, dt)
        pos_cls, att_cls = _CHANNEL_CLASSES[self.kind]
        self.pos_channels = [pos_cls(gains, c, dt) for c in POSITION_CHANNELS]
        self.att_channels = [att_cls(gains, c, dt) for c in ATTITUDE_CHANNELS]
        self.u_pos = [0.0, 0.0, 0.0]      # realised accelerations over the last interval
        self.u_att = [0.0, 0.0, 0.0]
        self.thrust_cmd_n = [0.0] * 4
        self.thrust_accel = 0.0
        self.saturated = False
        self.target_att = (0.0, 0.0, 0.0)

    @staticmethod
    def structure(kind: "str | CascadeKind", gains: CascadeGains) -> tuple:
        """What is fixed when a cascade is built: the kind and the position observers. A change
        of it needs a new Cascade; any other gain change is `set_gains`."""
        return (CascadeKind.parse(kind),) + tuple(gains.channels[c].observer for c in POSITION_CHANNELS)

    # -- gains ---------------------------------------------------------------------------
    def set_gains(self, gains: CascadeGains) -> None:
        """Apply new gains from the next tick on, without a bump: observer, filter, integrator
        and adapted-gain states are kept."""
        self.gains = gains
        dt = self.dt
        for ch in self.pos_channels + self.att_channels:
            ch.configure(gains, dt)
        self.attref = AttitudeReference(self.mass, self.g, 4.0 * self.tmax, gains.tilt_max_deg)
        self.tilt_max_rad = math.radians(gains.tilt_max_deg)
        self.roll_rate_ff.configure(gains.att_ff_tau_s, dt)
        self.pitch_rate_ff.configure(gains.att_ff_tau_s, dt)

    # -- running -------------------------------------------------------------------------
    def reset(self, m: Measurement, thrust_n: float | None = None) -> None:
        """Bumpless start at the measured state. `thrust_n` is the per-motor thrust the motors
        are at now (default: hover)."""
        for i, ch in enumerate(self.pos_channels):
            ch.reset(m.pos_enu_m[i], m.vel_enu_m_s[i])
        for i, ch in enumerate(self.att_channels):
            ch.reset(m.att_rad[i], 0.0)
        self.roll_rate_ff.reset(m.att_rad[0])
        self.pitch_rate_ff.reset(m.att_rad[1])
        t0 = self.airframe.hover_thrust_n if thrust_n is None else thrust_n
        self.actuators.reset([t0] * 4)
        self.thrust_cmd_n = [t0] * 4
        self.u_pos = [0.0, 0.0, 0.0]
        self.u_att = [0.0, 0.0, 0.0]
        self.saturated = False

    def _loops(self, m: Measurement, ref: Reference):
        """The position loops, the attitude reference and the attitude loops of one tick:
        (a_x, a_y, a_z, u_roll, u_pitch, u_yaw, total thrust N, trigonometry of the attitude)."""
        sat = self.saturated
        px, py, pz = self.pos_channels
        rp, rv, ra = ref.pos_enu_m, ref.vel_enu_m_s, ref.acc_enu_m_s2
        mp, mv, up = m.pos_enu_m, m.vel_enu_m_s, self.u_pos
        ax = px.update(mp[0], mv[0], up[0], rp[0], rv[0], ra[0], sat)
        ay = py.update(mp[1], mv[1], up[1], rp[1], rv[1], ra[1], sat)
        az = pz.update(mp[2], mv[2], up[2], rp[2], rv[2], ra[2], sat)
        roll, pitch, yaw = m.att_rad
        trig = (math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch), math.sin(yaw), math.cos(yaw))
        sr, crl, sp, cpt, sy, cyw = trig
        roll_d, pitch_d, f_n = self._attitude_reference(ax, ay, az, crl * cpt, cyw, sy)
        self.target_att = (roll_d, pitch_d, ref.yaw_rad)
        rr = self.roll_rate_ff.update(roll_d)
        pr = self.pitch_rate_ff.update(pitch_d)
        cr, cp, cy = self.att_channels
        w, ua = m.rates_flu_rad_s, self.u_att
        u_r = cr.update(roll, w[0], ua[0], roll_d, rr, 0.0, sat)
        u_p = cp.update(pitch, w[1], ua[1], pitch_d, pr, 0.0, sat)
        u_y = cy.update(yaw, w[2], ua[2], ref.yaw_rad, ref.yaw_rate_rad_s, 0.0, sat)
        return ax, ay, az, u_r, u_p, u_y, f_n, trig

    def _attitude_reference(self, ax, ay, az, tilt, cyw, sy):
        return self.attref.update(ax, ay, az, tilt, cyw, sy)

    def update(self, m: Measurement, ref: Reference) -> list[float]:
        """One control tick: normalised motor commands (4 floats in 0..1)."""
        if ref.attitude is not None:
            return self._update_attitude(m, ref.attitude)
        ax, ay, az, u_r, u_p, u_y, f_n, trig = self._loops(m, ref)
        return self._mix(f_n, u_r, u_p, u_y, trig, self.attref.limited)

    def _update_attitude(self, m: Measurement, at: AttitudeTarget) -> list[float]:
        """The attitude loops on an attitude target, with its collective thrust."""
        mp, mv, up = m.pos_enu_m, m.vel_enu_m_s, self.u_pos
        for i, ch in enumerate(self.pos_channels):
            ch.observe(mp[i], mv[i], up[i])
        lim = self.tilt_max_rad
        roll_d, pitch_d, yaw_d = at.att_rad
        limited = not (-lim <= roll_d <= lim and -lim <= pitch_d <= lim)
        roll_d = -lim if roll_d < -lim else (lim if roll_d > lim else roll_d)
        pitch_d = -lim if pitch_d < -lim else (lim if pitch_d > lim else pitch_d)
        self.target_att = (roll_d, pitch_d, yaw_d)
        self.roll_rate_ff.update(roll_d)           # kept in step, for a bumpless return
        self.pitch_rate_ff.update(pitch_d)
        roll, pitch, yaw = m.att_rad
        trig = (math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch), math.sin(yaw), math.cos(yaw))
        cr, cp, cy = self.att_channels
        w, ua, rd, sat = m.rates_flu_rad_s, self.u_att, at.rate_rad_s, self.saturated
        u_r = cr.update(roll, w[0], ua[0], roll_d, rd[0], 0.0, sat)
        u_p = cp.update(pitch, w[1], ua[1], pitch_d, rd[1], 0.0, sat)
        u_y = cy.update(yaw, w[2], ua[2], yaw_d, rd[2], 0.0, sat)
        thrust = 0.0 if at.thrust < 0.0 else (1.0 if at.thrust > 1.0 else at.thrust)
        return self._mix(4.0 * self.tmax * thrust, u_r, u_p, u_y, trig, limited)

    def _mix(self, f_n: float, u_r: float, u_p: float, u_y: float, trig, limited: bool) -> list[float]:
        """Mix the collective thrust (N) and the attitude loops' outputs, and work out what the
        motors realise for the observers; returns the normalised motor commands."""
        sr, crl, sp, cpt, sy, cyw = trig
        jx, jy, jz = self.inertia
        mixer = self.mixer
        cmd = mixer.mix(f_n, jx * u_r, jy * u_p, jz * u_y)
        self.thrust_cmd_n = cmd
        self.saturated = mixer.saturated or limited
        # What the motors will actually deliver over the next interval, for the observers.
        f, tx, ty, tz = mixer.wrench(self.actuators.apply(cmd))
        self.u_att = [tx / jx, ty / jy, tz / jz]
        a = f / self.mass
        self.thrust_accel = a                   # the specific force along body up, m/s^2
        self.u_pos = [a * (cyw * sp * crl + sy * sr),
                      a * (sy * sp * crl - cyw * sr),
                      a * cpt * crl - self.g]
        inv = self._inv_tmax
        return [cmd[0] * inv, cmd[1] * inv, cmd[2] * inv, cmd[3] * inv]

    def snapshot(self) -> Snapshot:
        chans = [ch.snapshot() for ch in self.pos_channels + self.att_channels]
        pos = chans[:3]
        tds = [ch.td for ch in self.pos_channels]
        return Snapshot(tuple(c.disturbance for c in chans), tuple(t.v1 for t in tds),
                        tuple(t.v2 for t in tds), tuple(t.a for t in tds), self.target_att,
                        tuple(c.kp for c in pos), tuple(c.kd for c in pos), tuple(c.surface for c in pos),
                        tuple(self.thrust_cmd_n), self.saturated)


class LiteralCascade(Cascade):
    """The paper-literal reproduction (CONTROL.md, finding 2): the same channels, but the virtual
    inputs drive the decoupled eq. 8 directly and are realised exactly. `update` returns the six
    virtual accelerations (a_x, a_y, a_z + g, u_roll, u_pitch, u_yaw) for sitl.plant.LiteralPlant;
    the motor thrusts they would need are worked out for the record (eq. 7 inverted, eq. 9)."""

    def _attitude_reference(self, ax, ay, az, tilt, cyw, sy):
        roll_d, pitch_d = literal_attitude_reference(ax, ay, az + self.g, cyw, sy)
        return roll_d, pitch_d, 0.0

    def update(self, m: Measurement, ref: Reference) -> tuple[float, ...]:
        ax, ay, az, u_r, u_p, u_y, _, (sr, crl, sp, cpt, sy, cyw) = self._loops(m, ref)
        gz = az + self.g
        tilt = crl * cpt
        self.u_pos = [ax, ay, az]
        self.u_att = [u_r, u_p, u_y]
        f_n = self.mass * gz / (tilt if abs(tilt) > 1e-6 else 1e-6)
        jx, jy, jz = self.inertia
        w = (f_n, jx * u_r, jy * u_p, jz * u_y)
        self.thrust_cmd_n = [r[0] * w[0] + r[1] * w[1] + r[2] * w[2] + r[3] * w[3] for r in self.mixer.inv]
        return (ax, ay, gz, u_r, u_p, u_y)
