"""The plant's ground truth, as an observer receives it (`python -m sitl --truth-out`, or
`scripts/sitl-up --truth-port`): HIL_STATE_QUATERNION + LOCAL_POSITION_NED from the plant's
component (51), in simulated time. Logs, metrics and tests use it to measure the vehicle
against the truth; the flight controller never reads it.

    truth = TruthListener()              # binds a free port; give truth.port to the plant
    truth.latest.pos_ned_m, truth.at(t_s)
"""
from __future__ import annotations

import bisect
import os
import socket
import threading
from typing import NamedTuple

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

PLANT_COMPONENT = 51


class TruthSample(NamedTuple):
    t_s: float                                    # simulated time
    pos_ned_m: tuple[float, float, float]         # from home
    vel_ned_m_s: tuple[float, float, float]
    quat_ned_frd: tuple[float, float, float, float]
    rates_frd_rad_s: tuple[float, float, float]


class TruthListener:
    def __init__(self, port: int = 0, keep: int = 1_000_000):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.samples: list[TruthSample] = []
        self._t: list[float] = []
        self._keep = keep
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        quat = None
        while not self._stop.is_set():
            try:
                data, _ = self.sock.recvfrom(65535)
            except OSError:
                continue
            mav = self._mav
            try:
                msgs = mav.parse_buffer(data) or []
            except Exception:
                msgs = []
            mav.buf, mav.buf_index = bytearray(), 0
            for m in msgs:
                if m.get_srcComponent() != PLANT_COMPONENT:
                    continue
                t = m.get_type()
                if t == "HIL_STATE_QUATERNION":
                    quat = m
                elif t == "LOCAL_POSITION_NED" and quat is not None:
                    s = TruthSample(quat.time_usec * 1e-6, (m.x, m.y, m.z), (m.vx, m.vy, m.vz),
                                    tuple(quat.attitude_quaternion), (quat.rollspeed, quat.pitchspeed, quat.yawspeed))
                    with self._lock:
                        if len(self.samples) < self._keep:
                            self.samples.append(s)
                            self._t.append(s.t_s)
                    quat = None

    @property
    def latest(self) -> TruthSample | None:
        with self._lock:
            return self.samples[-1] if self.samples else None

    def at(self, t_s: float) -> TruthSample | None:
        """The sample nearest in time to t_s (simulated seconds)."""
        with self._lock:
            if not self._t:
                return None
            i = bisect.bisect_left(self._t, t_s)
            cands = [k for k in (i - 1, i) if 0 <= k < len(self._t)]
            return self.samples[min(cands, key=lambda k: abs(self._t[k] - t_s))]

    def between(self, t0: float, t1: float) -> list[TruthSample]:
        with self._lock:
            i, j = bisect.bisect_left(self._t, t0), bisect.bisect_right(self._t, t1)
            return list(self.samples[i:j])

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()
