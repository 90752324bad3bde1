"""Sequence numbers (and signatures) per destination on frames encoded once.

Telemetry is encoded once per tick for every link (gcs.py), with sequence number 0. Each
destination of each link then gets the frames with its own consecutive sequence numbers, as a
real autopilot keeps one counter per channel: the frame's seq byte is patched and its CRC,
which covers the header, recomputed (about 1 us a frame, against about 10 us for pymavlink
to pack one). With signing on, each frame is signed here, after its seq is set.

Frames are MAVLink 2 (the GCS links never send MAVLink 1); `data` may hold several.
"""
from __future__ import annotations

import hashlib
import struct

from flightstack.mavlink.codec import mavlink

try:                                          # pymavlink's own accelerator, when installed
    from fastcrc.crc16 import mcrf4xx as _crc16
except ImportError:                           # pragma: no cover - the fallback pymavlink uses too
    def _crc16(data: bytes) -> int:
        return mavlink.x25crc(data).crc

_CRC_EXTRA = {msg_id: cls.crc_extra for msg_id, cls in mavlink.mavlink_map.items()}
_MARKER = 0xFD
_HEADER_LEN = 10
_SIGNED = 0x01                                # incompat flag: a 13-byte signature follows
_SIG_LEN = 13
_CRC = struct.Struct("<H")


class Signer:
    """MAVLink 2 signing of outgoing frames: one key, one link id, a timestamp (10 us units
    since 2015-01-01) that grows by one per frame so that no two frames share one."""

    def __init__(self, key: bytes, timestamp: int, link_id: int = 0):
        self.key = key
        self.timestamp = timestamp
        self.link_id = link_id

    def sign(self, frame: bytearray) -> None:
        """Append the signature block to an unsigned frame whose SIGNED flag is already set."""
        self.timestamp += 1
        tail = bytes([self.link_id]) + self.timestamp.to_bytes(6, "little")
        frame += tail + hashlib.sha256(self.key + bytes(frame) + tail).digest()[:6]


def restamp(data: bytes, seq: int, signer: Signer | None = None) -> tuple[bytes, int]:
    """`data` (one or more MAVLink 2 frames) with sequence numbers seq, seq + 1, ... (mod 256)
    and their CRCs recomputed; signed when a signer is given. Returns (frames, next seq)."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        if data[i] != _MARKER:
            raise ValueError(f"not a MAVLink 2 frame at byte {i}")
        plen, flags = data[i + 1], data[i + 2]
        end = i + _HEADER_LEN + plen
        frame = bytearray(data[i:end])
        frame[4] = seq
        msg_id = frame[7] | (frame[8] << 8) | (frame[9] << 16)
        if signer is not None:
            frame[2] = flags | _SIGNED
        else:
            frame[2] = flags & ~_SIGNED
        crc = _crc16(bytes(frame[1:]) + bytes((_CRC_EXTRA[msg_id],)))
        frame += _CRC.pack(crc)
        if signer is not None:
            signer.sign(frame)
        out += frame
        seq = (seq + 1) & 0xFF
        i = end + 2 + (_SIG_LEN if flags & _SIGNED else 0)
    return bytes(out), seq


def split(data: bytes) -> list[bytes]:
    """The frames of `data` (MAVLink 2), one bytes object each."""
    out = []
    i, n = 0, len(data)
    while i < n:
        end = i + _HEADER_LEN + data[i + 1] + 2 + (_SIG_LEN if data[i + 2] & _SIGNED else 0)
        out.append(data[i:end])
        i = end
    return out
