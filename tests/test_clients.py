"""Real clients against the real SITL pair: MAVProxy 1.8.75 driven through its stdin, and
MAVSDK-Python 4 (the MAVSDK C++ core through ctypes) driven with asyncio. These are the
ground stations ARCHITECTURE.md names as the contract's outside world, so each test flies a
mission the way their users do and asserts on what the client itself reports, plus a
pymavlink listener on the other port to check the vehicle's side.

The clients come from the `test` extra and scripts/_venv.sh (MAVProxy is installed there with
--no-deps). A missing client is an error here, never a skip.

Every test starts its own pair on free ports, so they can run side by side, and leaves no
process behind: the pair is stopped and MAVProxy's process group killed in `finally`.
All of them run at --speed max: neither client paces anything by wall time that these flights
depend on (MAVProxy's and MAVSDK's 1 Hz heartbeats are covered by the vehicle's wall-clock
link-loss timeouts and arming grace, ARCHITECTURE.md "Two clocks").
"""
from __future__ import annotations

import asyncio
import importlib.util
import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from contextlib import aclosing, contextmanager
from pathlib import Path

import pytest

from flightstack.control.gains import load_preset
from flightstack.params import build_registry

from groundstation import missionclient
from groundstation.client import Gcs
from groundstation.launcher import Sitl, SitlConfig, free_udp_port
from quadcommon.missionfile import load_mission

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
SQUARE_WPL = ROOT / "missions" / "square.waypoints"
SQUARE_PLAN = ROOT / "missions" / "square.plan"
HOME = (47.397742, 8.545594)          # ARCHITECTURE.md's default geodetic home
ARMED_FLAG = 128                      # MAV_MODE_FLAG_SAFETY_ARMED
PX4_HOLD, PX4_MISSION = (4, 3), (4, 4)


# -- helpers ---------------------------------------------------------------------------------
def horizontal_m(lat1, lon1, lat2, lon2) -> float:
    """Distance on the ground between two nearby points (equirectangular, metres)."""
    r = 6371000.0
    dn = math.radians(lat2 - lat1) * r
    de = math.radians(lon2 - lon1) * r * math.cos(math.radians((lat1 + lat2) / 2))
    return math.hypot(dn, de)


def closest_pass(track, lat, lon):
    """(horizontal distance, relative altitude) of the track point nearest (lat, lon);
    track holds (lat, lon, relative_alt_m)."""
    assert track, "no position received"
    return min((horizontal_m(la, lo, lat, lon), alt) for la, lo, alt in track)


@contextmanager
def sitl_pair(tmp_path: Path, gcs_port: int, api_port: int, speed: str = "max"):
    """The real plant and flight controller, sending to gcs_port and api_port."""
    log_path = tmp_path / "sitl.log"
    log = open(log_path, "w")
    # each pair keeps its onboard logs in its own folder: the log list starts empty
    cfg = SitlConfig(speed=speed, gcs_port=gcs_port, api_port=api_port, sim_port=free_udp_port(),
                     fc_args=["--log-dir", str(tmp_path / "logs")])
    sitl = Sitl(cfg, log=log)
    try:
        sitl.start()
        why = sitl.wait_ready(30.0)
        if why:
            log.flush()
            raise RuntimeError(f"SITL did not start: {why}\n{log_path.read_text()[-4000:]}")
        yield sitl
    finally:
        sitl.stop()
        log.close()


