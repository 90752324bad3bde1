"""Onboard flight logs: one telemetry log (.tlog) per armed flight, kept in a folder and served
over the MAVLink log protocol (mavlink/logproto.py). Process-edge file I/O.

A log holds what the vehicle sent from arming to disarming, at the log's own stream rates
(mavlink/gcs.py's recorder): every frame prefixed by its time as 8 big-endian bytes of
microseconds since the Unix epoch, the format pymavlink, MAVExplorer and QGroundControl read.
That time is simulated time on the wall-clock date the process started, so a flight's log has
the same content at any --speed. The folder is bounded: at most MAX_LOGS logs (the oldest are
removed), each at most MAX_LOG_BYTES (recording stops there, and says so).
"""
from __future__ import annotations

import os
import re
import struct
from dataclasses import dataclass
from pathlib import Path

MAX_LOGS = 20
MAX_LOG_BYTES = 64 << 20
_NAME = re.compile(r"^flight-(\d{4,})\.tlog$")
_STAMP = struct.Struct(">Q")


def default_folder() -> Path:
    """Where logs go unless --log-dir says otherwise: the user's data folder (XDG)."""
    base = os.environ.get("XDG_DATA_HOME") or os.path.join(os.path.expanduser("~"), ".local", "share")
    return Path(base) / "smc-ladrc-sitl" / "log"


@dataclass(frozen=True)
class LogEntry:
    id: int                  # the log protocol's id: its place in the list, oldest first
    path: Path
    size: int                # bytes
    time_utc: int            # s since the epoch when it began (0 if unknown)


class FlightLogs:
    """The log folder: list, read, erase, and the one log being recorded."""

    def __init__(self, folder: str | Path, max_logs: int = MAX_LOGS, max_bytes: int = MAX_LOG_BYTES):
        self.folder = Path(folder)
        self.max_logs = max_logs
        self.max_bytes = max_bytes
        self.folder.mkdir(parents=True, exist_ok=True)
        self._file = None
        self._path: Path | None = None
        self._size = 0
        self.full = False                   # the current log reached max_bytes
        self._starts: dict[Path, int] = {}  # time_utc of logs this process wrote

    # -- the folder ----------------------------------------------------------------------
    def _files(self) -> list[Path]:
        found = []
        for p in self.folder.iterdir():
            m = _NAME.match(p.name)
            if m and p.is_file():
                found.append((int(m.group(1)), p))
        return [p for _, p in sorted(found)]

    def entries(self) -> list[LogEntry]:
        out = []
        for i, p in enumerate(self._files()):
            size = self._size if p == self._path else p.stat().st_size
            out.append(LogEntry(i, p, size, self._starts.get(p, self._first_time(p))))
        return out

    @staticmethod
    def _first_time(p: Path) -> int:
        try:
            with p.open("rb") as f:
                head = f.read(8)
            return _STAMP.unpack(head)[0] // 1_000_000 if len(head) == 8 else 0
        except OSError:
            return 0

    def read(self, entry: LogEntry, ofs: int, count: int) -> bytes:
        if entry.path == self._path and self._file is not None:
            self._file.flush()
        with entry.path.open("rb") as f:
            f.seek(ofs)
            return f.read(count)

    def erase(self) -> None:
        """Every log but the one being recorded."""
        for p in self._files():
            if p != self._path:
                p.unlink(missing_ok=True)
                self._starts.pop(p, None)

    # -- recording -----------------------------------------------------------------------
    @property
    def recording(self) -> bool:
        return self._file is not None

    def start(self, time_utc: int) -> Path:
        files = self._files()
        last = int(_NAME.match(files[-1].name).group(1)) if files else 0
        for p in files[:max(0, len(files) + 1 - self.max_logs)]:
            p.unlink(missing_ok=True)
        self._path = self.folder / f"flight-{last + 1:04d}.tlog"
        self._file = self._path.open("wb")
        self._size = 0
        self.full = False
        self._starts[self._path] = time_utc
        return self._path

    def write(self, time_us: int, frames: list[bytes]) -> bool:
        """Append frames, each stamped with time_us (since the epoch); False once the log is full."""
        if self._file is None or self.full:
            return False
        stamp = _STAMP.pack(time_us)
        data = b"".join(stamp + f for f in frames)
        if self._size + len(data) > self.max_bytes:
            self.full = True
            return False
        self._file.write(data)
        self._size += len(data)
        return True

    def stop(self) -> None:
        if self._file is not None:
            self._file.close()
        self._file = None
        self._path = None

    def close(self) -> None:
        self.stop()
