"""Every failsafe of the vehicle, in one pure module.

`Failsafes.update(facts, situation)` takes the facts (link ages measured at the process edge in
wall time, the battery, offboard freshness, the mission, estimator and sensor health) and
returns what to do: a list of `Decision`s, each an optional mode to switch to and a message.
The commander applies them. Each failsafe acts once when its condition begins (and says so
again when it clears), and each is configured by its PX4-named parameter:

    GCS heartbeat lost          COM_DL_LOSS_T (s, wall)      NAV_DLL_ACT     0 none, 1 hold, 2 return, 3 land
    offboard setpoints lost     COM_OF_LOSS_T (s, wall)      COM_OBL_RC_ACT  0/1/5 hold, 3 return, 4 land
    battery low / critical /    BAT_LOW_THR, BAT_CRIT_THR,   COM_LOW_BAT_ACT 0 warn, 2 land at critical,
      emergency                 BAT_EMERGEN_THR                              3 return at critical, land at emergency
    mission replaced in flight  (always)                     hold
    position (GPS) lost         the estimator's position     COM_POS_FS_DELAY, then land (PX4's action:
                                and velocity validity        descend on baro height, dead reckoning)
    estimator unhealthy         attitude or height invalid   land
    a sensor lost               HIL_SENSOR fields stale, or  magnetometer, barometer: report, continue;
                                the sensor stuck (core,      accelerometer: report, the estimator flies on
                                flightstack.sensorcheck)     the actuator model; gyroscope: report (the
                                                             core descends blind, then disarms)
    motor failure               detected from the LESO's     COM_ACT_FAIL_ACT 0 report, 1 hold, 2 land,
                                disturbance estimates        3 return
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

from flightstack.events import Severity
from flightstack.modes import Mode
from flightstack.params import ACT_FAIL_ACTIONS, DLL_ACTIONS, LOW_BAT_ACTIONS, OBL_ACTIONS, ParamRegistry

_MODES = {"hold": Mode.HOLD, "return": Mode.RTL, "land": Mode.LAND}
# what losing each sensor leaves: the estimator's and the core's answer to it
_CONTINUE = "continuing without it"
_WITHOUT = {"accelerometer": "flying on the gyroscope, GPS and barometer",
            "gyroscope": "no attitude estimate"}


class Failsafe(Enum):
    GCS_LOSS = "gcs-loss"
    OFFBOARD_LOSS = "offboard-loss"
    BATTERY_LOW = "battery-low"
    BATTERY_CRITICAL = "battery-critical"
    BATTERY_EMERGENCY = "battery-emergency"
    MISSION_CHANGED = "mission-changed"
    POSITION_LOSS = "position-loss"
    ESTIMATOR = "estimator"
    SENSOR_LOST = "sensor-lost"
    MOTOR_FAILURE = "motor-failure"


@dataclass(frozen=True)
class Facts:
    """What the failsafes look at. The link facts are measured at the process edge in wall
    time; the rest comes from the flight core."""
    gcs_lost: bool = False
    offboard_fresh: bool = True
    battery_remaining: float = 1.0        # state of charge, 0..1
    mission_replaced: bool = False        # the mission being flown was replaced by an upload
    thrust_ratio: float = 1.0             # collective thrust commanded / the weight (the land detector's)
    position_ok: bool = True              # the estimator's horizontal position and velocity are valid
    estimate_ok: bool = True              # its attitude and height are valid, its IMU alive
    sensors_lost: tuple[str, ...] = ()    # sensors whose data stopped (names)
    motor_failed: int | None = None       # the motor (1-4) a failure was detected on


class Situation(NamedTuple):
    """The commander's state the failsafes depend on."""
    armed: bool
    flying: bool
    mode: Mode
    t: float = 0.0                        # simulated time, s


class Decision(NamedTuple):
    failsafe: Failsafe
    mode: Mode | None          # switch to this mode (None: report only)
    text: str
    severity: Severity