def vehicle_mode(hb) -> tuple[int, int]:
    return (hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF


def wait_reached(gcs: Gcs, seq: int, timeout: float, sim_timeout: float):
    """MISSION_ITEM_REACHED for seq, already received or still to come (the Gcs lock is
    re-entrant, so nothing slips in between the look back and the wait)."""
    with gcs.lock:
        for m in gcs.messages:
            if m.get_type() == "MISSION_ITEM_REACHED" and m.seq == seq:
                return m
        return gcs.wait_for(lambda m: m.seq == seq, "MISSION_ITEM_REACHED", timeout, sim_timeout=sim_timeout)


def gcs_track(gcs: Gcs):
    """(lat, lon, relative alt m) of every GLOBAL_POSITION_INT a Gcs kept."""
    with gcs.lock:
        msgs = list(gcs.messages)
    return [(m.lat * 1e-7, m.lon * 1e-7, m.relative_alt * 1e-3) for m in msgs
            if m.get_type() == "GLOBAL_POSITION_INT"]


# -- MAVProxy ---------------------------------------------------------------------------------
class MavProxy:
    """mavproxy.py as a child driven through stdin; a thread collects its console lines.

    Neither --daemon nor --non-interactive (both stop it reading stdin), and the stdin pipe
    stays open (EOF makes it exit)."""

    def __init__(self, args: list[str], cwd: Path):
        if importlib.util.find_spec("MAVProxy") is None:
            pytest.fail("MAVProxy is not installed: scripts/test installs it "
                        "(pip install --no-deps MAVProxy==1.8.75, see scripts/_venv.sh)")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.p = subprocess.Popen([sys.executable, "-m", "MAVProxy.mavproxy", *args], cwd=cwd, env=env,
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                  text=True, bufsize=1, start_new_session=True)
        self.lines: list[str] = []
        self.cond = threading.Condition()
        self.t0 = time.monotonic()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for line in self.p.stdout:
            with self.cond:
                self.lines.append(f"{time.monotonic() - self.t0:7.2f} {line.rstrip()}")
                self.cond.notify_all()
        with self.cond:
            self.cond.notify_all()

    def mark(self) -> int:
        with self.cond:
            return len(self.lines)

    def send(self, command: str) -> int:
        """Type a command; returns the console position before it (for expect's `since`)."""
        n = self.mark()
        with self.cond:
            self.lines.append(f"{time.monotonic() - self.t0:7.2f} >>> {command}")
        self.p.stdin.write(command + "\n")
        self.p.stdin.flush()
        return n

    def expect(self, pattern: str, timeout: float, since: int = 0) -> re.Match:
        """The first console line from `since` on that matches, other than the commands typed
        (`send` echoes them with " >>> "); fails with the console."""
        m = self.search(pattern, timeout, since)
        if m is None:
            why = "MAVProxy exited" if self.p.poll() is not None else f"not within {timeout:g} s"
            pytest.fail(f"MAVProxy console: no line matching {pattern!r} ({why})\n{self.console()}")
        return m

    def search(self, pattern: str, timeout: float, since: int = 0) -> re.Match | None:
        """As expect, but None when no line matches within the timeout."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        i = since
        with self.cond:
            while True:
                while i < len(self.lines):
                    line = self.lines[i]
                    m = None if " >>> " in line else rx.search(line)
                    if m:
                        return m
                    i += 1
                left = deadline - time.monotonic()
                if left <= 0 or self.p.poll() is not None:
                    return None
                self.cond.wait(min(left, 0.1))

    def until_shown(self, command: str, pattern: str, timeout: float) -> re.Match:
        """Type `command` every second until a line after it matches (MAVProxy shows a value
        it set only once the vehicle's PARAM_VALUE echo has come back)."""
        deadline = time.monotonic() + timeout
        while True:
            m = self.search(pattern, 1.0, self.send(command))
            if m is not None:
                return m
            if time.monotonic() > deadline or self.p.poll() is not None:
                pytest.fail(f"MAVProxy console: {command!r} never showed {pattern!r}\n{self.console()}")

    def console(self, last: int = 80) -> str:
        with self.cond:
            return "\n".join(self.lines[-last:])

    def close(self) -> None:
        if self.p.poll() is None:
            try:
                os.killpg(self.p.pid, signal.SIGTERM)
                self.p.wait(3.0)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                pass
        try:
            os.killpg(self.p.pid, signal.SIGKILL)     # whatever is left of its group
        except ProcessLookupError:
            pass
        self.p.wait(5.0)
        for f in (self.p.stdin, self.p.stdout):
            try:
                f.close()
            except OSError:
                pass
        self.reader.join(2.0)


def test_mavproxy_uploads_arms_switches_modes_and_flies_the_square(tmp_path):
    plan = load_mission(SQUARE_WPL)
    n_items = len(plan.items)
    corners = [(it.x, it.y, it.z) for it in plan.items if it.command == 16]
    api = Gcs("udpin:127.0.0.1:0")                    # the vehicle-side view, on the API port
    api_port = api.conn.port.getsockname()[1]
    gcs_port = free_udp_port()                         # MAVProxy listens here
    mp = None
    try:
        with sitl_pair(tmp_path, gcs_port, api_port):
            api.wait_heartbeat(10.0)
            # No `set param_ftp 0`: the vehicle NAKs MAVLink FTP, so the parameter download
            # must fall back to PARAM_REQUEST_LIST at once instead of after ~11 s of FTP retries.
            mp = MavProxy(["--master", f"udpin:127.0.0.1:{gcs_port}", "--state-basedir", str(tmp_path)],
                          cwd=tmp_path)
            mp.expect(r"Detected vehicle 1:1", 20.0)
            mp.expect(r"online system 1", 10.0)
            m = mp.expect(r"Received (\d+) parameters", 8.0)
            api.param_get("MIS_TAKEOFF_ALT")
            assert int(m.group(1)) == api.latest["PARAM_VALUE"].param_count, mp.console()

            # upload: MAVProxy answers only requests addressed to it (255/230)
            at = mp.send(f"wp load {SQUARE_WPL}")
            mp.expect(rf"Loaded {n_items} waypoints from", 5.0, at)
            mp.expect(rf"Sent all {n_items} waypoints", 10.0, at)
            mp.expect(r"Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 10.0, at)
            got = missionclient.download(api)
            assert len(got) == n_items
            for mine, theirs in zip(plan.items, got):
                assert theirs.command == mine.command
                if mine.command in (16, 22):
                    assert horizontal_m(mine.x, mine.y, theirs.x, theirs.y) < 0.05
                    assert theirs.z == pytest.approx(mine.z, abs=0.01)

            at = mp.send("arm throttle")
            mp.expect(r"Got COMMAND_ACK: COMPONENT_ARM_DISARM: ACCEPTED", 10.0, at)
            mp.expect(r"(?<![A-Z])ARMED\b", 10.0, at)
            api.wait_for(lambda hb: hb.get_srcComponent() == 1 and hb.base_mode & ARMED_FLAG, "HEARTBEAT", 5.0)

            # `mode NAME` is broken for PX4 in MAVProxy 1.8.75; its users send the command
            at = mp.send("long DO_SET_MODE 1 4 3")
            mp.expect(r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED", 10.0, at)

            at = mp.send("long MISSION_START")
            mp.expect(r"Got COMMAND_ACK: MISSION_START: ACCEPTED", 10.0, at)
            mp.expect(r"\bMode MISSION\b", 10.0, at)
            api.wait_for(lambda hb: hb.get_srcComponent() == 1 and vehicle_mode(hb) == PX4_MISSION,
                         "HEARTBEAT", 5.0)

            # pause on the way to the second corner: a real mode change, seen by both sides
            mp.expect(r"\bwaypoint 2\b", 30.0, at)
            at = mp.send("long DO_SET_MODE 1 4 3")
            mp.expect(r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED", 10.0, at)
            mp.expect(r"\bMode LOITER\b", 10.0, at)
            api.wait_for(lambda hb: hb.get_srcComponent() == 1 and vehicle_mode(hb) == PX4_HOLD,
                         "HEARTBEAT", 5.0)
            api.wait_sim(4.0)                          # braking to the stopping point
            held = api.collect(["LOCAL_POSITION_NED", "MISSION_CURRENT", "MISSION_ITEM_REACHED"], 4.0)
            pos = [(m.x, m.y, m.z) for m in held if m.get_type() == "LOCAL_POSITION_NED"]
            cur = [m for m in held if m.get_type() == "MISSION_CURRENT"]
            assert pos and cur
            drift = max(math.dist(p, pos[0]) for p in pos)
            assert drift < 0.3, f"the vehicle moved {drift:.2f} m in Hold"
            held_at = {m.seq for m in cur}
            assert len(held_at) == 1, f"the mission advanced in Hold: {sorted(held_at)}"
            assert held_at.pop() <= n_items - 2, "Hold came too late to leave a corner to resume to"
            assert {m.mission_state for m in cur} == {4}, "MISSION_CURRENT.mission_state is not PAUSED in Hold"
            assert not [m for m in held if m.get_type() == "MISSION_ITEM_REACHED"]

            at = mp.send("long DO_SET_MODE 1 4 4")     # resume
            mp.expect(r"Got COMMAND_ACK: DO_SET_MODE: ACCEPTED", 10.0, at)
            mp.expect(r"\bMode MISSION\b", 10.0, at)
            wait_reached(api, n_items - 2, 30.0, sim_timeout=120.0)   # the last corner
            mp.expect(rf"\bwaypoint {n_items - 1}\b", 10.0, at)  # on to the final RTL item

            track = gcs_track(api)
            for lat, lon, alt in corners:
                d, a = closest_pass(track, lat, lon)
                assert d < 1.0, f"corner {lat:.7f},{lon:.7f} missed by {d:.2f} m"
                assert a == pytest.approx(alt, abs=0.5)
            bad = re.findall(r".*(?:ERROR|DENIED|UNSUPPORTED|FAILED|TEMPORARILY_REJECTED|timed out).*",
                             mp.console(last=10**6))
            assert not bad, "MAVProxy reported problems:\n" + "\n".join(bad)
    finally:
        if mp is not None:
            mp.close()
        api.close()


# -- MAVSDK -----------------------------------------------------------------------------------
async def first(gen, pred, timeout: float, what: str):
    """The first value of a MAVSDK subscription that satisfies pred."""
    last = None
    async with aclosing(gen) as values:
        try:
            async with asyncio.timeout(timeout):
                async for v in values:
                    last = v
                    if pred(v):
                        return v
        except TimeoutError:
            pass
    raise AssertionError(f"MAVSDK: {what} not seen within {timeout:g} s (last value: {last!r})")


async def record(gen, into: list, convert) -> None:
    async with aclosing(gen) as values:
        async for v in values:
            into.append(convert(v))


class Sdk:
    """One MAVSDK instance listening where the vehicle sends its API link."""

    def __init__(self):
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
        self.ms = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
        self.tasks: list[asyncio.Task] = []

    async def connect(self, api_port: int):
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.log_files import LogFilesAsync
        from mavsdk.asyncio.plugins.mission import MissionAsync
        from mavsdk.asyncio.plugins.offboard import OffboardAsync
        from mavsdk.asyncio.plugins.param import ParamAsync
        from mavsdk.asyncio.plugins.mission_raw import MissionRawAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
        await self.ms.add_any_connection(f"udpin://127.0.0.1:{api_port}")
        system = await self.ms.first_autopilot(timeout_s=15.0)
        assert system is not None, "MAVSDK found no autopilot"
        self.system = system
        self.telemetry = TelemetryAsync(system)
        self.action = ActionAsync(system)
        self.mission = MissionAsync(system)
        self.mission_raw = MissionRawAsync(system)
        self.offboard = OffboardAsync(system)
        self.param = ParamAsync(system)
        self.log_files = LogFilesAsync(system)
        self.track: list = []
        self.background(record(self.telemetry.subscribe_position(), self.track,
                               lambda p: (p.latitude_deg, p.longitude_deg, p.relative_altitude_m)))

    def background(self, coro) -> None:
        self.tasks.append(asyncio.create_task(coro))

    async def ready_to_fly(self):
        from mavsdk.plugins.telemetry import FlightMode
        h = await first(self.telemetry.subscribe_health(),
                        lambda h: h.is_global_position_ok and h.is_home_position_ok and h.is_armable,
                        15.0, "health: global position, home and armable")
        home = await self.telemetry.home()
        assert horizontal_m(home.latitude_deg, home.longitude_deg, *HOME) < 0.1
        # a short return (RTL_RETURN_ALT defaults to 60 m): MAVSDK's PARAM_SET only succeeds
        # when the vehicle echoes the same type and value
        await self.action.set_return_to_launch_altitude(10.0)
        assert await self.action.get_return_to_launch_altitude() == pytest.approx(10.0)
        return h, home, FlightMode

    async def arm_and_wait(self):
        await self.action.arm()
        await first(self.telemetry.subscribe_armed(), bool, 10.0, "armed")

    async def return_and_land(self, home, FlightMode):
        await first(self.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.RETURN_TO_LAUNCH,
                    10.0, "flight mode RETURN_TO_LAUNCH")
        await first(self.telemetry.subscribe_in_air(), lambda a: not a, 40.0, "in_air False")
        await first(self.telemetry.subscribe_armed(), lambda a: not a, 20.0, "disarmed after landing")
        pos = await self.telemetry.position()
        assert horizontal_m(pos.latitude_deg, pos.longitude_deg, home.latitude_deg, home.longitude_deg) < 1.0
        assert abs(pos.relative_altitude_m) < 0.3

    async def close(self) -> None:
        for t in self.tasks:
            t.cancel()
        await asyncio.gather(*self.tasks, return_exceptions=True)
        self.ms.destroy()


def run_mavsdk(flow, api_port: int, timeout: float = 60.0) -> list[str]:
    """Run flow(sdk) against the vehicle; returns MAVSDK's own warnings and errors (its log,
    which it also prints to stderr as usual)."""
    from mavsdk.logging import LogLevel, log_subscribe, log_unsubscribe
    problems: list[str] = []

    def on_log(level, message, file, line):
        if level >= LogLevel.WARN:
            problems.append(f"{level.name}: {message} ({file}:{line})")
        return False

    async def main():
        sdk = Sdk()
        try:
            await sdk.connect(api_port)
            await asyncio.wait_for(flow(sdk), timeout)
        finally:
            await sdk.close()

    log_subscribe(on_log)
    try:
        asyncio.run(main())
    finally:
        log_unsubscribe()
    return problems


def test_mavsdk_mission_plugin_flies_uploaded_waypoints(tmp_path):
    from mavsdk.plugins.mission import MissionItem, MissionPlan
    api_port = free_udp_port()                         # MAVSDK listens here
    gcs = Gcs("udpin:127.0.0.1:0")                     # the vehicle-side view, on the GCS port
    gcs_port = gcs.conn.port.getsockname()[1]
    north, east = 10.0 / 111195.0, 10.0 / (111195.0 * math.cos(math.radians(HOME[0])))
    points = [(HOME[0] + north, HOME[1]), (HOME[0] + north, HOME[1] + east), (HOME[0], HOME[1] + east)]
    seen_progress = []
    landed = []

    async def flow(sdk: Sdk):
        _, home, FlightMode = await sdk.ready_to_fly()
        sdk.background(record(sdk.telemetry.subscribe_landed_state(), landed, lambda s: s.name))
        items = [MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=5.0, speed_m_s=4.0,
                             is_fly_through=False, acceptance_radius_m=1.0) for lat, lon in points]
        await sdk.mission.set_return_to_launch_after_mission(False)
        await sdk.mission.upload_mission(MissionPlan(items))
        back = await sdk.mission.download_mission()
        assert [(round(i.latitude_deg, 6), round(i.longitude_deg, 6)) for i in back.mission_items] == \
            [(round(a, 6), round(b, 6)) for a, b in points]
        on_vehicle = [it for it in missionclient.download(gcs) if it.command == 16]
        assert [(round(i.x, 6), round(i.y, 6), i.z) for i in on_vehicle] == \
            [(round(a, 6), round(b, 6), 5.0) for a, b in points]

        await sdk.arm_and_wait()
        await sdk.mission.start_mission()
        await first(sdk.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.MISSION, 10.0,
                    "flight mode MISSION")
        progress = await first(sdk.mission.subscribe_mission_progress(),
                               lambda p: seen_progress.append((p.current, p.total)) or p.current == p.total,
                               40.0, "mission progress current == total")
        assert progress.total == len(points)
        assert [c for c, _ in seen_progress] == sorted(c for c, _ in seen_progress)
        assert await sdk.mission.is_mission_finished()
        assert await sdk.telemetry.armed()
        for lat, lon in points:
            d, alt = closest_pass(sdk.track, lat, lon)
            assert d < 1.0, f"waypoint {lat:.7f},{lon:.7f} missed by {d:.2f} m"
            assert alt == pytest.approx(5.0, abs=0.5)

        await sdk.action.return_to_launch()
        await sdk.return_and_land(home, FlightMode)

    try:
        with sitl_pair(tmp_path, gcs_port, api_port):
            gcs.wait_heartbeat(10.0)
            problems = run_mavsdk(flow, api_port)
            with gcs.lock:
                ext = [m.landed_state for m in gcs.messages if m.get_type() == "EXTENDED_SYS_STATE"]
    finally:
        gcs.close()
    assert not problems, "MAVSDK warned:\n" + "\n".join(problems)
    # EXTENDED_SYS_STATE through the flight, as MAVSDK and the vehicle-side listener saw it:
    # ON_GROUND -> TAKEOFF -> IN_AIR -> LANDING (the return's descent) -> ON_GROUND
    phases = [k for i, k in enumerate(landed) if i == 0 or landed[i - 1] != k]
    assert phases == ["ON_GROUND", "TAKING_OFF", "IN_AIR", "LANDING", "ON_GROUND"], landed
    raw = [k for i, k in enumerate(ext) if i == 0 or ext[i - 1] != k]
    assert raw == [1, 3, 2, 4, 1], raw


def test_mavsdk_mission_raw_flies_the_qgc_plan(tmp_path):
    plan = load_mission(SQUARE_PLAN)
    corners = [(it.x, it.y, it.z) for it in plan.items if it.command == 16]
    api_port = free_udp_port()
    gcs = Gcs("udpin:127.0.0.1:0")
    gcs_port = gcs.conn.port.getsockname()[1]

    async def flow(sdk: Sdk):
        _, home, FlightMode = await sdk.ready_to_fly()
        imported = await sdk.mission_raw.import_qgroundcontrol_mission(str(SQUARE_PLAN))
        items = imported.mission_items
        assert [i.command for i in items] == [it.command for it in plan.items]
        await sdk.mission_raw.upload_mission(items)
        assert len(missionclient.download(gcs)) == len(plan.items)

        await sdk.arm_and_wait()
        await sdk.mission_raw.start_mission()
        await first(sdk.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.MISSION, 10.0,
                    "flight mode MISSION")
        # the plan ends with RTL: the square is flown once its last item is current
        await first(sdk.mission_raw.subscribe_mission_progress(), lambda p: p.current == p.total - 1, 60.0,
                    "mission progress at the RTL item")
        square = list(sdk.track)
        # MAVSDK sees the mission through to its last item
        progress = await first(sdk.mission_raw.subscribe_mission_progress(),
                               lambda p: p.current == p.total, 60.0, "mission progress current == total")
        assert progress.total == len(plan.items)
        await first(sdk.telemetry.subscribe_in_air(), lambda a: not a, 40.0, "in_air False")
        await first(sdk.telemetry.subscribe_armed(), lambda a: not a, 20.0, "disarmed after landing")
        assert await sdk.mission_raw.is_mission_finished()
        for lat, lon, alt in corners:
            d, a = closest_pass(square, lat, lon)
            assert d < 1.0, f"corner {lat:.7f},{lon:.7f} missed by {d:.2f} m"
            assert a == pytest.approx(alt, abs=0.5)
        pos = await sdk.telemetry.position()
        assert horizontal_m(pos.latitude_deg, pos.longitude_deg, home.latitude_deg, home.longitude_deg) < 1.0

    try:
        with sitl_pair(tmp_path, gcs_port, api_port):
            gcs.wait_heartbeat(10.0)
            problems = run_mavsdk(flow, api_port)
    finally:
        gcs.close()
    assert not problems, "MAVSDK warned:\n" + "\n".join(problems)


def test_mavsdk_action_takeoff_goto_and_land(tmp_path):
    """The Action plugin's own commands: takeoff with every param NaN (the vehicle climbs to
    MIS_TAKEOFF_ALT), goto_location (DO_REPOSITION as COMMAND_INT, altitude AMSL), land."""
    api_port = free_udp_port()
    gcs = Gcs("udpin:127.0.0.1:0")
    gcs_port = gcs.conn.port.getsockname()[1]
    north, east = 8.0 / 111195.0, -6.0 / (111195.0 * math.cos(math.radians(HOME[0])))
    target = (HOME[0] + north, HOME[1] + east)

    async def flow(sdk: Sdk):
        _, home, FlightMode = await sdk.ready_to_fly()
        await sdk.action.set_takeoff_altitude(3.0)
        assert await sdk.action.get_takeoff_altitude() == pytest.approx(3.0)
        await sdk.arm_and_wait()
        await sdk.action.takeoff()
        await first(sdk.telemetry.subscribe_in_air(), bool, 10.0, "in_air True")
        await first(sdk.telemetry.subscribe_position(), lambda p: abs(p.relative_altitude_m - 3.0) < 0.2,
                    20.0, "relative altitude 3 m after takeoff")
        await first(sdk.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 20.0,
                    "flight mode HOLD after takeoff")

        await sdk.action.goto_location(target[0], target[1], home.absolute_altitude_m + 4.0, float("nan"))
        await first(sdk.telemetry.subscribe_position(),
                    lambda p: horizontal_m(p.latitude_deg, p.longitude_deg, *target) < 0.3
                    and abs(p.relative_altitude_m - 4.0) < 0.2, 30.0, "at the goto_location target")
        assert await sdk.telemetry.flight_mode() == FlightMode.HOLD

        await sdk.action.land()
        await first(sdk.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.LAND, 10.0,
                    "flight mode LAND")
        await first(sdk.telemetry.subscribe_in_air(), lambda a: not a, 40.0, "in_air False")
        await first(sdk.telemetry.subscribe_armed(), lambda a: not a, 20.0, "disarmed after landing")
        pos = await sdk.telemetry.position()
        assert horizontal_m(pos.latitude_deg, pos.longitude_deg, *target) < 1.0

    try:
        with sitl_pair(tmp_path, gcs_port, api_port):
            gcs.wait_heartbeat(10.0)
            problems = run_mavsdk(flow, api_port)
    finally:
        gcs.close()
    assert not problems, "MAVSDK warned:\n" + "\n".join(problems)


# -- MAVSDK offboard, parameters and logs -------------------------------------------------------
OFFBOARD_RUNS = 10


async def wait_ned(sdk: Sdk, pred, timeout: float, what: str):
    return await first(sdk.telemetry.subscribe_position_velocity_ned(), pred, timeout, what)


async def offboard_cycle(sdk: Sdk, k: int, FlightMode) -> dict:
    """MAVSDK's standard offboard sequence from the ground: a setpoint at the current position,
    offboard.start(), arm, then the climb (a position 5 m up on even runs, vz = -2 m/s on odd
    ones), a move north, velocity in NED, velocity in the body frame; then land."""
    from mavsdk.plugins.offboard import PositionNedYaw, VelocityBodyYawspeed, VelocityNedYaw
    pv = await sdk.telemetry.position_velocity_ned()
    n0, e0, d0 = pv.position.north_m, pv.position.east_m, pv.position.down_m
    await sdk.offboard.set_position_ned(PositionNedYaw(n0, e0, d0, 0.0))
    await sdk.offboard.start()
    await sdk.arm_and_wait()
    if k % 2 == 0:
        await sdk.offboard.set_position_ned(PositionNedYaw(n0, e0, d0 - 5.0, 0.0))
    else:
        await sdk.offboard.set_velocity_ned(VelocityNedYaw(0.0, 0.0, -2.0, 0.0))
        await wait_ned(sdk, lambda p: p.position.down_m < d0 - 4.5, 15.0, "climbing through 4.5 m")
        await sdk.offboard.set_position_ned(PositionNedYaw(n0, e0, d0 - 5.0, 0.0))
    await wait_ned(sdk, lambda p: abs(p.position.down_m - (d0 - 5.0)) < 0.1 and abs(p.velocity.down_m_s) < 0.1,
                   20.0, "at 5 m")
    await sdk.offboard.set_position_ned(PositionNedYaw(n0 + 3.0, e0, d0 - 5.0, 90.0))      # move, face east
    await wait_ned(sdk, lambda p: math.dist((p.position.north_m, p.position.east_m, p.position.down_m),
                                            (n0 + 3.0, e0, d0 - 5.0)) < 0.1, 20.0, "3 m north")
    await first(sdk.telemetry.subscribe_heading(), lambda h: abs(h.heading_deg - 90.0) < 2.0, 10.0, "heading east")
    out = {}
    for name, sp, want in (("ned", VelocityNedYaw(-1.0, 0.0, 0.0, 90.0), (-1.0, 0.0)),
                           ("body", VelocityBodyYawspeed(1.0, 0.0, 0.0, 0.0), (0.0, 1.0))):
        fn = sdk.offboard.set_velocity_ned if name == "ned" else sdk.offboard.set_velocity_body
        await fn(sp)
        await wait_ned(sdk, lambda p: math.hypot(p.velocity.north_m_s - want[0], p.velocity.east_m_s - want[1]) < 0.05,
                       10.0, f"velocity {name} {want}")
        pv = await sdk.telemetry.position_velocity_ned()
        out[name] = (pv.velocity.north_m_s, pv.velocity.east_m_s)
    pv = await sdk.telemetry.position_velocity_ned()
    await sdk.offboard.set_position_ned(PositionNedYaw(pv.position.north_m, pv.position.east_m, d0 - 5.0, 90.0))
    await sdk.offboard.stop()
    await sdk.action.land()
    await first(sdk.telemetry.subscribe_armed(), lambda a: not a, 40.0, "disarmed after landing")
    return out


def test_mavsdk_offboard_standard_sequence_from_the_ground_10_times(tmp_path):
    """Items 2, 3 and 4 of issue 8: the sequence MAVSDK's examples use, ten times in a row on
    one vehicle, with no refusal (any refusal raises OffboardError or ActionError)."""
    api_port = free_udp_port()
    gcs = Gcs("udpin:127.0.0.1:0")
    gcs_port = gcs.conn.port.getsockname()[1]
    runs = []

    async def flow(sdk: Sdk):
        _, _, FlightMode = await sdk.ready_to_fly()
        for k in range(OFFBOARD_RUNS):
            runs.append(await offboard_cycle(sdk, k, FlightMode))

    try:
        with sitl_pair(tmp_path, gcs_port, api_port):
            gcs.wait_heartbeat(10.0)
            problems = run_mavsdk(flow, api_port, timeout=400.0)
            texts = list(gcs.statustexts)
    finally:
        gcs.close()
    assert len(runs) == OFFBOARD_RUNS
    assert not [t for t in texts if "rejected" in t or "not available" in t or "denied" in t.lower()], texts
    assert not problems, "MAVSDK warned:\n" + "\n".join(problems)


async def attitude_cycle(sdk: Sdk, k: int, hover: float) -> float:
    """MAVSDK's standard offboard sequence with attitude setpoints, from the ground: level at
    zero thrust, offboard.start(), arm, thrust up (it takes off above the hover thrust), hold
    10 deg of roll (right on even runs, left on odd ones), level; then Hold and land. Returns
    the roll MAVSDK saw."""
    from mavsdk.plugins.offboard import Attitude
    yaw = (await sdk.telemetry.attitude_euler()).yaw_deg        # hold the heading it has
    pv = await sdk.telemetry.position_velocity_ned()
    d0 = pv.position.down_m
    await sdk.offboard.set_attitude(Attitude(0.0, 0.0, yaw, 0.0))
    await sdk.offboard.start()
    await sdk.arm_and_wait()
    await sdk.offboard.set_attitude(Attitude(0.0, 0.0, yaw, 0.72))
    await wait_ned(sdk, lambda p: p.position.down_m < d0 - 1.5, 15.0, "climbing through 1.5 m")
    roll = 10.0 if k % 2 == 0 else -10.0
    await sdk.offboard.set_attitude(Attitude(roll, 0.0, yaw, hover / math.cos(math.radians(roll))))
    att = await first(sdk.telemetry.subscribe_attitude_euler(), lambda a: abs(a.roll_deg - roll) < 0.5, 10.0,
                      f"roll {roll:g} deg")
    assert abs(math.remainder(att.yaw_deg - yaw, 360.0)) < 2.0 and abs(att.pitch_deg) < 1.0
    await sdk.offboard.set_attitude(Attitude(0.0, 0.0, yaw, hover))
    await first(sdk.telemetry.subscribe_attitude_euler(), lambda a: abs(a.roll_deg) < 0.5, 10.0, "level")
    await sdk.offboard.stop()
    await sdk.action.land()
    await first(sdk.telemetry.subscribe_armed(), lambda a: not a, 60.0, "disarmed after landing")
    return att.roll_deg


def test_mavsdk_offboard_attitude_from_the_ground_10_times(tmp_path):
    """Issue 8's attitude/thrust setpoint: MAVSDK's offboard.set_attitude sequence from the
    ground, ten times in a row on one vehicle, with no refusal."""
    from quadcommon.airframe import load_airframe
    af = load_airframe("iris")
    hover = af.hover_thrust_n / af.thrust_max_n              # the normalised thrust that hovers
    api_port = free_udp_port()
    gcs = Gcs("udpin:127.0.0.1:0")
    gcs_port = gcs.conn.port.getsockname()[1]
    rolls = []

    async def flow(sdk: Sdk):
        await sdk.ready_to_fly()
        await sdk.param.set_param_float("MPC_LAND_SPEED", 2.0)   # shorter landings, a faster test
        # attitude at 5 Hz of simulated time, not 20: at --speed max on a busy machine the Python
        # subscriber cannot keep up with 200+ a second (MAVSDK drops callbacks, and says so)
        await sdk.telemetry.set_rate_attitude_euler(5.0)
        await sdk.telemetry.set_rate_attitude_quaternion(5.0)
        for k in range(OFFBOARD_RUNS):
            rolls.append(await attitude_cycle(sdk, k, hover))

    try:
        with sitl_pair(tmp_path, gcs_port, api_port):
            gcs.wait_heartbeat(10.0)
            problems = run_mavsdk(flow, api_port, timeout=400.0)
            with gcs.lock:                      # the reader appends while the pair runs on
                texts = list(gcs.statustexts)
                ext = [m.landed_state for m in gcs.messages if m.get_type() == "EXTENDED_SYS_STATE"]
    finally:
        gcs.close()
    assert len(rolls) == OFFBOARD_RUNS
    assert not [t for t in texts if "rejected" in t or "not available" in t or "denied" in t.lower()], texts
    assert texts.count("Disarmed after landing") == OFFBOARD_RUNS
    assert ext.count(2) > 0 and ext[-1] == 1                     # in the air, and on the ground at the end
    assert not problems, "MAVSDK warned:\n" + "\n".join(problems)


def test_mavsdk_action_set_current_speed_and_do_orbit(tmp_path):
    """Action's set_current_speed (DO_CHANGE_SPEED) during a goto, and do_orbit (DO_ORBIT): the
    vehicle slows down mid-leg, then circles the point it reached; MAVSDK shows the orbit as
    POSCTL (its FlightMode has no orbit), the heartbeat carries PX4's POSCTL/ORBIT."""
    from mavsdk.plugins.action import OrbitYawBehavior
    api_port = free_udp_port()
    gcs = Gcs("udpin:127.0.0.1:0")
    gcs_port = gcs.conn.port.getsockname()[1]
    north = 80.0 / 111195.0     # a long leg: set_current_speed may land up to 6 s simulated late
    target = (HOME[0] + north, HOME[1])
    seen = {}

    async def flow(sdk: Sdk):
        _, home, FlightMode = await sdk.ready_to_fly()
        await sdk.action.set_takeoff_altitude(3.0)
        await sdk.arm_and_wait()
        await sdk.action.takeoff()
        await first(sdk.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 20.0, "HOLD after takeoff")
        alt = home.absolute_altitude_m + 4.0
        await sdk.action.goto_location(target[0], target[1], alt, 0.0)
        await wait_ned(sdk, lambda p: p.velocity.north_m_s > 4.9, 20.0, "cruising north at 5 m/s")
        await sdk.action.set_current_speed(2.0)
        await wait_ned(sdk, lambda p: abs(p.velocity.north_m_s - 2.0) < 0.05, 10.0, "north at 2 m/s")
        seen["slow"] = await wait_ned(sdk, lambda p: p.position.north_m > 50.0, 30.0, "50 m north")
        await first(sdk.telemetry.subscribe_position(),
                    lambda p: horizontal_m(p.latitude_deg, p.longitude_deg, *target) < 0.3, 30.0, "at the target")
        await sdk.action.do_orbit(5.0, 2.0, OrbitYawBehavior.HOLD_FRONT_TO_CIRCLE_CENTER, target[0], target[1], alt)
        await first(sdk.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.POSCTL, 10.0, "orbit (POSCTL)")
        await first(sdk.telemetry.subscribe_position(),
                    lambda p: abs(horizontal_m(p.latitude_deg, p.longitude_deg, *target) - 5.0) < 0.1, 30.0,
                    "on the circle")
        await wait_ned(sdk, lambda p: abs(math.hypot(p.velocity.north_m_s, p.velocity.east_m_s) - 2.0) < 0.05,
                       30.0, "orbiting at 2 m/s")
        track = []
        await first(sdk.telemetry.subscribe_position(),
                    lambda p: track.append(horizontal_m(p.latitude_deg, p.longitude_deg, *target)) or len(track) > 60,
                    30.0, "60 positions on the circle")
        seen["radius"] = track
        await sdk.action.hold()
        await first(sdk.telemetry.subscribe_flight_mode(), lambda m: m == FlightMode.HOLD, 10.0, "HOLD")
        await sdk.action.land()
        await first(sdk.telemetry.subscribe_armed(), lambda a: not a, 60.0, "disarmed after landing")

    try:
        with sitl_pair(tmp_path, gcs_port, api_port):
            gcs.wait_heartbeat(10.0)
            problems = run_mavsdk(flow, api_port, timeout=120.0)
            with gcs.lock:
                modes = {m.custom_mode for m in gcs.messages if m.get_type() == "HEARTBEAT"}
                orbit = [m for m in gcs.messages if m.get_type() == "ORBIT_EXECUTION_STATUS"]
    finally:
        gcs.close()
    assert not problems, "MAVSDK warned:\n" + "\n".join(problems)
    assert abs(seen["slow"].velocity.north_m_s - 2.0) < 0.05        # measured: 13 mm/s
    assert (3 << 16) | (1 << 24) in modes and orbit and orbit[0].radius == pytest.approx(5.0)
    # MAVSDK's own positions (the EKF's estimate, 1e-7 deg); measured: 30 mm at most
    assert max(abs(r - 5.0) for r in seen["radius"]) < 0.09


def test_mavsdk_typed_parameters_and_log_download(tmp_path):
    """Item 5 (typed parameters through MAVSDK's typed API) and item 6 (its log_files plugin):
    no logs before the first flight, one after it, downloaded completely and read by pymavlink."""
    from mavsdk.plugins.param import ParamError
    from pymavlink import mavutil
    api_port = free_udp_port()
    gcs = Gcs("udpin:127.0.0.1:0")
    gcs_port = gcs.conn.port.getsockname()[1]
    got = {}

    async def flow(sdk: Sdk):
        _, home, FlightMode = await sdk.ready_to_fly()
        await sdk.param.set_param_int("NAV_DLL_ACT", 2)
        got["int"] = await sdk.param.get_param_int("NAV_DLL_ACT")
        await sdk.param.set_param_float("ADRC_X_KP", 2.0)
        got["float"] = await sdk.param.get_param_float("ADRC_X_KP")
        with pytest.raises(ParamError):
            await sdk.param.get_param_float("NAV_DLL_ACT")            # MAVSDK compares types
        with pytest.raises(ParamError):
            await sdk.param.set_param_float("NAV_DLL_ACT", 3.0)
        got["int_after"] = await sdk.param.get_param_int("NAV_DLL_ACT")
        every = await sdk.param.get_all_params()
        got["ints"] = {p.name: p.value for p in every.int_params}
        got["floats"] = {p.name: p.value for p in every.float_params}
        from mavsdk.plugins.log_files import LogFilesError, LogFilesResult
        try:                                     # MAVSDK's answer to LOG_ENTRY num_logs = 0
            got["before"] = await sdk.log_files.get_entries()
        except LogFilesError as exc:
            got["before"] = exc.result
        got["no_logs"] = LogFilesResult.NO_LOGFILES
        await sdk.action.set_takeoff_altitude(2.0)
        await sdk.arm_and_wait()
        await sdk.action.takeoff()
        await first(sdk.telemetry.subscribe_position(), lambda p: abs(p.relative_altitude_m - 2.0) < 0.2,
                    20.0, "2 m after takeoff")
        await sdk.action.land()
        await first(sdk.telemetry.subscribe_armed(), lambda a: not a, 40.0, "disarmed after landing")
        await asyncio.sleep(0.5)
        got["after"] = await sdk.log_files.get_entries()
        path = tmp_path / "downloaded.tlog"
        async for result, progress in sdk.log_files.download_log_file(got["after"][0], str(path)):
            got["progress"] = progress.progress
        got["path"] = path

    try:
        with sitl_pair(tmp_path, gcs_port, api_port):
            gcs.wait_heartbeat(10.0)
            problems = run_mavsdk(flow, api_port, timeout=120.0)
            on_vehicle = gcs.param_get("NAV_DLL_ACT")
    finally:
        gcs.close()
    assert got["int"] == 2 and got["int_after"] == 2 and on_vehicle == 2
    assert got["float"] == pytest.approx(2.0)
    assert {"NAV_DLL_ACT", "MIS_TRAJ", "MC_CASCADE", "BAT_N_CELLS"} <= set(got["ints"])
    assert {"MPC_XY_CRUISE", "ADRC_X_KP"} <= set(got["floats"]) and not set(got["ints"]) & set(got["floats"])
    assert len(got["ints"]) + len(got["floats"]) == len(build_registry(load_preset("iris"), "smc-aladrc"))
    assert got["before"] == got["no_logs"] or got["before"] == []
    [entry] = got["after"]
    data = got["path"].read_bytes()
    assert entry.size_bytes > 20000 and len(data) == entry.size_bytes and got["progress"] == pytest.approx(1.0)
    log = mavutil.mavlink_connection(str(got["path"]))
    types = set()
    while (m := log.recv_match()) is not None:
        types.add(m.get_type())
    assert {"HEARTBEAT", "ATTITUDE", "LOCAL_POSITION_NED", "STATUSTEXT"} <= types and "BAD_DATA" not in types
    # MAVSDK's own words for the two refusals asked for, and for the empty list
    expected = ("Comparison type mismatch", "Wrong type in param set", "No logs available")
    problems = [p for p in problems if not any(e in p for e in expected)]
    assert not problems, "MAVSDK warned:\n" + "\n".join(problems)


# -- MAVSDK-Python's classic API (mavsdk<4) ----------------------------------------------------
CLASSIC = Path(sys.prefix) / "mavsdk-classic"          # scripts/_venv.sh installs it there


def free_tcp_port() -> int:
    """A TCP port free now, drawn as the UDP ones are (below the ephemeral range, where no
    connect() of another process can take it before mavsdk_server binds it)."""
    import socket
    from groundstation.launcher import free_udp_ports
    for _ in range(100):
        port = free_udp_ports(1)
        with socket.socket() as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                continue
        return port
    raise OSError("no free TCP port found")


def test_mavsdk_classic_api_flies_the_standard_offboard_sequence_10_times(tmp_path):
    """The same sequence written against `from mavsdk import System` (MAVSDK-Python 3.x and its
    bundled mavsdk_server), as a child process: the classic package cannot share this
    environment with mavsdk 4."""
    if not (CLASSIC / "mavsdk" / "bin" / "mavsdk_server").exists():
        pytest.fail(f"the classic MAVSDK-Python is not installed in {CLASSIC}: scripts/test installs it "
                    "(pip install --target .venv/mavsdk-classic 'mavsdk<4', see scripts/_venv.sh)")
    api_port = free_udp_port()
    gcs = Gcs("udpin:127.0.0.1:0")
    gcs_port = gcs.conn.port.getsockname()[1]
    env = dict(os.environ, PYTHONPATH=str(CLASSIC), PYTHONWARNINGS="ignore::FutureWarning")
    script = ROOT / "tests" / "clients" / "mavsdk_classic_offboard.py"
    try:
        with sitl_pair(tmp_path, gcs_port, api_port):
            gcs.wait_heartbeat(10.0)
            p = subprocess.Popen([sys.executable, str(script), str(api_port), str(free_tcp_port()),
                                  str(OFFBOARD_RUNS)], env=env, cwd=tmp_path, stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True, start_new_session=True)
            try:
                out, _ = p.communicate(timeout=400)
            finally:
                try:
                    os.killpg(p.pid, signal.SIGKILL)          # mavsdk_server with it
                except ProcessLookupError:
                    pass
                p.wait(5)
            texts = list(gcs.statustexts)
    finally:
        gcs.close()
    result = json.loads(out.strip().splitlines()[-1]) if out.strip() else {"error": "no output"}
    assert p.returncode == 0 and result["runs"] == OFFBOARD_RUNS, out[-4000:]
    assert not [t for t in texts if "rejected" in t or "not available" in t or "denied" in t.lower()], texts


def test_mavproxy_sets_and_shows_typed_parameters(tmp_path):
    """MAVProxy reads PX4's byte-wise INT32 parameters (it knows the vehicle is PX4 from its
    heartbeat) and sets them with their type; floats stay REAL32."""
    api = Gcs("udpin:127.0.0.1:0")
    api_port = api.conn.port.getsockname()[1]
    gcs_port = free_udp_port()
    mp = None
    try:
        with sitl_pair(tmp_path, gcs_port, api_port):
            api.wait_heartbeat(10.0)
            mp = MavProxy(["--master", f"udpin:127.0.0.1:{gcs_port}", "--state-basedir", str(tmp_path),
                           "--cmd", "set param_ftp 0"], cwd=tmp_path)
            mp.expect(r"Received (\d+) parameters", 20.0)
            at = mp.send("param show NAV_DLL_ACT")
            mp.expect(r"NAV_DLL_ACT\s+1(\.0+)?\s*$", 5.0, at)          # 1, not a denormal float
            mp.send("param set NAV_DLL_ACT 2")
            mp.until_shown("param show NAV_DLL_ACT", r"NAV_DLL_ACT\s+2(\.0+)?\s*$", 10.0)   # 2, an integer
            mp.send("param set ADRC_X_KP 2.5")
            mp.until_shown("param show ADRC_X_KP", r"ADRC_X_KP\s+2\.5", 10.0)
            assert api.param_get("NAV_DLL_ACT") == 2 and api.param_types["NAV_DLL_ACT"] == 6   # INT32
            assert api.param_get("ADRC_X_KP") == pytest.approx(2.5)
            bad = re.findall(r".*(?:can't send|refused|ERROR).*", mp.console(last=10**6))
            assert not bad, "MAVProxy reported problems:\n" + "\n".join(bad)
    finally:
        if mp is not None:
            mp.close()
        api.close()
