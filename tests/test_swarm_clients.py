"""A real SDK with several vehicles: MAVSDK-Python 4, one Mavsdk instance per API port, as the
README shows it, against a world of two (scripts/sitl-up --vehicles 2 on free ports)."""
import asyncio

import pytest

from quadcommon.geodesy import DEFAULT_HOME, Home
from quadcommon.instances import grid_homes
from tests.sitl_harness import Fleet
from tests.test_clients import first

pytestmark = pytest.mark.slow


def test_mavsdk_finds_each_vehicle_on_its_api_port_with_its_system_id_and_home(tmp_path):
    pytest.importorskip("mavsdk.asyncio")
    from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
    from mavsdk.asyncio.plugins.action import ActionAsync
    from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
    params = tmp_path / "quick-ekf.yaml"
    params.write_text("EKF2_REQ_GPS_H: 2\n")           # as in test_swarm: not about the alignment
    fleet = Fleet(2, params=str(params))
    api = [g.conn.port.getsockname()[1] for g in fleet.gcs]
    for g in fleet.gcs:
        g.close()                                      # MAVSDK takes the API ports over
    fleet.gcs = []
    homes = grid_homes(Home(*DEFAULT_HOME), 2, 5.0)

    async def main():
        found = []
        sdks = []
        try:
            for port in api:
                ms = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
                sdks.append(ms)
                await ms.add_any_connection(f"udpin://127.0.0.1:{port}")
                system = await ms.first_autopilot(timeout_s=15.0)
                assert system is not None
                tel, action = TelemetryAsync(system), ActionAsync(system)
                await first(tel.subscribe_health(), lambda h: h.is_global_position_ok and h.is_armable,
                            30.0, "armable")
                found.append((await system.get_system_id(), await tel.home(), tel, action))
            # both at once: arm, take off, land, each over its own instance
            for _, _, tel, action in found:
                await action.set_takeoff_altitude(2.0)
                await action.arm()
                await action.takeoff()
            for _, _, tel, _ in found:
                await first(tel.subscribe_position(), lambda p: p.relative_altitude_m > 1.5, 40.0, "climbed")
            for _, _, _, action in found:
                await action.land()
            for _, _, tel, _ in found:
                await first(tel.subscribe_armed(), lambda a: not a, 60.0, "disarmed after landing")
            return [(sid, home.latitude_deg, home.longitude_deg) for sid, home, _, _ in found]
        finally:
            for ms in sdks:
                ms.destroy()

    try:
        got = asyncio.run(asyncio.wait_for(main(), 240.0))
    finally:
        fleet.close()
    assert [sid for sid, _, _ in got] == [1, 2]
    for (sid, lat, lon), h in zip(got, homes):
        north, east, _ = homes[0].to_local(lat, lon, h.alt_m)
        want = homes[0].to_local(h.lat_deg, h.lon_deg, h.alt_m)
        assert abs(north - want[0]) < 0.5 and abs(east - want[1]) < 0.5, (sid, north, east)
