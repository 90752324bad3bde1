"""The whole flight controller core (commander, navigator, cascade) flying the plant in one
process, in simulated time, without sockets: the pure layers of both processes wired directly.

The SITL pair does the same over MAVLink; this harness tests the vehicle logic at full speed.
With `estimator="ekf"` the core flies on the plant's simulated sensors (a profile and a seed)
through its EKF, fed exactly as the sim link would feed it (closedloop.sensing's conversions);
failures are injected into those sensors and motors as the plant process would.
"""
from __future__ import annotations

from quadcommon.airframe import load_airframe
from quadcommon.frames import enu_to_ned, flu_to_frd, quat_enu_flu_to_ned_frd
from quadcommon.geodesy import DEFAULT_HOME, Home
from flightstack.control.gains import load_preset
from flightstack.commander import WallFacts
from quadcommon import failures as fl
from closedloop.sensing import gps_fix, imu_sample
from flightstack.core import FlightCore, ekf_params
from flightstack.estimator import make_estimator
from flightstack.events import PlantRequest
from flightstack.inputs import GpsFix, TruthSample
from flightstack.params import build_registry
from sitl import disturbances
from sitl.plant import Plant
from sitl.sensors import Sensors


class InProcessVehicle:
    def __init__(self, airframe: str = "iris", cascade: str = "smc-aladrc", rate_hz: float = 500.0,
                 physics_hz: float = 1000.0, disturbance: str | None = None, seed: int = 0,
                 estimator: str = "truth", sensors: str = "px4-gz"):
        self.af = load_airframe(airframe)
        gains = load_preset(self.af.name)
        self.params = build_registry(gains, cascade)
        self.home = Home(*DEFAULT_HOME)
        est = make_estimator(estimator, ekf_params(self.params), self.home, self.af.gravity_m_s2)
        self.core = FlightCore(self.af, gains, self.params, rate_hz, self.home, est)
        self.sensors = (Sensors(self.home, self.af.gravity_m_s2, sensors, seed, imu_period_s=1.0 / rate_hz,
                                mass_kg=self.af.mass_kg) if estimator == "ekf" else None)
        self.plant = Plant(self.af, disturbances.from_name(disturbance or "none", seed), physics_hz)
        self.n_sub = int(round(physics_hz / rate_hz))
        self.period_us = int(round(1e6 / rate_hz))
        self.time_us = 0
        self.events = []
        self.wall: WallFacts | None = None     # facts a process edge would measure in wall time

    @property
    def t(self) -> float:
        return self.time_us * 1e-6

    def step(self) -> None:
        s = self.plant.snapshot()
        if self.sensors is not None:
            self._sense(s)
        else:
            self._truth(s)
        wall = self.wall if self.wall is not None else WallFacts(offboard_fresh=self.core.offboard.fresh)
        out = self.core.tick(self.time_us, wall)
        self.core.after_answer()
        cmd = out.controls if out.armed else [0.0] * 4
        for _ in range(self.n_sub):
            self.plant.step(cmd)
        self.time_us += self.period_us
        events = self.core.take_events()
        for ev in events:
            if type(ev) is PlantRequest:
                self.inject(ev.failure)
        self.events.extend(events)

    def inject(self, f) -> None:
        """A failure, applied where the plant process applies it."""
        if f.unit is fl.Unit.MOTOR:
            self.plant.motors.working[f.instance - 1] = f.kind is fl.Kind.OK
        else:
            self.sensors.inject_failure(int(f.unit), int(f.kind), f.offset_ned_m)

    def _sense(self, s) -> None:
        for fix in self.sensors.gps_due(s):
            self.core.on_gps(gps_fix(fix))
        self.core.on_imu(imu_sample(self.time_us, self.sensors.inertial(s)))

    def _truth(self, s) -> None:
        self.core.on_truth(TruthSample(self.time_us, quat_enu_flu_to_ned_frd(s.quat_enu_flu),
                                       flu_to_frd(s.rates_flu_rad_s), enu_to_ned(s.pos_enu_m),
                                       enu_to_ned(s.vel_enu_m_s)))
        if self.time_us % 100_000 == 0:
            n, e, d = enu_to_ned(s.pos_enu_m)
            lat, lon, alt = self.home.to_global(n, e, d)
            self.core.on_gps(GpsFix(self.time_us, 3, lat, lon, alt, enu_to_ned(s.vel_enu_m_s), 0.3, 0.4, 10))

    def run_for(self, seconds: float, until=None) -> bool:
        """Step for `seconds` of simulated time, or until `until(self)` is true (returns True)."""
        end = self.time_us + int(seconds * 1e6)
        while self.time_us < end:
            self.step()
            if until is not None and until(self):
                return True
        return until is None

    @property
    def pos(self):
        return tuple(self.plant.s[0:3])


class InProcessMission:
    """Fly mission items on the in-process vehicle through the vehicle's own mission store, as
    an upload over the mission protocol would."""

    def __init__(self, vehicle: InProcessVehicle, items, trajectory: int = 0):
        self.v = vehicle
        vehicle.params.set("MIS_TRAJ", trajectory)
        vehicle.core.mission_commit(items)

    @property
    def behaviour_obj(self):
        """The executor flying it, once started."""
        return self.v.core.mission.running

    def start(self):
        return self.v.core.mission_start(None)
