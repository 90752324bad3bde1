"""The plant's ground truth, as an observer receives it (`python -m sitl --truth-out`, or
`scripts/sitl-up --truth-port`): HIL_STATE_QUATERNION + LOCAL_POSITION_NED from the plant's
component (51), in simulated time. Logs, metrics and tests use it to measure the vehicle
against the truth; the flight controller never reads it.

    truth = TruthListener()              # binds a free port; give truth.port to the plant
    truth.latest.pos_ned_m, truth.at(t_s)

A world of several vehicles sends every vehicle's truth from the vehicle's system id (instance i
is system i + 1), with its distance to the nearest other vehicle (NAMED_VALUE_FLOAT "min_dist")
and collision reports (STATUSTEXT): `truth.track(system)` is one vehicle's, and `latest`, `at`
and `between` take the system (default 1, vehicle 0). Positions are in each vehicle's own local
frame, about its own home.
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


class Track:
    """One vehicle's truth samples, in time order, and its distances to the nearest other one."""

    def __init__(self):
        self.samples: list[TruthSample] = []
        self.t: list[float] = []
        self.min_dist: list[tuple[float, float]] = []     # (t_s, m)
        self.texts: list[tuple[float, str]] = []           # (t_s of the last sample, STATUSTEXT)


class TruthListener:
    def __init__(self, port: int = 0, keep: int = 1_000_000):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # 4 MiB, as the ground station's (the kernel may cap it at net.core.rmem_max): the
        # default ~200 kB holds only about a quarter second of truth at --speed max
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.2)
        self.port = self.sock.getsockname()[1]
        self.tracks: dict[int, Track] = {}
        self._keep = keep
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._mav = mavlink.MAVLink(None)
        self._mav.robust_parsing = True
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @property
    def samples(self) -> list[TruthSample]:
        """Vehicle 0's (system 1's) samples."""
        return self.track(1).samples

    def track(self, system: int = 1) -> Track:
        with self._lock:
            return self.tracks.setdefault(system, Track())

    def systems(self) -> list[int]:
        with self._lock:
            return sorted(self.tracks)

    def _run(self) -> None:
        quat = {}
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
                sysid = m.get_srcSystem()
                if t == "HIL_STATE_QUATERNION":
                    quat[sysid] = m
                elif t == "LOCAL_POSITION_NED" and sysid in quat:
                    q = quat.pop(sysid)
                    s = TruthSample(q.time_usec * 1e-6, (m.x, m.y, m.z), (m.vx, m.vy, m.vz),
                                    tuple(q.attitude_quaternion), (q.rollspeed, q.pitchspeed, q.yawspeed))
                    with self._lock:
                        tr = self.tracks.setdefault(sysid, Track())
                        if len(tr.samples) < self._keep:
                            tr.samples.append(s)
                            tr.t.append(s.t_s)
                elif t == "NAMED_VALUE_FLOAT" and m.name == "min_dist":
                    with self._lock:
                        tr = self.tracks.setdefault(sysid, Track())
                        if len(tr.min_dist) < self._keep:
                            tr.min_dist.append((m.time_boot_ms / 1000.0, m.value))
                elif t == "STATUSTEXT":
                    with self._lock:
                        tr = self.tracks.setdefault(sysid, Track())
                        tr.texts.append((tr.t[-1] if tr.t else 0.0, m.text))

    @property
    def latest(self) -> TruthSample | None:
        return self.latest_of(1)

    def latest_of(self, system: int) -> TruthSample | None:
        with self._lock:
            tr = self.tracks.get(system)
            return tr.samples[-1] if tr and tr.samples else None

    def at(self, t_s: float, system: int = 1) -> TruthSample | None:
        """The sample nearest in time to t_s (simulated seconds)."""
        with self._lock:
            tr = self.tracks.get(system)
            if not tr or not tr.t:
                return None
            i = bisect.bisect_left(tr.t, t_s)
            cands = [k for k in (i - 1, i) if 0 <= k < len(tr.t)]
            return tr.samples[min(cands, key=lambda k: abs(tr.t[k] - t_s))]

    def between(self, t0: float, t1: float, system: int = 1) -> list[TruthSample]:
        with self._lock:
            tr = self.tracks.get(system)
            if not tr:
                return []
            i, j = bisect.bisect_left(tr.t, t0), bisect.bisect_right(tr.t, t1)
            return list(tr.samples[i:j])

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()
