"""A small pymavlink ground station for scripts and tests: connect, command, and watch telemetry
in simulated time (every message carries the vehicle's time_boot_ms or time_usec).

    gcs = Gcs(14550)                       # listen where the vehicle sends (udpin)
    gcs.wait_heartbeat()
    gcs.command(400, 1)                    # arm -> MAV_RESULT
    gcs.wait_for(lambda m: m.z < -2.4, "LOCAL_POSITION_NED", sim_timeout=20)

A reader thread collects everything the vehicle sends; a second thread sends GCS heartbeats at
1 Hz of wall time, as a real ground station does.
"""
from __future__ import annotations

import math
import os
import struct
import socket
import threading
import time
from collections import deque

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

MODES = {"HOLD": (4, 3), "LOITER": (4, 3), "TAKEOFF": (4, 2), "LAND": (4, 6), "RTL": (4, 5),
         "RETURN": (4, 5), "MISSION": (4, 4), "OFFBOARD": (6, 0), "POSCTL": (3, 0)}
MODE_NAMES = {v: k for k, v in MODES.items() if k not in ("LOITER", "RETURN")}


def stamp_ms(m) -> int | None:
    """The vehicle's simulated time a message carries (time_boot_ms), or None; SYSTEM_TIME's
    time_boot_ms does not count (it pairs the clock with UTC and may run ahead of the streams)."""
    tb = getattr(m, "time_boot_ms", None)
    return None if tb is None or m.get_type() == "SYSTEM_TIME" else tb


