"""PX4's SITL instance map, declared once for the plant, the flight controller and the launcher.

A world of N vehicles (`python -m sitl --vehicles N`) is flown by N flight controllers, one
per instance i = 0 .. N-1 (`python -m flightstack --instance i`). As PX4 SITL's `-i`:

    instance i   system id i + 1   sim link udp 4560 + i   API link udp 14540 + i
                 GCS link to udp 14550 (every instance; a ground station tells them apart by
                 their system ids), from an ephemeral local port of its own

The API ports stop at 14549: instance 10 would send its API link to the GCS port 14550, so a
world holds at most MAX_VEHICLES = 10 vehicles.

Each vehicle has its own home (the geodetic origin of its local frame, as each PX4 SITL
instance has): vehicle 0's is the world's `--home`; the others stand on a line east of it,
`spacing_m` apart (`grid_homes`), or come from a YAML file (`load_homes`). The flight
controller of instance i must use the same home as the plant's vehicle i (its estimator turns
GPS into local positions about it), so the default spacing is declared here for both.

Pure: no I/O beyond reading a homes file through quadcommon.config.
"""
from __future__ import annotations

import hashlib
import math

from quadcommon.config import ConfigError, Section, load_file
from quadcommon.geodesy import Home

MAX_VEHICLES = 10
GCS_PORT = 14550
API_PORT = 14540
SIM_PORT = 4560
DEFAULT_SPACING_M = 5.0          # east, between neighbouring homes
MIN_SYSTEM_ID = 1
MAX_SYSTEM_ID = 250              # 251..255 are ground stations' by convention (QGC 255, MAVProxy 255)
HOME_MARGIN_M = 1.0              # a home closer than the collision distance plus this is warned of:
                                 # GPS error and the drift of a take-off eat up that much


def system_id(instance: int) -> int:
    return instance + 1


def api_port(instance: int, base: int = API_PORT) -> int:
    return base + instance


def sim_port(instance: int, base: int = SIM_PORT) -> int:
    return base + instance


def check_count(n: int) -> str | None:
    """Why a world cannot hold n vehicles, or None."""
    if not 1 <= n <= MAX_VEHICLES:
        why = (f" (instance {MAX_VEHICLES} would send its API link to the GCS port {GCS_PORT})"
               if n > MAX_VEHICLES else "")
        return f"the number of vehicles must be 1..{MAX_VEHICLES}, got {n}{why}"
    return None


def check_instance(i: int) -> str | None:
    """Why i is not an instance number, or None."""
    if not 0 <= i < MAX_VEHICLES:
        return f"the instance must be 0..{MAX_VEHICLES - 1}, got {i}"
    return None


def check_system_id(sid: int) -> str | None:
    if not MIN_SYSTEM_ID <= sid <= MAX_SYSTEM_ID:
        return (f"the system id must be {MIN_SYSTEM_ID}..{MAX_SYSTEM_ID}, got {sid} "
                "(0 is broadcast, 251..255 are ground stations')")
    return None


def check_port_range(base: int, n: int, what: str) -> str | None:
    """Why ports base .. base + n - 1 are not all usable UDP ports, or None (base 0: the
    operating system picks, which only one vehicle can ask for)."""
    if base == 0:
        return None if n == 1 else f"{what} 0 (a free port) serves one vehicle only; give a port for {n}"
    if not (0 < base and base + n - 1 <= 65535):
        return f"{what} {base} + {n - 1} is beyond 65535"
    return None


def vehicle_seed(seed: int, instance: int) -> int:
    """The seed of vehicle `instance`'s own randomness (sensor noise, its gusts) in a world
    seeded with `seed`. Vehicle 0 keeps the world's seed, so that a world of one vehicle is
    bit for bit today's single-vehicle plant; the others get a hash of both, which no other
    world seed gives vehicle 0 (unlike seed + i)."""
    if instance == 0:
        return seed
    digest = hashlib.sha256(f"sitl-vehicle-{instance}-seed-{seed}".encode()).digest()
    return int.from_bytes(digest[:6], "little")


