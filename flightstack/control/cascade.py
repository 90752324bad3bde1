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
"""
from __future__ import annotations

import math
from typing import NamedTuple

from quadcommon.airframe import Airframe
from flightstack.control.attitude_ref import (AttitudeReference, ReferenceRate,
                                              literal_attitude_reference)
from flightstack.control.gains import CascadeGains
from flightstack.control.ladrc import LadrcChannel, SmcAladrcChannel
from flightstack.control.mixer import ActuatorModel, Mixer
from flightstack.control.pid import PidChannel

CASCADES = ("smc-aladrc", "ladrc", "pid")


class Measurement(NamedTuple):
    pos_enu_m: tuple[float, float, float]
    vel_enu_m_s: tuple[float, float, float]
    att_rad: tuple[float, float, float]          # roll, pitch, yaw (ZYX, ENU/FLU)
    rates_flu_rad_s: tuple[float, float, float]


class Reference(NamedTuple):
    pos_enu_m: tuple[float, float, float]
    vel_enu_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    acc_enu_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0                         # ENU (from east, counter-clockwise)
    yaw_rate_rad_s: float = 0.0


class Snapshot(NamedTuple):
    """What telemetry shows of the controller (one call per telemetry period, not per tick)."""
    disturbance: tuple[float, ...]       # LESO z3 per channel x, y, z, roll, pitch, yaw (0 for pid)
    target_pos: tuple[float, float, float]
    target_vel: tuple[float, float, float]
    target_acc: tuple[float, float, float]
    target_att: tuple[float, float, float]
    kp: tuple[float, float, float]       # current position PD gains (adapted for smc-aladrc)
    kd: tuple[float, float, float]
    surface: tuple[float, float, float]  # sliding variable S per position axis (0 if none)
    thrust_n: tuple[float, float, float, float]
    saturated: bool


def check_cascade(kind: str) -> str:
    if kind not in CASCADES:
        raise ValueError(f"unknown cascade {kind!r}; expected one of {', '.join(CASCADES)}")
    return kind


class Cascade:
    """The full controller for one vehicle. Call `reset` at start, then `update` once per tick."""

    def __init__(self, airframe: Airframe, gains: CascadeGains, kind: str = "smc-aladrc",
                 rate_hz: float = 500.0, literal: bool = False):
        self.kind = check_cascade(kind)
        if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
            raise ValueError(f"control rate must be a positive number of Hz, got {rate_hz}")
        self.airframe = airframe
        self.literal = literal
        self.dt = 1.0 / rate_hz
        self.mass = airframe.mass_kg
        self.g = airframe.gravity_m_s2
        self.inertia = airframe.inertia_kg_m2
        self.mixer = Mixer(airframe)
        self.actuators = ActuatorModel(airframe, self.dt)
        self.tmax = airframe.thrust_max_n
        self._inv_tmax = 1.0 / self.tmax
        self.gains = gains
        self.attref = AttitudeReference(self.mass, self.g, 4.0 * self.tmax, gains.tilt_max_deg)
        dt = self.dt
        self.roll_rate_ff = ReferenceRate(gains.att_ff_tau_s, dt)
        self.pitch_rate_ff = ReferenceRate(gains.att_ff_tau_s, dt)
        if kind == "pid":
            self.pos_channels = [PidChannel(gains.channel(c), dt) for c in ("x", "y", "z")]
            self.att_channels = [PidChannel(gains.channel(c), dt, wrap=(c == "yaw"))
                        for c in ("roll", "pitch", "yaw")]
        else:
            if kind == "smc-aladrc":
                self.pos_channels = [SmcAladrcChannel(gains.channel(c), gains.smc[c], gains.adaptive, dt)
                            for c in ("x", "y", "z")]
            else:
                self.pos_channels = [LadrcChannel(gains.channel(c), dt) for c in ("x", "y", "z")]
            self.att_channels = [LadrcChannel(gains.channel(c), dt, wrap=(c == "yaw"))
                        for c in ("roll", "pitch", "yaw")]
        self.u_pos = [0.0, 0.0, 0.0]      # realised accelerations over the last interval
        self.u_att = [0.0, 0.0, 0.0]
        self.thrust_cmd_n = [0.0] * 4
        self.virtual = (0.0,) * 6         # literal mode output
        self.saturated = False
        self.target_att = (0.0, 0.0, 0.0)

    # -- gains ---------------------------------------------------------------------------
    def set_gains(self, gains: CascadeGains) -> None:
        """Apply new gains from the next tick on, without a bump: observer, filter, integrator
        and adapted-gain states are kept."""
        self.gains = gains
        dt = self.dt
        for ch, name in zip(self.pos_channels, ("x", "y", "z")):
            g = gains.channel(name)
            if isinstance(ch, SmcAladrcChannel):
                ch.configure_all(g, gains.smc[name], gains.adaptive, dt)
            else:
                ch.configure(g, dt)
        for ch, name in zip(self.att_channels, ("roll", "pitch", "yaw")):
            ch.configure(gains.channel(name), dt)
        self.attref = AttitudeReference(self.mass, self.g, 4.0 * self.tmax, gains.tilt_max_deg)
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

    def update(self, m: Measurement, ref: Reference) -> list[float]:
        """One control tick. Returns normalised motor commands (4 floats in 0..1); in literal
        mode returns the six virtual accelerations instead."""
        pid = self.kind == "pid"
        # LADRC channels take the input realised over the last interval; PID the measured rate.
        aux = m.vel_enu_m_s if pid else self.u_pos
        sat = self.saturated
        px, py, pz = self.pos_channels
        px.frozen = py.frozen = pz.frozen = sat
        rp, rv, ra = ref.pos_enu_m, ref.vel_enu_m_s, ref.acc_enu_m_s2
        mp = m.pos_enu_m
        ax = px.update(mp[0], aux[0], rp[0], rv[0], ra[0])
        ay = py.update(mp[1], aux[1], rp[1], rv[1], ra[1])
        az = pz.update(mp[2], aux[2], rp[2], rv[2], ra[2])
        roll, pitch, yaw = m.att_rad
        sr, crl = math.sin(roll), math.cos(roll)
        sp, cpt = math.sin(pitch), math.cos(pitch)
        sy, cyw = math.sin(yaw), math.cos(yaw)
        if self.literal:
            roll_d, pitch_d = literal_attitude_reference(ax, ay, az + self.g, cyw, sy)
            f_n = 0.0
        else:
            roll_d, pitch_d, f_n = self.attref.update(ax, ay, az, crl * cpt, cyw, sy)
        self.target_att = (roll_d, pitch_d, ref.yaw_rad)
        rr = self.roll_rate_ff.update(roll_d)
        pr = self.pitch_rate_ff.update(pitch_d)
        cr, cp, cy = self.att_channels
        if pid:
            aux = m.rates_flu_rad_s
            cr.frozen = cp.frozen = cy.frozen = sat
        else:
            aux = self.u_att
        u_r = cr.update(roll, aux[0], roll_d, rr)
        u_p = cp.update(pitch, aux[1], pitch_d, pr)
        u_y = cy.update(yaw, aux[2], ref.yaw_rad, ref.yaw_rate_rad_s)
        jx, jy, jz = self.inertia
        if self.literal:
            return self._finish_literal(ax, ay, az, u_r, u_p, u_y, crl * cpt)
        mixer = self.mixer
        cmd = mixer.mix(f_n, jx * u_r, jy * u_p, jz * u_y)
        self.thrust_cmd_n = cmd
        self.saturated = mixer.saturated or self.attref.limited
        # What the motors will actually deliver over the next interval, for the observers.
        f, tx, ty, tz = mixer.wrench(self.actuators.apply(cmd))
        self.u_att = [tx / jx, ty / jy, tz / jz]
        a = f / self.mass
        self.u_pos = [a * (cyw * sp * crl + sy * sr),
                      a * (sy * sp * crl - cyw * sr),
                      a * cpt * crl - self.g]
        inv = self._inv_tmax
        return [cmd[0] * inv, cmd[1] * inv, cmd[2] * inv, cmd[3] * inv]

    def _finish_literal(self, ax, ay, az, u_r, u_p, u_y, tilt):
        """Paper-literal mode: the virtual inputs drive the decoupled eq. 8 directly and are
        realised exactly; the motor thrusts they would need are worked out for the record
        (eq. 7 inverted, eq. 9 for the collective)."""
        gz = az + self.g
        self.u_pos = [ax, ay, az]
        self.u_att = [u_r, u_p, u_y]
        f_n = self.mass * gz / (tilt if abs(tilt) > 1e-6 else 1e-6)
        jx, jy, jz = self.inertia
        w = (f_n, jx * u_r, jy * u_p, jz * u_y)
        self.thrust_cmd_n = [r[0] * w[0] + r[1] * w[1] + r[2] * w[2] + r[3] * w[3] for r in self.mixer.inv]
        self.virtual = (ax, ay, gz, u_r, u_p, u_y)
        return self.virtual

    def snapshot(self, ref: Reference | None = None) -> Snapshot:
        pos, att = self.pos_channels, self.att_channels
        z3 = tuple(getattr(ch, "leso", None).z3 if hasattr(ch, "leso") else 0.0 for ch in pos + att)
        tds = [ch.td for ch in pos]
        kp = tuple(ch.adapt.kp if isinstance(ch, SmcAladrcChannel) else ch.kp for ch in pos)
        kd = tuple(ch.adapt.kd if isinstance(ch, SmcAladrcChannel) else ch.kd for ch in pos)
        surf = tuple(ch.surface.s if isinstance(ch, SmcAladrcChannel) else 0.0 for ch in pos)
        return Snapshot(z3, tuple(t.v1 for t in tds), tuple(t.v2 for t in tds),
                        tuple(t.a for t in tds), self.target_att, kp, kd, surf,
                        tuple(self.thrust_cmd_n), self.saturated)
