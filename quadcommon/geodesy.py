"""Local tangent plane <-> geodetic coordinates around a home point.

Azimuthal equidistant projection on a sphere (the same family PX4 uses for its local frame), so
that GLOBAL_POSITION_INT puts the vehicle where a map expects it. Good to millimetres over the
kilometres a SITL flight covers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

EARTH_RADIUS_M = 6371000.0
DEFAULT_HOME = (47.397742, 8.545594, 488.0)  # deg, deg, m AMSL (PX4's SITL default origin)


@dataclass(frozen=True)
class Home:
    lat_deg: float
    lon_deg: float
    alt_m: float  # AMSL

    def to_global(self, north_m: float, east_m: float, down_m: float) -> tuple[float, float, float]:
        """(lat deg, lon deg, alt m AMSL) of a local NED position."""
        lat0 = math.radians(self.lat_deg)
        lon0 = math.radians(self.lon_deg)
        x = north_m / EARTH_RADIUS_M
        y = east_m / EARTH_RADIUS_M
        c = math.hypot(x, y)
        if c == 0.0:
            lat, lon = lat0, lon0
        else:
            sin_c, cos_c = math.sin(c), math.cos(c)
            lat = math.asin(cos_c * math.sin(lat0) + x * sin_c * math.cos(lat0) / c)
            lon = lon0 + math.atan2(y * sin_c, c * math.cos(lat0) * cos_c - x * math.sin(lat0) * sin_c)
        return (math.degrees(lat), math.degrees(lon), self.alt_m - down_m)

    def to_local(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """Local NED (m) of a geodetic position."""
        lat0 = math.radians(self.lat_deg)
        lat = math.radians(lat_deg)
        dlon = math.radians(lon_deg - self.lon_deg)
        cos_dlon = math.cos(dlon)
        arg = math.sin(lat0) * math.sin(lat) + math.cos(lat0) * math.cos(lat) * cos_dlon
        arg = max(-1.0, min(1.0, arg))
        c = math.acos(arg)
        k = 1.0 if abs(c) < 1e-12 else c / math.sin(c)
        north = k * (math.cos(lat0) * math.sin(lat) - math.sin(lat0) * math.cos(lat) * cos_dlon) * EARTH_RADIUS_M
        east = k * math.cos(lat) * math.sin(dlon) * EARTH_RADIUS_M
        return (north, east, self.alt_m - alt_m)


def parse_home(text: str) -> Home:
    """Parse 'LAT,LON,ALT' (degrees, degrees, metres AMSL); raises ValueError with a reason."""
    parts = text.split(",")
    if len(parts) != 3:
        raise ValueError(f"home must be LAT,LON,ALT, got {text!r}")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"home must be three numbers LAT,LON,ALT, got {text!r}") from None
    if not all(math.isfinite(v) for v in (lat, lon, alt)):
        raise ValueError(f"home must be finite, got {text!r}")
    if not -90.0 <= lat <= 90.0 or not -180.0 <= lon <= 180.0:
        raise ValueError(f"home latitude must be in [-90, 90] and longitude in [-180, 180], got {text!r}")
    return Home(lat, lon, alt)
