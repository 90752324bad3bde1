"""MAVLink 2 signature checking for the GCS links: the signature is verified first, and only a
correctly signed packet may change what is stored.

pymavlink 2.4.50's `MAVLink.check_signature` records a stream's timestamp before it compares the
signature. One forged packet (any key, a timestamp far in the future, the real ground station's
link id, system and component ids) then makes every genuine packet of that stream look like a
replay, for good: the vehicle ignores its ground station and, armed, goes into GCS-loss
failsafe. So the GCS codec parses with a pymavlink endpoint that holds no key (it decodes signed
frames without judging them) and hands each frame to `SignatureChecker.accept`, which applies
the rules of the MAVLink signing spec (mavlink.io, "Message Signing") in a safe order:

1. signature = first 48 bits of sha256(secret_key + header + payload + CRC + link id +
   timestamp); a frame whose signature does not match is refused, and nothing is stored;
2. per logical stream (link id, system id, component id), a timestamp not greater than the last
   one accepted is a replay and refused;
3. a stream not seen before is accepted only if its timestamp is at most one minute (6,000,000
   units of 10 us) behind the local timestamp;
4. an accepted frame's timestamp becomes its stream's, and the local timestamp (the one the
   vehicle signs with) moves up to it if it is greater.

Everything else is as pymavlink does it: unsigned frames (MAVLink 1 included) are refused, and
with `allow_unsigned` every frame that fails the checks is let through, as pymavlink's
allow_unsigned_callback does.
"""
from __future__ import annotations

import hashlib
import hmac

IFLAG_SIGNED = 0x01              # MAVLINK_IFLAG_SIGNED
MAGIC_V2 = 0xFD
SIGNATURE_LEN = 13               # link id (1), timestamp (6), signature (6)
ONE_MINUTE = 6_000_000           # in the timestamp's units of 10 us
MAX_STREAMS = 256                # only key holders create streams; this bounds the table anyway


class SignatureChecker:
    """Judges decoded frames for one signing key. `local` is the sending endpoint's
    pymavlink signing state: its `timestamp` is the vehicle's own signing timestamp."""

    def __init__(self, key: bytes, local, allow_unsigned: bool = False):
        self.key = bytes(key)
        self.local = local
        self.allow_unsigned = allow_unsigned
        self.streams: dict[tuple[int, int, int], int] = {}
        self.counts = {"good": 0, "unsigned": 0, "bad_signature": 0, "replayed": 0, "stale": 0}

    def accept(self, m) -> bool:
        """Whether the decoded frame `m` (pymavlink message with its raw bytes) may be used."""
        why = self._check(bytes(m.get_msgbuf()), m.get_srcSystem(), m.get_srcComponent())
        self.counts[why] += 1
        return why == "good" or self.allow_unsigned

    def _check(self, frame: bytes, system: int, component: int) -> str:
        if len(frame) < 12 + SIGNATURE_LEN or frame[0] != MAGIC_V2 or not frame[2] & IFLAG_SIGNED:
            return "unsigned"
        digest = hashlib.sha256(self.key + frame[:-6]).digest()[:6]
        if not hmac.compare_digest(digest, frame[-6:]):
            return "bad_signature"                  # verified first: nothing of it is stored
        link_id = frame[-13]
        timestamp = int.from_bytes(frame[-12:-6], "little")
        stream = (link_id, system, component)
        last = self.streams.get(stream)
        if last is not None:
            if timestamp <= last:
                return "replayed"
        elif timestamp + ONE_MINUTE < self.local.timestamp:
            return "stale"
        elif len(self.streams) >= MAX_STREAMS:
            del self.streams[min(self.streams, key=self.streams.__getitem__)]
        self.streams[stream] = timestamp
        if timestamp > self.local.timestamp:
            self.local.timestamp = timestamp
        return "good"
