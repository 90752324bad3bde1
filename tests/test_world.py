"""The pure parts of a world of several vehicles: PX4's instance map, homes and seeds
(quadcommon.instances), the airframe's size, and the world's distances and collisions
(sitl.world)."""
import math

import pytest

from quadcommon import instances
from quadcommon.airframe import load_airframe
from quadcommon.config import ConfigError
from quadcommon.geodesy import DEFAULT_HOME, Home
from sitl.plant import PlantState
from sitl.world import Contact, GroundImpact, World

HOME = Home(*DEFAULT_HOME)


def test_the_instance_map_is_px4s():
    assert [(instances.system_id(i), instances.sim_port(i), instances.api_port(i)) for i in (0, 1, 9)] == [
        (1, 4560, 14540), (2, 4561, 14541), (10, 4569, 14549)]
    assert instances.check_count(10) is None and "1..10" in instances.check_count(11)
    assert instances.check_instance(9) is None and instances.check_instance(10) and instances.check_instance(-1)
    assert instances.check_system_id(250) is None and instances.check_system_id(251) and instances.check_system_id(0)
    assert instances.api_port(instances.MAX_VEHICLES) == instances.GCS_PORT        # why 10 is the limit
    assert instances.check_port_range(65533, 3, "--port") is None
    assert "beyond 65535" in instances.check_port_range(65534, 3, "--port")


def test_grid_homes_are_spacing_apart_on_a_line_east():
    homes = instances.grid_homes(HOME, 4, 5.0)
    assert homes[0] == HOME
    off = instances.world_offsets_enu(homes)
    for i, (e, n, u) in enumerate(off):
        assert (e, n, u) == pytest.approx((5.0 * i, 0.0, 0.0), abs=1e-6)
    assert instances.instance_home(HOME, 3) == homes[3]
    assert instances.close_homes(homes, 5.5) == [(0, 1, pytest.approx(5.0)), (1, 2, pytest.approx(5.0)),
                                                 (2, 3, pytest.approx(5.0))]
    assert instances.close_homes(homes, 4.9) == []
    with pytest.raises(ValueError):
        instances.grid_homes(HOME, 2, math.nan)


def test_vehicle_seeds_keep_vehicle_0s_and_differ_from_each_other_and_other_worlds():
    assert instances.vehicle_seed(7, 0) == 7
    seeds = {instances.vehicle_seed(s, i) for s in range(20) for i in range(1, 10)}
    assert len(seeds) == 20 * 9                                       # none repeats ...
    assert not seeds & set(range(20))                                 # ... nor is a vehicle 0's
    assert instances.vehicle_seed(3, 2) == instances.vehicle_seed(3, 2)


def test_a_homes_file_takes_geodetic_homes_and_offsets(tmp_path):
    f = tmp_path / "homes.yaml"
    f.write_text("description: a square\nhomes:\n  - {lat_deg: 47.397742, lon_deg: 8.545594, alt_m: 488}\n"
                 "  - {east_m: 10}\n  - {north_m: 10, east_m: 10, up_m: 2}\n  - {north_m: 10}\n")
    homes = instances.load_homes(str(f), HOME, 3)
    assert len(homes) == 3
    off = instances.world_offsets_enu(homes)
    assert off[1] == pytest.approx((10.0, 0.0, 0.0), abs=1e-6)
    assert off[2] == pytest.approx((10.0, 10.0, 2.0), abs=1e-6)
    f.write_text("homes:\n  - {lat_deg: 47.4, lon_deg: 8.5, north_m: 3}\n")
    with pytest.raises(ConfigError, match=r"homes.yaml:2: homes\[0\].lat_deg: give lat_deg/lon_deg/alt_m or"):
        instances.load_homes(str(f), HOME, 1)
    f.write_text("homes:\n  - {lat_deg: 95, lon_deg: 8.5}\n")
    with pytest.raises(ConfigError, match=r"lat_deg: must be <= 90"):
        instances.load_homes(str(f), HOME, 1)
    f.write_text("homes:\n  - {east: 3}\n")
    with pytest.raises(ConfigError, match=r"did you mean east_m"):
        instances.load_homes(str(f), HOME, 1)


