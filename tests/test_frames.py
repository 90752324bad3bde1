"""Frame conversions round-trip, and agree with each other."""
import math
import random

import pytest

from quadcommon import frames as f
from quadcommon.geodesy import Home, parse_home


def _rand_quat(rng):
    q = [rng.gauss(0, 1) for _ in range(4)]
    n = math.sqrt(sum(v * v for v in q))
    return tuple(v / n for v in q)


def _close(a, b, tol=1e-12):
    return all(abs(x - y) <= tol for x, y in zip(a, b))


def test_vector_round_trips():
    v = (1.25, -3.5, 7.0)
    assert f.enu_to_ned(v) == (-3.5, 1.25, -7.0)
    assert f.ned_to_enu(f.enu_to_ned(v)) == v
    assert f.frd_to_flu(f.flu_to_frd(v)) == v


def test_quaternion_conversion_round_trip_and_meaning():
    rng = random.Random(7)
    for _ in range(200):
        q = _rand_quat(rng)
        back = f.quat_ned_frd_to_enu_flu(f.quat_enu_flu_to_ned_frd(q))
        assert _close(back, f._canonical(q))
        # The converted quaternion rotates the converted vector to the converted vector.
        v = tuple(rng.uniform(-2, 2) for _ in range(3))
        world_enu = f.quat_rotate(q, v)
        world_ned = f.quat_rotate(f.quat_enu_flu_to_ned_frd(q), f.flu_to_frd(v))
        assert _close(world_ned, f.enu_to_ned(world_enu), 1e-12)


def test_euler_quaternion_round_trip():
    rng = random.Random(3)
    for _ in range(200):
        e = (rng.uniform(-3, 3), rng.uniform(-1.5, 1.5), rng.uniform(-3, 3))
        assert _close(f.quat_to_euler(f.euler_to_quat(*e)), e, 1e-9)


def test_euler_conversion_matches_quaternion_conversion():
    rng = random.Random(11)
    for _ in range(200):
        e = (rng.uniform(-1, 1), rng.uniform(-1.2, 1.2), rng.uniform(-3, 3))
        q_ned = f.quat_enu_flu_to_ned_frd(f.euler_to_quat(*e))
        got = f.quat_to_euler(q_ned)
        want = f.euler_enu_flu_to_ned_frd(*e)
        assert _close(got[:2], want[:2], 1e-9)
        assert abs(f.wrap_pi(got[2] - want[2])) < 1e-9
        assert _close(f.euler_ned_frd_to_enu_flu(*want)[:2], e[:2], 1e-12)


def test_yaw_conventions():
    # Facing north: ENU yaw 90 deg, NED heading 0; facing east: ENU 0, NED 90 deg.
    assert abs(f.yaw_enu_to_ned(math.pi / 2)) < 1e-12
    assert abs(f.yaw_enu_to_ned(0.0) - math.pi / 2) < 1e-12
    assert abs(f.yaw_ned_to_enu(f.yaw_enu_to_ned(1.0)) - 1.0) < 1e-12


def test_geodesy_round_trip_and_scale():
    home = Home(47.397742, 8.545594, 488.0)
    for n, e, d in [(0, 0, 0), (100.0, -250.0, -30.0), (-1500.0, 2000.0, 5.0)]:
        lat, lon, alt = home.to_global(n, e, d)
        assert _close(home.to_local(lat, lon, alt), (n, e, d), 1e-6)
    lat, _, _ = home.to_global(1000.0, 0.0, 0.0)
    assert abs((lat - home.lat_deg) * math.pi / 180 * 6371000.0 - 1000.0) < 1e-3


@pytest.mark.parametrize("text", ["1,2", "a,b,c", "91,0,0", "0,181,0", "nan,0,0"])
def test_parse_home_rejects(text):
    with pytest.raises(ValueError):
        parse_home(text)


def test_heading_aligned_body_frame_round_trip_and_meaning():
    rng = random.Random(3)
    for _ in range(200):
        v = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-5, 5))
        h = rng.uniform(-math.pi, math.pi)
        assert _close(f.ned_to_frd_level(f.frd_level_to_ned(v, h), h), v, 1e-12)
    # forward when heading east is east; right when heading north is east; down stays down
    assert _close(f.frd_level_to_ned((1.0, 0.0, 0.5), math.pi / 2), (0.0, 1.0, 0.5))
    assert _close(f.frd_level_to_ned((0.0, 2.0, 0.0), 0.0), (0.0, 2.0, 0.0))
    assert _close(f.frd_level_to_ned((0.0, 1.0, 0.0), math.pi / 2), (-1.0, 0.0, 0.0))
    # it agrees with a yaw-only attitude quaternion rotating FRD into NED
    for _ in range(20):
        h = rng.uniform(-math.pi, math.pi)
        v = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-5, 5))
        assert _close(f.frd_level_to_ned(v, h), f.quat_rotate(f.euler_to_quat(0.0, 0.0, h), v), 1e-12)
