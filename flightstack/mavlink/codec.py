"""pymavlink set-up (MAVLink 2, common dialect) and datagram decoding.

Each UDP datagram is parsed on its own: whatever it holds (several frames, garbage, a truncated
frame) is decoded, bad bytes are counted, and nothing carries over into the next datagram.
"""
from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from flightstack.mavlink.signing import SignatureChecker  # noqa: E402

SYSTEM_ID = 1                   # the default; the process's own (--system-id, --instance) is passed where needed
AUTOPILOT_COMPONENT = 1


class Codec:
    """One MAVLink endpoint (sequence numbers, optional signing) for encoding and decoding."""

    def __init__(self, system: int = SYSTEM_ID, component: int = AUTOPILOT_COMPONENT):
        self.mav = mavlink.MAVLink(None, srcSystem=system, srcComponent=component)
        self.mav.robust_parsing = True
        self._rx = self.mav              # the parsing endpoint (one without a key when signing)
        self.signatures: SignatureChecker | None = None
        self.bad_frames = 0
        self.refused_signature = 0       # frames refused by signing (unsigned, forged, replayed)

    def encode(self, msg) -> bytes:
        return msg.pack(self.mav)

    def decode(self, data: bytes) -> list:
        """Valid messages in one datagram (bad frames counted, partial frames dropped)."""
        mav = self._rx
        try:
            msgs = mav.parse_buffer(data) or []
        except Exception:   # pymavlink raises plain exceptions on some malformed headers
            msgs = []
            self.bad_frames += 1
        # A datagram is a whole unit: drop any partial frame left in pymavlink's buffer.
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        out = []
        check = self.signatures
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.bad_frames += 1
            elif check is not None and not check.accept(m):
                self.refused_signature += 1
            else:
                out.append(m)
        return out

    def set_signing(self, key: bytes | None, allow_unsigned: bool = False) -> None:
        """MAVLink 2 signing: sign what we send; refuse unsigned or badly signed input."""
        s = self.mav.signing
        s.secret_key = key
        s.sign_outgoing = key is not None
        s.allow_unsigned_callback = (lambda mav, msg_id: True) if allow_unsigned else None
        if key is not None:
            import time
            # signing timestamps are 10 us units since 2015-01-01
            s.timestamp = int((time.time() - 1420070400) * 1e5)
            # Frames are judged by SignatureChecker, which verifies before it stores anything;
            # pymavlink's own check does not (flightstack/mavlink/signing.py). The parser holds no
            # key, so it decodes signed frames without judging them.
            self._rx = mavlink.MAVLink(None, srcSystem=self.mav.srcSystem, srcComponent=self.mav.srcComponent)
            self._rx.robust_parsing = True
            self.signatures = SignatureChecker(key, s, allow_unsigned)
        else:
            self._rx = self.mav
            self.signatures = None