class Gcs:
    def __init__(self, port: int | str, system: int = 255, component: int = 190, heartbeat: bool = True,
                 keep: int = 200000, target: int = 1):
        """`target`: the vehicle's system id (instance i of a swarm is i + 1); messages from
        other systems are ignored, and commands go to it."""
        url = port if isinstance(port, str) else f"udpin:127.0.0.1:{port}"
        self.target = target
        self.conn = mavutil.mavlink_connection(url, source_system=system, source_component=component,
                                               dialect="common")
        self.mav = self.conn.mav
        port = getattr(self.conn, "port", None)
        if port is not None:
            # a flight at full speed bursts faster than a Python reader drains: a 4 MiB buffer
            # (the kernel may cap it at net.core.rmem_max) keeps bursts from being dropped
            port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        # pymavlink's UDP server socket is not thread-safe: sending iterates the set of peers that
        # the reader thread adds to. One lock around writes and reads of that set keeps the
        # heartbeat thread from dying of "set changed size during iteration".
        self._io = threading.Lock()
        write, recv = self.conn.write, self.conn.recv

        def locked_write(buf):
            with self._io:
                return write(buf)

        def locked_recv(n=None):
            with self._io:
                return recv(n)

        self.conn.write = locked_write
        self.conn.recv = locked_recv
        self.lock = threading.Condition()
        self.messages: deque = deque(maxlen=keep)     # the newest messages, in arrival order
        self.count = 0                                # messages ever received
        self.latest: dict = {}
        self.statustexts: list[str] = []
        self.param_types: dict[str, int] = {}           # name -> MAV_PARAM_TYPE, as the vehicle says
        self._chunks: dict[int, dict[int, str]] = {}
        self.time_boot_ms = 0
        self.heartbeats_sent = 0
        self._tlog = None
        self._stop = threading.Event()
        self._hb_silent = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self._hb = None
        if heartbeat:
            self._hb = threading.Thread(target=self._heartbeat, daemon=True)
            self._hb.start()

    # -- threads -------------------------------------------------------------------------
    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                m = self.conn.recv_match(blocking=True, timeout=0.2)
            except Exception:
                continue
            if m is None or m.get_type() == "BAD_DATA":
                continue
            if m.get_srcSystem() != self.target:
                continue
            if self._tlog is not None:
                # tlog: 8-byte big-endian microseconds since the epoch, then the raw message,
                # the format QGroundControl, MAVProxy and MAVExplorer read
                self._tlog.write(struct.pack(">Q", int(time.time() * 1e6)) + bytes(m.get_msgbuf()))
            with self.lock:
                t = m.get_type()
                tb = stamp_ms(m)
                if tb is not None:
                    self.time_boot_ms = max(self.time_boot_ms, tb)
                self.messages.append(m)
                self.count += 1
                self.latest[t] = m
                if t == "STATUSTEXT":
                    self._statustext(m)
                elif t == "PARAM_VALUE":
                    self.param_types[m.param_id] = m.param_type
                self.lock.notify_all()

    def _statustext(self, m) -> None:
        """Long texts come in 50-character chunks sharing an id; the last one is shorter."""
        if not m.id:
            self.statustexts.append(m.text)
            return
        parts = self._chunks.setdefault(m.id, {})
        parts[m.chunk_seq] = m.text
        if len(m.text) < 50:
            self.statustexts.append("".join(parts[k] for k in sorted(parts)))
            del self._chunks[m.id]

    def _heartbeat(self) -> None:
        while not self._stop.is_set():
            if self._hb_silent.is_set():
                self._stop.wait(0.2)
                continue
            try:
                self.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                        mavlink.MAV_STATE_ACTIVE)
                with self.lock:
                    self.heartbeats_sent += 1
                    self.lock.notify_all()
            except Exception:       # a ground station keeps heartbeating whatever one send did
                pass
            self._stop.wait(1.0)

    def stop_heartbeats(self) -> None:
        """Go silent (to test the vehicle's GCS-loss failsafe)."""
        self._hb_silent.set()

    def close(self) -> None:
        self._stop.set()
        self._reader.join(2.0)
        if self._hb is not None:
            self._hb.join(2.0)
        if self._tlog is not None:
            self._tlog.close()
            self._tlog = None
        self.conn.close()

    def sign(self, key: bytes) -> None:
        """MAVLink 2 signing of everything we send, with this 32-byte key."""
        s = self.mav.signing
        s.secret_key = key
        s.sign_outgoing = True
        s.link_id = 1
        s.timestamp = int((time.time() - 1420070400) * 1e5)    # 10 us units since 2015
        s.allow_unsigned_callback = lambda mav, msg_id: True   # the vehicle's telemetry is signed anyway

    def record(self, path) -> None:
        """Write everything received from now on to a telemetry log (.tlog)."""
        self._tlog = open(path, "wb")

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # -- waiting -------------------------------------------------------------------------
    @property
    def sim_time(self) -> float:
        return self.time_boot_ms / 1000.0

    def _since(self, n: int) -> list:
        """Messages received after the first n (n counts every message ever received)."""
        first = self.count - len(self.messages)
        return list(self.messages)[max(n - first, 0):]

    def wait_for(self, pred, types=None, timeout: float = 30.0, sim_timeout: float | None = None):
        """The first message (of `types`) from now on for which pred(m) holds; raises
        TimeoutError after `timeout` wall seconds or `sim_timeout` simulated seconds."""
        types = {types} if isinstance(types, str) else (set(types) if types else None)
        deadline = time.monotonic() + timeout
        with self.lock:
            n = self.count
            sim_end = self.sim_time + sim_timeout if sim_timeout is not None else None
            while True:
                new = self._since(n)
                n = self.count
                for m in new:
                    if (types is None or m.get_type() in types) and pred(m):
                        return m
                if sim_end is not None and self.sim_time > sim_end:
                    raise TimeoutError(f"condition not met within {sim_timeout:g} s of simulated time")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"condition not met within {timeout:g} s of wall time")
                self.lock.wait(min(left, 0.2))

    def wait_text(self, *parts: str, timeout: float = 10.0, nap: float | None = None) -> str:
        """A STATUSTEXT (already received or coming) that contains every one of `parts`.
        `nap`: look every `nap` seconds instead of at every frame the reader signals (a long
        wait at --speed max, where thousands of wake-ups a second would take CPU from the pair)."""
        deadline = time.monotonic() + timeout
        with self.lock:
            while True:
                for text in self.statustexts:
                    if all(p in text for p in parts):
                        return text
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"no STATUSTEXT with {parts}; got {self.statustexts[-5:]}")
                if nap is None:
                    self.lock.wait(min(left, 0.1))
                else:
                    self.lock.release()
                    try:
                        time.sleep(min(left, nap))
                    finally:
                        self.lock.acquire()

    def wait_heartbeats_sent(self, n: int, timeout: float = 10.0) -> None:
        """Until this client has sent n heartbeats in all (they go out at 1 Hz of wall time)."""
        deadline = time.monotonic() + timeout
        with self.lock:
            while self.heartbeats_sent < n:
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"sent {self.heartbeats_sent} heartbeats, not {n}")
                self.lock.wait(min(left, 0.2))

    def wait_heartbeat(self, timeout: float = 30.0):
        return self.wait_for(lambda m: m.get_srcComponent() == 1, "HEARTBEAT", timeout)

    def wait_sim(self, seconds: float, timeout: float = 120.0) -> None:
        """Let `seconds` of simulated time pass."""
        end = self.sim_time + seconds
        self.wait_for(lambda m: self.sim_time >= end, None, timeout)

    def collect(self, types, sim_seconds: float, timeout: float = 120.0) -> list:
        """All messages of `types` over the next `sim_seconds` of simulated time: those that
        arrive before the first message stamped at or after the window's end. The window is
        cut by the stamps, not by when this thread wakes up, because the vehicle flies on in
        the meantime (up to 0.3 s simulated on a busy machine at --speed max)."""
        types = {types} if isinstance(types, str) else set(types)
        with self.lock:
            n = self.count
            end_ms = self.time_boot_ms + sim_seconds * 1000.0
        self.wait_for(lambda m: self.time_boot_ms >= end_ms, None, timeout)
        out = []
        with self.lock:
            ms = self._since(n)
        for m in ms:
            tb = stamp_ms(m)
            if tb is not None and tb >= end_ms:
                break
            if m.get_type() in types:
                out.append(m)
        return out

    def clear_texts(self) -> None:
        with self.lock:
            self.statustexts.clear()

    # -- commands ------------------------------------------------------------------------
    def command(self, cmd: int, *params: float, timeout: float = 5.0, retries: int = 3) -> int:
        """COMMAND_LONG with up to seven params (missing ones NaN, as MAVSDK sends them);
        returns the MAV_RESULT of its COMMAND_ACK."""
        p = list(params) + [math.nan] * (7 - len(params))
        for attempt in range(retries + 1):
            with self.lock:
                n = self.count
            self.mav.command_long_send(self.target, 1, cmd, attempt, *p)
            try:
                ack = self._wait_after(n, lambda m: m.command == cmd, "COMMAND_ACK", timeout / (retries + 1))
                return ack.result
            except TimeoutError:
                continue
        raise TimeoutError(f"no COMMAND_ACK for command {cmd}")

    def command_int(self, cmd: int, frame: int, params4, x: int, y: int, z: float, timeout: float = 5.0) -> int:
        with self.lock:
            n = self.count
        p = list(params4) + [math.nan] * (4 - len(params4))
        self.mav.command_int_send(self.target, 1, frame, cmd, 0, 0, p[0], p[1], p[2], p[3], x, y, z)
        return self._wait_after(n, lambda m: m.command == cmd, "COMMAND_ACK", timeout).result

    def _wait_after(self, n: int, pred, t: str, timeout: float):
        deadline = time.monotonic() + timeout
        with self.lock:
            while True:
                for m in self._since(n):
                    if m.get_type() == t and pred(m):
                        return m
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"no {t}")
                self.lock.wait(min(left, 0.1))

    def request(self, msg_id: int, timeout: float = 5.0):
        """REQUEST_MESSAGE: the message itself (raises if refused or not sent)."""
        with self.lock:
            n = self.count
        result = self.command(512, msg_id, timeout=timeout)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise RuntimeError(f"REQUEST_MESSAGE {msg_id} refused: result {result}")
        name = mavlink.mavlink_map[msg_id].msgname
        return self._wait_after(n, lambda m: True, name, timeout)

    def set_mode(self, name: str) -> int:
        main, sub = MODES[name.upper()]
        return self.command(176, 1, main, sub)

    def arm(self) -> int:
        return self.command(400, 1)

    def disarm(self, force: bool = False) -> int:
        return self.command(400, 0, 21196 if force else 0)

    def takeoff(self, alt_m: float | None = None) -> int:
        return self.command(22, *([math.nan] * 6), alt_m if alt_m is not None else math.nan)

    def land(self) -> int:
        return self.command(21)

    def rtl(self) -> int:
        return self.command(20)

    # -- state ---------------------------------------------------------------------------
    def heartbeat(self):
        return self.latest.get("HEARTBEAT")

    @property
    def armed(self) -> bool:
        hb = self.heartbeat()
        return bool(hb and hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> str:
        hb = self.heartbeat()
        if hb is None:
            return "?"
        main, sub = (hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF
        return MODE_NAMES.get((main, sub), f"{main}.{sub}")

    def position_ned(self):
        m = self.latest.get("LOCAL_POSITION_NED")
        return None if m is None else (m.x, m.y, m.z)

    def param_type(self, name: str, timeout: float = 5.0) -> int:
        """The parameter's MAV_PARAM_TYPE, from the PARAM_VALUEs seen (read once if none was)."""
        t = self.param_types.get(name)
        if t is None:
            self.param_get(name, timeout)
            t = self.param_types[name]
        return t

    def param_set(self, name: str, value: float, timeout: float = 5.0, ptype: int | None = None):
        """Set a parameter with its own type (INT32 byte-wise, as PX4 expects; `ptype` forces
        another); returns the value the vehicle answers with."""
        ptype = self.param_type(name, timeout) if ptype is None else ptype
        with self.lock:
            n = self.count
        self.mav.param_set_send(self.target, 1, name.encode(), encode_param(value, ptype), ptype)
        return param_value(self._wait_after(n, lambda m: m.param_id == name, "PARAM_VALUE", timeout))

    def param_list(self, timeout: float = 10.0, quiet_s: float = 0.5) -> dict:
        """Every parameter, {name: value}, as MAVProxy fetches them: PARAM_REQUEST_LIST, then
        the missing indices one by one once the stream goes quiet."""
        with self.lock:
            n = self.count
        self.mav.param_request_list_send(self.target, 1)
        got: dict[int, object] = {}
        count = None
        deadline = time.monotonic() + timeout
        last_new = time.monotonic()
        while count is None or len(got) < count:
            now = time.monotonic()
            if now > deadline:
                raise TimeoutError(f"parameter list incomplete: {len(got)} of {count}")
            if count is not None and now - last_new > quiet_s:
                for i in sorted(set(range(count)) - set(got))[:10]:
                    self.mav.param_request_read_send(self.target, 1, b"", i)
                last_new = now
            with self.lock:
                new = self._since(n)
                n = self.count
                if not new:
                    self.lock.wait(0.05)
            for m in new:
                if m.get_type() == "PARAM_VALUE" and 0 <= m.param_index < 65535:
                    count = m.param_count
                    if m.param_index not in got:
                        last_new = time.monotonic()
                    got[m.param_index] = m
        return {m.param_id: param_value(m) for _, m in sorted(got.items())}

    def param_get(self, name: str, timeout: float = 5.0):
        with self.lock:
            n = self.count
        self.mav.param_request_read_send(self.target, 1, name.encode(), -1)
        return param_value(self._wait_after(n, lambda m: m.param_id == name, "PARAM_VALUE", timeout))


_INT_TYPES = {mavlink.MAV_PARAM_TYPE_INT32: "<i", mavlink.MAV_PARAM_TYPE_UINT32: "<I",
              mavlink.MAV_PARAM_TYPE_INT16: "<h", mavlink.MAV_PARAM_TYPE_UINT16: "<H",
              mavlink.MAV_PARAM_TYPE_INT8: "<b", mavlink.MAV_PARAM_TYPE_UINT8: "<B"}


def param_value(m) -> float:
    """A PARAM_VALUE's value: integer types are encoded byte-wise (PX4's way): the int's
    bytes are the float's."""
    fmt = _INT_TYPES.get(m.param_type)
    if fmt is None:
        return m.param_value
    raw = struct.pack("<f", m.param_value)
    return struct.unpack(fmt, raw[:struct.calcsize(fmt)])[0]


def encode_param(value: float, ptype: int) -> float:
    """The param_value field of a PARAM_SET: byte-wise for integer types."""
    fmt = _INT_TYPES.get(ptype)
    if fmt is None:
        return float(value)
    if value != int(value):
        raise ValueError(f"{value} is not a whole number: it cannot be sent as an integer parameter")
    raw = struct.pack(fmt, int(value)).ljust(4, b"\0")
    return struct.unpack("<f", raw)[0]