class Failsafes:
    """Pure: remembers which conditions it has acted on, nothing else."""

    def __init__(self, params: ParamRegistry):
        self.p = params
        self.active: set[Failsafe] = set()
        self.lost_sensors: set[str] = set()
        self._position_bad_since: float | None = None

    def reset(self) -> None:
        """A new flight: every failsafe may act again."""
        self.active.clear()
        self._position_bad_since = None

    def _begin(self, fs: Failsafe) -> bool:
        if fs in self.active:
            return False
        self.active.add(fs)
        return True

    def update(self, f: Facts, s: Situation) -> list[Decision]:
        out: list[Decision] = []
        if not s.armed:
            return out
        self._gcs(f, s, out)
        self._offboard(f, s, out)
        self._battery(f, s, out)
        self._sensors(f, out)
        self._estimator(f, s, out)
        self._motor(f, s, out)
        if f.mission_replaced and s.mode is Mode.MISSION:
            out.append(Decision(Failsafe.MISSION_CHANGED, Mode.HOLD, "Mission changed in flight: holding",
                                Severity.WARNING))
        return out

    def _gcs(self, f: Facts, s: Situation, out: list) -> None:
        fs = Failsafe.GCS_LOSS
        if not f.gcs_lost:
            if fs in self.active:
                self.active.discard(fs)
                out.append(Decision(fs, None, "GCS connection regained", Severity.INFO))
            return
        if not s.flying or not self._begin(fs):
            return
        action = DLL_ACTIONS.get(int(self.p.get("NAV_DLL_ACT")))
        if action is None:
            out.append(Decision(fs, None, "GCS connection lost (no action: NAV_DLL_ACT = 0)", Severity.WARNING))
        else:
            out.append(Decision(fs, _MODES[action], f"Failsafe: GCS connection lost, {action}", Severity.CRITICAL))

    def _offboard(self, f: Facts, s: Situation, out: list) -> None:
        fs = Failsafe.OFFBOARD_LOSS
        if f.offboard_fresh or s.mode is not Mode.OFFBOARD:
            self.active.discard(fs)
            return
        if not self._begin(fs):
            return
        action = OBL_ACTIONS.get(int(self.p.get("COM_OBL_RC_ACT")), "hold")
        loss = self.p.get("COM_OF_LOSS_T")
        out.append(Decision(fs, _MODES[action], f"Failsafe: offboard setpoints lost for {loss:g} s, {action}",
                            Severity.CRITICAL))

    def _battery(self, f: Facts, s: Situation, out: list) -> None:
        r = f.battery_remaining
        pct = f"{r * 100:.0f} % remaining"
        action = LOW_BAT_ACTIONS.get(int(self.p.get("COM_LOW_BAT_ACT")))
        if r < self.p.get("BAT_EMERGEN_THR") and self._begin(Failsafe.BATTERY_EMERGENCY):
            self.active.update((Failsafe.BATTERY_LOW, Failsafe.BATTERY_CRITICAL))
            mode = Mode.LAND if action is not None and s.flying else None
            out.append(Decision(Failsafe.BATTERY_EMERGENCY, mode, f"Battery emergency: {pct}, landing"
                                if mode else f"Battery emergency: {pct}, land now", Severity.EMERGENCY))
        elif r < self.p.get("BAT_CRIT_THR") and self._begin(Failsafe.BATTERY_CRITICAL):
            self.active.add(Failsafe.BATTERY_LOW)
            mode = _MODES[action] if action is not None and s.flying else None
            out.append(Decision(Failsafe.BATTERY_CRITICAL, mode,
                                f"Battery critical: {pct}, {action}" if mode else f"Battery critical: {pct}, land now",
                                Severity.CRITICAL))
        elif r < self.p.get("BAT_LOW_THR") and self._begin(Failsafe.BATTERY_LOW):
            out.append(Decision(Failsafe.BATTERY_LOW, None, f"Battery low: {pct}", Severity.WARNING))

    def _sensors(self, f: Facts, out: list) -> None:
        lost = set(f.sensors_lost)
        for name in sorted(lost - self.lost_sensors):
            out.append(Decision(Failsafe.SENSOR_LOST, None, f"{name.capitalize()} lost: {_WITHOUT.get(name, _CONTINUE)}",
                                Severity.CRITICAL))
        for name in sorted(self.lost_sensors - lost):
            out.append(Decision(Failsafe.SENSOR_LOST, None, f"{name.capitalize()} back", Severity.INFO))
        self.lost_sensors = lost

    def _estimator(self, f: Facts, s: Situation, out: list) -> None:
        if not f.estimate_ok:
            if s.flying and self._begin(Failsafe.ESTIMATOR):
                out.append(Decision(Failsafe.ESTIMATOR, Mode.LAND, "Failsafe: estimator unhealthy, landing",
                                    Severity.CRITICAL))
            return
        if f.position_ok:
            self._position_bad_since = None
            if Failsafe.POSITION_LOSS in self.active:
                self.active.discard(Failsafe.POSITION_LOSS)
                out.append(Decision(Failsafe.POSITION_LOSS, None, "Position estimate regained", Severity.INFO))
            return
        if not s.flying:
            return
        if self._position_bad_since is None:
            self._position_bad_since = s.t
        if s.t - self._position_bad_since >= self.p.get("COM_POS_FS_DELAY") and self._begin(Failsafe.POSITION_LOSS):
            out.append(Decision(Failsafe.POSITION_LOSS, Mode.LAND,
                                "Failsafe: no position estimate (GPS lost), landing on dead reckoning",
                                Severity.CRITICAL))

    def _motor(self, f: Facts, s: Situation, out: list) -> None:
        if f.motor_failed is None or not s.flying or not self._begin(Failsafe.MOTOR_FAILURE):
            return
        action = ACT_FAIL_ACTIONS.get(int(self.p.get("COM_ACT_FAIL_ACT")))
        text = f"Motor failure detected: motor {f.motor_failed}"
        out.append(Decision(Failsafe.MOTOR_FAILURE, _MODES[action] if action else None,
                            f"{text}, {action}" if action else text, Severity.EMERGENCY))
