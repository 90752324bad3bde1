"""Named sensor noise profiles: what `sitl.sensors.Sensors` simulates, read from YAML.

A profile is one file in `sitl/sensor_profiles/` (or any path) with the unit in every key, parsed
into the frozen `SensorProfile` with range checks and FILE:LINE errors (quadcommon.config):

    none       exact readings, every value fresh each control tick, GPS at 10 Hz without delay
    px4-gz     PX4's Gazebo (gz-sim) x500 figures (the default)
    adis16448  PX4 Gazebo Classic's IMU plugin defaults (ADIS16448) and its GPS/baro/mag plugins
    harsh      PX4 SIH's high-vibration IMU figures, a consumer-grade GPS, a drifting baro

docs/sensors.md cites every number (repository, file, value) and says what was chosen where no
public figure exists.

Conventions. White noise on the IMU is given as a density (per root hertz): the per-sample
standard deviation is density / sqrt(sample period), so a profile means the same at any control
rate. A figure published as a per-sample standard deviation at a rate f is converted with
density = sigma / sqrt(f). Gauss-Markov processes are given by their stationary standard deviation
and time constant; a time constant of 0 means white (a fresh draw per sample) and .inf a pure
random walk (then the "sigma" key is a walk density instead, see the key's name). Per-axis
vectors are in the body FRD axes, as the readings are.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from pathlib import Path

from quadcommon.config import ConfigError, Section, find_named, load_file

PROFILE_DIR = Path(__file__).parent / "sensor_profiles"
DEFAULT_PROFILE = "px4-gz"

Vec3 = tuple[float, float, float]
_ZERO3: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SensorProfile:
    """Every figure the sensor models use. SI units, the unit in each name; FRD body axes."""
    name: str
    # -- IMU (a sample every control tick) --------------------------------------------------
    gyro_noise_rad_s_rthz: Vec3 = _ZERO3          # white noise density, rad/s/sqrt(Hz)
    gyro_bias_walk_rad_s2_rthz: Vec3 = _ZERO3     # bias random-walk density, rad/s^2/sqrt(Hz)
    gyro_bias_tau_s: float = math.inf             # bias correlation time (inf: pure random walk)
    gyro_turn_on_bias_rad_s: Vec3 = _ZERO3        # 1-sigma constant bias drawn at power-on
    gyro_bias_rad_s: Vec3 = _ZERO3                # a fixed bias (a calibration residual), added to it
    gyro_vibration_rad_s_rthz: Vec3 = _ZERO3      # extra white density at hover thrust, x thrust/weight
    accel_noise_m_s2_rthz: Vec3 = _ZERO3
    accel_bias_walk_m_s3_rthz: Vec3 = _ZERO3
    accel_bias_tau_s: float = math.inf
    accel_turn_on_bias_m_s2: Vec3 = _ZERO3
    accel_bias_m_s2: Vec3 = _ZERO3
    accel_vibration_m_s2_rthz: Vec3 = _ZERO3
    # -- magnetometer -------------------------------------------------------------------------
    mag_rate_hz: float = 1000.0                   # at or above the control rate: fresh every tick
    mag_noise_gauss: float = 0.0                  # white, per sample and axis
    # -- barometer ----------------------------------------------------------------------------
    baro_rate_hz: float = 1000.0
    baro_noise_pa: float = 0.0                    # white, per sample
    baro_drift_pa: float = 0.0                    # Gauss-Markov drift, stationary 1-sigma
    baro_drift_tau_s: float = 0.0                 # its time constant (0 with no drift)
    # -- GPS ----------------------------------------------------------------------------------
    gps_rate_hz: float = 10.0
    gps_delay_s: float = 0.0                      # a fix measured at t is delivered at t + delay
    gps_pos_sigma_h_m: float = 0.0                # Gauss-Markov position error, per horizontal axis
    gps_pos_sigma_v_m: float = 0.0
    gps_pos_tau_s: float = 0.0                    # 0: white
    gps_vel_sigma_h_m_s: float = 0.0              # Gauss-Markov velocity error, per horizontal axis
    gps_vel_sigma_v_m_s: float = 0.0
    gps_vel_tau_s: float = 0.0
    gps_satellites: int = 10

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name == "name":
                if not (isinstance(v, str) and v):
                    raise ValueError("a sensor profile needs a non-empty name")
                continue
            for x in (v if isinstance(v, tuple) else (v,)):
                signed = f.name in ("gyro_bias_rad_s", "accel_bias_m_s2")
                if isinstance(x, bool) or not isinstance(x, (int, float)) or math.isnan(x) or (x < 0.0 and not signed):
                    raise ValueError(f"sensor profile {f.name} must be numbers >= 0, got {v!r}")
                if math.isinf(x) and not f.name.endswith("_tau_s"):
                    raise ValueError(f"sensor profile {f.name} must be finite, got {v!r}")
        for rate in ("mag_rate_hz", "baro_rate_hz", "gps_rate_hz"):
            if not 0.0 < getattr(self, rate) < math.inf:
                raise ValueError(f"sensor profile {rate} must be > 0, got {getattr(self, rate)!r}")

    @property
    def exact(self) -> bool:
        """True when every reading is the model value: no noise, bias, drift or vibration (a
        delay may remain)."""
        return all(not any(getattr(self, f.name)) if isinstance(getattr(self, f.name), tuple)
                   else getattr(self, f.name) == 0.0
                   for f in fields(self) if _is_noise(f.name))


def _is_noise(name: str) -> bool:
    return not (name == "name" or name.endswith(("_rate_hz", "_tau_s", "_delay_s")) or name == "gps_satellites")


EXACT = SensorProfile("none")

# key, kind ("vec3", "number", "tau", "int"), upper bound
_KEYS: tuple[tuple[str, str, float], ...] = (
    ("gyro_noise_rad_s_rthz", "vec3", 1.0),
    ("gyro_bias_walk_rad_s2_rthz", "vec3", 1.0),
    ("gyro_bias_tau_s", "tau", math.inf),
    ("gyro_turn_on_bias_rad_s", "vec3", 1.0),
    ("gyro_bias_rad_s", "signed3", 1.0),
    ("gyro_vibration_rad_s_rthz", "vec3", 1.0),
    ("accel_noise_m_s2_rthz", "vec3", 10.0),
    ("accel_bias_walk_m_s3_rthz", "vec3", 10.0),
    ("accel_bias_tau_s", "tau", math.inf),
    ("accel_turn_on_bias_m_s2", "vec3", 10.0),
    ("accel_bias_m_s2", "signed3", 10.0),
    ("accel_vibration_m_s2_rthz", "vec3", 10.0),
    ("mag_rate_hz", "rate", 10000.0),
    ("mag_noise_gauss", "number", 1.0),
    ("baro_rate_hz", "rate", 10000.0),
    ("baro_noise_pa", "number", 1000.0),
    ("baro_drift_pa", "number", 10000.0),
    ("baro_drift_tau_s", "tau", math.inf),
    ("gps_rate_hz", "rate", 100.0),
    ("gps_delay_s", "number", 1.0),
    ("gps_pos_sigma_h_m", "number", 1000.0),
    ("gps_pos_sigma_v_m", "number", 1000.0),
    ("gps_pos_tau_s", "tau", math.inf),
    ("gps_vel_sigma_h_m_s", "number", 100.0),
    ("gps_vel_sigma_v_m_s", "number", 100.0),
    ("gps_vel_tau_s", "tau", math.inf),
    ("gps_satellites", "int", 64),
)
PROFILE_KEYS = ("name", "description") + tuple(k for k, _, _ in _KEYS)


def parse_profile(s: Section) -> SensorProfile:
    """A SensorProfile from one YAML mapping; ConfigError (FILE:LINE: key: why) when a key is
    unknown, missing or out of range. Missing keys take the EXACT profile's value (no noise)."""
    s.allow_only(*PROFILE_KEYS)
    values: dict = {"name": s.string("name")}
    s.string("description", "")
    defaults = EXACT
    for key, kind, hi in _KEYS:
        default = getattr(defaults, key)
        if kind == "vec3":
            values[key] = s.vector(key, 3, list(default), lo=0.0, hi=hi)
        elif kind == "signed3":
            values[key] = s.vector(key, 3, list(default), lo=-hi, hi=hi)
        elif kind == "tau":
            values[key] = s.number(key, default, lo=0.0, allow_inf=True)
        elif kind == "rate":
            values[key] = s.number(key, default, lo=0.0, lo_open=True, hi=hi)
        elif kind == "int":
            values[key] = s.integer(key, default, lo=0, hi=int(hi))
        else:
            values[key] = s.number(key, default, lo=0.0, hi=hi)
    s.reject_unknown()
    try:
        return SensorProfile(**values)
    except ValueError as exc:
        raise ConfigError(f"{s.source}:{s.line}: {exc}") from None


def load_profile(name_or_path: str | SensorProfile) -> SensorProfile:
    """A built-in profile by name (none, px4-gz, adis16448, harsh) or any profile file by path;
    a SensorProfile is returned as it is."""
    if isinstance(name_or_path, SensorProfile):
        return name_or_path
    return parse_profile(load_file(find_named(name_or_path, PROFILE_DIR, "sensor profile")))


def profile_names() -> list[str]:
    return sorted(p.stem for p in PROFILE_DIR.glob("*.yaml"))
