"""What the mission-file readers share: the error format, the list of supported commands, and
the checked [lat, lon, alt] triple."""
from __future__ import annotations

from quadcommon.config import ConfigError, Section, show
from quadcommon.mission import SUPPORTED_COMMANDS

MAX_COORD_M = 1e5            # the limit check_item puts on local metres and altitudes


def item_error(source: str, line: int, where: str, problem: str) -> ConfigError:
    return ConfigError(f"{source}:{line}: {where}: {problem}")


def supported() -> str:
    return ", ".join(f"{n} {name}" for n, name in SUPPORTED_COMMANDS.items())


def check_length(s: Section, key: str, what: str) -> None:
    value = s.raw(key)
    if not isinstance(value, list) or len(value) != 3:
        raise s.error(key, f"must be {what}: a list of 3 numbers, got {show(value)}")


def lat_lon_alt(s: Section, key: str, what: str) -> tuple[float, float, float]:
    check_length(s, key, what)
    lat, lon, alt = s.vector(key, 3, lo=-MAX_COORD_M, hi=MAX_COORD_M)
    if not -90.0 <= lat <= 90.0:
        raise s.error(key, f"latitude must be in [-90, 90] deg, got {lat:g}")
    if not -180.0 <= lon <= 180.0:
        raise s.error(key, f"longitude must be in [-180, 180] deg, got {lon:g}")
    return (lat, lon, alt)
