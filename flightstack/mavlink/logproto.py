"""The MAVLink log protocol over the onboard flight logs (flightstack/flightlog.py), and the
recorder that writes them.

LOG_REQUEST_LIST -> one LOG_ENTRY per log (id = place in the list, oldest first; with no logs,
one LOG_ENTRY with num_logs = 0, as the spec says); LOG_REQUEST_DATA -> LOG_DATA packets of 90
bytes from the offset asked for (count 0xFFFFFFFF: to the end; a LOG_DATA with count 0 at or
past the end); LOG_REQUEST_END stops a transfer; LOG_ERASE removes every log but the one being
recorded. Like a parameter list, answers go out a burst per poll so a client's buffer never
overflows (at most RATE_HZ messages per wall second), and a new request from the same link
replaces the one in progress.

The recorder is the log's "link": it has stream rates and a schedule like a GCS link (gcs.py
drives it the same way), stamps its own sequence numbers, and records from arming to disarming.
"""
from __future__ import annotations

from flightstack.flightlog import FlightLogs
from flightstack.mavlink.codec import mavlink
from flightstack.mavlink.framing import restamp, split
from flightstack.mavlink.telemetry import DEFAULT_RATES

M = mavlink
CHUNK = 90                      # LOG_DATA.data
BURST = 8                       # LOG_DATA or LOG_ENTRY messages per poll and transfer, at most
RATE_HZ = 1000.0               # ... and per wall second (90 kB/s): a client's UDP buffer keeps up
TO_END = 0xFFFFFFFF
# what a flight reviewer needs, faster than a ground station's defaults
LOG_RATES = dict(DEFAULT_RATES, ATTITUDE=50.0, LOCAL_POSITION_NED=50.0, POSITION_TARGET_LOCAL_NED=50.0,
                 GLOBAL_POSITION_INT=10.0, SERVO_OUTPUT_RAW=10.0, DEBUG_VECT=10.0)


class LogRecorder:
    """A stream sink with a GCS link's schedule attributes (rates, next_due, next_any)."""

    def __init__(self, logs: FlightLogs, clock_us):
        """`clock_us()` is the log's time now: microseconds since the epoch."""
        self.logs = logs
        self.clock_us = clock_us
        self.rates = dict(LOG_RATES)
        self.next_due: dict = {}
        self.next_any = float("inf")            # nothing is due while not recording
        self.last_heartbeat_sent = 0.0
        self.seq = 0

    @property
    def recording(self) -> bool:
        return self.logs.recording

    def start(self) -> None:
        now = self.clock_us()
        self.logs.start(now // 1_000_000)
        self.rates = dict(LOG_RATES)
        self.next_due.clear()
        self.next_any = 0.0
        self.seq = 0

    def stop(self) -> None:
        self.logs.stop()
        self.next_any = float("inf")

    def send(self, data: bytes, now: float) -> None:
        if not self.logs.recording:
            return
        data, self.seq = restamp(data, self.seq)
        if not self.logs.write(self.clock_us(), split(data)) and self.logs.full:
            self.rates = {}                     # full: no more streams until the next flight


class LogProtocol:
    def __init__(self, logs: FlightLogs | None):
        self.logs = logs
        self.transfers: dict = {}               # link -> [kind, addr, state]
        self._last = None                       # wall time of the last poll that sent
        self._allowance = float(BURST)

    @property
    def busy(self) -> bool:
        return bool(self.transfers)

    def request_list(self, link, addr, start: int, end: int) -> None:
        entries = self.logs.entries() if self.logs is not None else []
        if not entries:
            self.transfers[id(link)] = [link, addr, [M.MAVLink_log_entry_message(0, 0, 0, 0, 0)]]
            return
        last = len(entries) - 1
        lo, hi = max(0, start), min(last, end)
        msgs = [M.MAVLink_log_entry_message(e.id, len(entries), last, e.time_utc, e.size)
                for e in entries[lo:hi + 1]]
        self.transfers[id(link)] = [link, addr, msgs]

    def request_data(self, link, addr, log_id: int, ofs: int, count: int) -> None:
        entries = self.logs.entries() if self.logs is not None else []
        if not 0 <= log_id < len(entries):
            self.transfers.pop(id(link), None)
            return
        entry = entries[log_id]
        end = entry.size if count == TO_END else min(entry.size, ofs + count)
        self.transfers[id(link)] = [link, addr, (entry, ofs, end)]

    def request_end(self, link) -> None:
        self.transfers.pop(id(link), None)

    def erase(self) -> None:
        if self.logs is not None:
            self.logs.erase()
        self.transfers.clear()

    def pending(self, now: float | None = None):
        """(link, addr, messages) to send this poll (`now`: wall time, for the rate limit;
        None sends a burst)."""
        out = []
        if now is not None:
            if self._last is not None:
                self._allowance = min(float(BURST), self._allowance + (now - self._last) * RATE_HZ)
            self._last = now
            if self._allowance < BURST:
                return out
            self._allowance -= BURST
        for key, t in list(self.transfers.items()):
            link, addr, state = t
            if isinstance(state, list):                     # LOG_ENTRYs
                out.append((link, addr, state[:BURST]))
                del state[:BURST]
                if not state:
                    del self.transfers[key]
                continue
            entry, ofs, end = state
            msgs = []
            if ofs >= end:                                  # nothing (more) to send: say so
                msgs.append(M.MAVLink_log_data_message(entry.id, ofs, 0, [0] * CHUNK))
                del self.transfers[key]
            else:
                data = self.logs.read(entry, ofs, min(end - ofs, CHUNK * BURST))
                if not data:
                    del self.transfers[key]
                for i in range(0, len(data), CHUNK):
                    part = data[i:i + CHUNK]
                    msgs.append(M.MAVLink_log_data_message(entry.id, ofs + i, len(part),
                                                           list(part.ljust(CHUNK, b"\0"))))
                ofs += len(data)
                if ofs >= end and key in self.transfers:
                    del self.transfers[key]
                elif key in self.transfers:
                    t[2] = (entry, ofs, end)
            out.append((link, addr, msgs))
        return out