def test_the_airframes_size_comes_from_its_rotors():
    iris = load_airframe("iris")
    arm = math.hypot(0.13, 0.22)                                   # its longest arm
    prop = 0.5 * math.hypot(0.26, 0.02)                            # half its nearest two rotors' distance
    assert iris.radius_m == pytest.approx(arm + prop, abs=1e-12)
    assert 0.12 < prop < 0.135                                     # a 10-inch propeller is 0.127 m
    assert load_airframe("paper").radius_m == pytest.approx(0.35 * math.sqrt(2) + 0.35, abs=1e-12)


def state(pos, vel=(0.0, 0.0, 0.0)):
    return PlantState(0.0, pos, vel, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0),
                      (0.0,) * 4, (0.0,) * 6, pos[2] <= 0.0)


def test_contacts_begin_once_and_end_only_clear_of_the_touching_distance():
    w = World([(0.0, 0.0, 0.0), (5.0, 0.0, 0.0), (0.0, 20.0, 0.0)], radius_m=0.4)
    far = [state((0, 0, 2)), state((0, 0, 2)), state((0, 0, 2))]
    assert w.update(0.0, far) == [] and w.nearest_m == pytest.approx([5.0, 5.0, 20.0])
    # vehicle 1 flies 4.5 m west, to 0.5 m of vehicle 0: in contact (touching below 0.8 m)
    near = [state((0, 0, 2)), state((-4.5, 0, 2)), state((0, 0, 2))]
    assert w.update(1.0, near) == [Contact(1.0, 0, 1, pytest.approx(0.5))]
    assert w.update(1.002, near) == []                                  # reported once
    graze = [state((0, 0, 2)), state((-4.5 + 0.33, 0, 2)), state((0, 0, 2))]   # 0.83 m: within the release
    assert w.update(1.004, graze) == []
    again = w.update(1.006, near)
    assert again == []                                                   # still the same contact
    apart = [state((0, 0, 2)), state((-3.0, 0, 2)), state((0, 0, 2))]
    assert w.update(2.0, apart) == []
    assert w.update(3.0, near) == [Contact(3.0, 0, 1, pytest.approx(0.5))]   # a new one
    assert w.contacts == 2 and w.closest_m[0] == pytest.approx(0.5) and w.closest_m[2] > 19.0


def test_a_hard_touchdown_is_a_ground_impact_and_a_landing_is_not():
    w = World([(0.0, 0.0, 0.0), (5.0, 0.0, 0.0)], radius_m=0.4)
    assert w.touchdown(1.0, 1, 0.7) is None                             # a landing at 0.7 m/s
    assert w.touchdown(2.0, 1, 4.0) == GroundImpact(2.0, 1, 4.0)
    assert w.impacts == [0, 1]


def test_the_plant_records_each_touchdowns_speed():
    from sitl.plant import Plant, initial_state
    p = Plant(load_airframe("iris"), physics_hz=1000.0, state=initial_state((0.0, 0.0, 1.25)))
    assert p.touchdown_m_s is None
    while p.touchdown_m_s is None:                                      # dropped from 1.25 m, motors off
        p.step((0.0,) * 4)
    assert p.touchdown_m_s == pytest.approx(math.sqrt(2 * 9.81 * 1.25), rel=0.02)   # 4.95 m/s, less drag
    assert p.s[2] == 0.0 and p.s[5] > -p.touchdown_m_s                   # the gear has begun to stop it
    p.touchdown_m_s = None
    for _ in range(100):                                                 # resting: no new touchdown
        p.step((0.0,) * 4)
    assert p.touchdown_m_s is None