def grid_homes(home0: Home, n: int, spacing_m: float = DEFAULT_SPACING_M) -> tuple[Home, ...]:
    """n homes on a line east of home0, spacing_m apart, at home0's altitude."""
    if not (math.isfinite(spacing_m) and spacing_m >= 0.0):
        raise ValueError(f"the spacing must be a finite number of metres >= 0, got {spacing_m!r}")
    out = [home0]
    for i in range(1, n):
        lat, lon, _ = home0.to_global(0.0, i * spacing_m, 0.0)
        out.append(Home(lat, lon, home0.alt_m))
    return tuple(out)


def instance_home(home0: Home, instance: int, spacing_m: float = DEFAULT_SPACING_M) -> Home:
    return grid_homes(home0, instance + 1, spacing_m)[instance]


HOMES_KEYS = ("lat_deg", "lon_deg", "alt_m", "east_m", "north_m", "up_m")


def parse_homes(root: Section, home0: Home) -> tuple[Home, ...]:
    """A homes file's `homes:` list, in instance order. Each entry is either geodetic,
    `{lat_deg: 47.3977, lon_deg: 8.5456, alt_m: 488}`, or an offset from home0 (the world's
    --home) in metres, `{east_m: 5, north_m: 0, up_m: 0}` (missing offsets are 0)."""
    out = []
    for s in root.sections("homes"):
        s.allow_only(*HOMES_KEYS)
        geodetic = s.has("lat_deg") or s.has("lon_deg")
        if geodetic:
            if any(s.has(k) for k in ("east_m", "north_m", "up_m")):
                raise s.error("lat_deg", "give lat_deg/lon_deg/alt_m or east_m/north_m/up_m, not both")
            out.append(Home(s.number("lat_deg", lo=-90.0, hi=90.0), s.number("lon_deg", lo=-180.0, hi=180.0),
                            s.number("alt_m", home0.alt_m, lo=-1000.0, hi=10000.0)))
        else:
            if s.has("alt_m"):
                raise s.error("alt_m", "an offset entry takes up_m, not alt_m")
            east = s.number("east_m", 0.0, lo=-1e5, hi=1e5)
            north = s.number("north_m", 0.0, lo=-1e5, hi=1e5)
            up = s.number("up_m", 0.0, lo=-1000.0, hi=10000.0)
            lat, lon, alt = home0.to_global(north, east, -up)
            out.append(Home(lat, lon, alt))
        s.reject_unknown()
    if not out:
        raise root.error("homes", "the list is empty")
    return tuple(out)


def load_homes(path: str, home0: Home, n: int) -> tuple[Home, ...]:
    """The first n homes of a homes file (ConfigError naming the file and line if it is
    unusable or holds fewer than n)."""
    root = load_file(path)
    root.allow_only("homes", "description")
    root.raw("description", "")
    homes = parse_homes(root, home0)
    if len(homes) < n:
        raise ConfigError(f"{root.source}:{root.line_of('homes')}: homes: lists {len(homes)} homes "
                          f"for {n} vehicles")
    root.reject_unknown()
    return homes[:n]


def world_offsets_enu(homes: tuple[Home, ...]) -> tuple[tuple[float, float, float], ...]:
    """Each home's position in vehicle 0's local ENU frame (m): the world frame in which
    the plant measures distances between vehicles. The local frames of nearby homes are
    parallel to within millimetres over the tens of metres a swarm spans."""
    h0 = homes[0]
    out = []
    for h in homes:
        n, e, d = h0.to_local(h.lat_deg, h.lon_deg, h.alt_m)
        out.append((e, n, -d))
    return tuple(out)


def close_homes(homes: tuple[Home, ...], distance_m: float) -> list[tuple[int, int, float]]:
    """Pairs of vehicles (i, j, metres apart) whose homes are closer than distance_m."""
    p = world_offsets_enu(homes)
    out = []
    for i in range(len(p)):
        for j in range(i + 1, len(p)):
            d = math.dist(p[i], p[j])
            if d < distance_m:
                out.append((i, j, d))
    return out
