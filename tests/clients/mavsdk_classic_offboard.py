"""MAVSDK-Python's classic API (mavsdk<4: `from mavsdk import System`, with its bundled
mavsdk_server), run as a child of tests/test_clients.py with PYTHONPATH pointing at the
separate install of scripts/_venv.sh (it cannot share an environment with mavsdk 4).

    python mavsdk_classic_offboard.py API_PORT GRPC_PORT RUNS

Flies MAVSDK's standard offboard sequence RUNS times, written as its examples are, and prints
one JSON line with what happened; exits 0 only if every run flew without a refusal.
"""
import asyncio
import json
import math
import sys

from mavsdk import System
from mavsdk.offboard import PositionNedYaw, VelocityBodyYawspeed, VelocityNedYaw


async def first(gen, pred, timeout, what):
    async def go():
        async for v in gen:
            if pred(v):
                return v
    try:
        return await asyncio.wait_for(go(), timeout)
    except asyncio.TimeoutError:
        raise RuntimeError(f"{what} not seen within {timeout} s") from None


async def ned(drone, pred, timeout, what):
    return await first(drone.telemetry.position_velocity_ned(), pred, timeout, what)


async def cycle(drone, k):
    pv = await first(drone.telemetry.position_velocity_ned(), lambda p: True, 5, "position")
    n0, e0, d0 = pv.position.north_m, pv.position.east_m, pv.position.down_m
    await drone.offboard.set_position_ned(PositionNedYaw(n0, e0, d0, 0.0))
    await drone.offboard.start()
    await drone.action.arm()
    if k % 2 == 0:
        await drone.offboard.set_position_ned(PositionNedYaw(n0, e0, d0 - 5.0, 0.0))
    else:
        await drone.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, -2.0, 0.0))
        await ned(drone, lambda p: p.position.down_m < d0 - 4.5, 15, "climb through 4.5 m")
        await drone.offboard.set_position_ned(PositionNedYaw(n0, e0, d0 - 5.0, 0.0))
    await ned(drone, lambda p: abs(p.position.down_m - (d0 - 5.0)) < 0.1 and abs(p.velocity.down_m_s) < 0.1,
              20, "at 5 m")
    await drone.offboard.set_position_ned(PositionNedYaw(n0 + 3.0, e0, d0 - 5.0, 90.0))
    await ned(drone, lambda p: math.dist((p.position.north_m, p.position.east_m, p.position.down_m),
                                         (n0 + 3.0, e0, d0 - 5.0)) < 0.1, 20, "3 m north")
    await first(drone.telemetry.heading(), lambda h: abs(h.heading_deg - 90.0) < 2.0, 10, "heading east")
    await drone.offboard.set_velocity_ned(VelocityNedYaw(-1.0, 0.0, 0.0, 90.0))
    await ned(drone, lambda p: math.hypot(p.velocity.north_m_s + 1.0, p.velocity.east_m_s) < 0.05, 10, "1 m/s south")
    await drone.offboard.set_velocity_body(VelocityBodyYawspeed(1.0, 0.0, 0.0, 0.0))
    await ned(drone, lambda p: math.hypot(p.velocity.north_m_s, p.velocity.east_m_s - 1.0) < 0.05, 10,
              "1 m/s forward (east)")
    await drone.offboard.stop()
    await drone.action.land()
    await first(drone.telemetry.armed(), lambda a: not a, 40, "disarmed after landing")


async def main(api_port, grpc_port, runs):
    drone = System(port=grpc_port)
    await drone.connect(system_address=f"udpin://127.0.0.1:{api_port}")
    await first(drone.core.connection_state(), lambda s: s.is_connected, 15, "connection")
    await first(drone.telemetry.health(), lambda h: h.is_global_position_ok and h.is_armable, 15, "armable")
    done = 0
    for k in range(runs):
        await cycle(drone, k)
        done += 1
    return done


if __name__ == "__main__":
    api, grpc, n = (int(a) for a in sys.argv[1:4])
    try:
        flown = asyncio.run(main(api, grpc, n))
        print(json.dumps({"runs": flown, "error": None}), flush=True)
        sys.exit(0)
    except Exception as exc:          # the parent test shows it
        print(json.dumps({"runs": None, "error": f"{type(exc).__name__}: {exc}"}), flush=True)
        sys.exit(1)
