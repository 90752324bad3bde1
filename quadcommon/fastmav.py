"""A fast MAVLink 2 codec for a chosen few messages (the sim link's), derived from pymavlink.

Why: pymavlink's generic path (a message object per frame, `MAVLink.parse_buffer` walking its
buffer in Python) costs about 3 us to pack and 7 us to parse one frame here, half of a lockstep
step. The fast path packs and unpacks a frame in well under 1 us each with one `struct` call.

Nothing in it is typed by hand but the MAVLink 2 framing, which is the same for every message
(10-byte header, payload, CRC-16/MCRF4XX over header and payload and the message's CRC extra).
Everything per message comes from its pymavlink class in `pymavlink.dialects.v20.common`: `id`,
`crc_extra`, the payload layout (`unpacker`), `orders` and `lengths` (constructor order <-> wire
order, arrays) and `fieldnames` (the names of the decoded fields). So the tables follow
pymavlink when it changes, and tests/test_fastmav.py checks them frame for frame against it.

- `FastEncoder(src_system, src_component, msg_ids).encode(msg_id, values)`: one frame's bytes.
  `values` are in pymavlink's constructor order (arrays as sequences), all fields including
  extensions. The encoder keeps its own sequence number, one per frame modulo 256 (pymavlink
  advances it only in `MAVLink.send`, never in `pack`). Trailing zero bytes of the payload are
  stripped as MAVLink 2 allows (at least one byte stays), exactly as pymavlink does. An id with
  no fast entry is packed by pymavlink itself, with the same sequence counter. Frames are never
  signed: a signing link uses pymavlink.
- `FastDecoder(msg_ids).decode(datagram)`: every frame of one datagram, in order. A well-formed
  unsigned MAVLink 2 frame of a fast message with a good CRC becomes a `Frame` whose `fields` is
  a named tuple with pymavlink's field names (arrays as tuples). Everything else goes to
  pymavlink's own parser and comes back as what it returns: messages (signed frames, other ids,
  MAVLink 1), `MAVLink_bad_data` (bad CRC, bad flags, bad prefix), `MAVLink_unknown`; plus a
  `Truncated` for the bytes of an incomplete frame at the end, which pymavlink would keep
  buffered for more. It never raises on bad bytes.

Messages with `char[]` fields are refused (ValueError): pymavlink's constructors turn those into
`str`, which a struct layout cannot reproduce, and the sim link has none.
"""
from __future__ import annotations

import struct
from collections import namedtuple
from dataclasses import dataclass
from functools import cache, partial
from operator import itemgetter
from typing import Callable, Iterable, NamedTuple, Sequence

from pymavlink.dialects.v20 import common as mavlink
from pymavlink.generator import mavcrc


def _crc16_function() -> Callable[..., int]:
    """pymavlink's CRC-16/MCRF4XX as `crc16(data, crc=0xFFFF) -> crc`: fastcrc's, which pymavlink
    uses when it is installed, else pymavlink's own pure-Python one. Measured on a 75-byte frame
    (HIL_SENSOR), CRC extra included: fastcrc called directly on one bytes object 0.17 us (two
    chained calls or a memoryview are no faster); pymavlink's x25crc object around it 0.8 us;
    the pure-Python one 12 us."""
    if mavcrc.mcrf4xx is not None:
        return mavcrc.mcrf4xx

    def crc16(data, crc: int = 0xFFFF) -> int:
        acc = mavcrc.x25crc_slow()
        acc.crc = crc
        acc.accumulate(data)
        return acc.crc
    return crc16


crc16 = _crc16_function()

# MAVLink 2 framing, the same for every message (pymavlink's names for its constants).
_MARKER = mavlink.PROTOCOL_MARKER_V2
_HEADER_LEN = mavlink.HEADER_LEN_V2
_SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
_CRC_LEN = 2
_MIN_FRAME = _HEADER_LEN + _CRC_LEN            # an empty payload
# marker, payload length, incompat flags, compat flags, seq, system, component, message id
# (24 bits: low 16, high 8), as pymavlink's MAVLink_header.pack lays it out
_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")
_new_tuple = tuple.__new__                     # fills a named tuple without its Python __new__


@dataclass(frozen=True, slots=True)
class MessageSpec:
    """What the fast path needs of one message, all taken from its pymavlink class."""
    msg_id: int
    name: str                                  # e.g. "HIL_SENSOR"
    fields: type                               # named tuple of pymavlink's fieldnames (constructor order)
    layout: struct.Struct                      # the full payload (pymavlink's `unpacker`)
    size: int                                  # full payload length, bytes
    crc_extra: bytes                           # one byte, appended to the CRC input
    zeros: bytes                               # `size` zero bytes, to pad a truncated payload
    pack: Callable[[Sequence], bytes]          # constructor-order values -> full payload
    to_fields: Callable[[tuple], tuple]        # unpacked payload -> `fields`


@cache
def message_spec(cls: type) -> MessageSpec:
    """The fast-path table entry of a pymavlink message class (e.g. MAVLink_hil_sensor_message)."""
    if "char" in cls.fieldtypes:
        raise ValueError(f"{cls.msgname} has char[] fields, which the fast path does not take")
    layout = cls.unpacker
    n = len(cls.fieldnames)
    # pymavlink's tables: the payload holds the fields in wire order (largest types first,
    # extensions last); constructor field i is at wire position orders[i], and wire field w
    # spans lengths[w] consecutive struct items (an array's length, else 1).
    first_item = [sum(cls.lengths[:w]) for w in range(n)]
    is_array = [cls.array_lengths[w] > 0 for w in range(n)]
    if sum(cls.lengths) != len(layout.unpack(bytes(layout.size))):
        raise ValueError(f"{cls.msgname}: pymavlink's lengths do not match its layout")

    # Decoding: one itemgetter picks each constructor field out of the unpacked tuple, arrays
    # as slices (a tuple each).
    keys = []
    for i in range(n):
        w, start = cls.orders[i], first_item[cls.orders[i]]
        keys.append(slice(start, start + cls.lengths[w]) if is_array[w] else start)
    fields = namedtuple(cls.msgname, cls.fieldnames)
    if keys == list(range(n)):
        to_fields = partial(_new_tuple, fields)            # wire order is constructor order
    else:
        pick = itemgetter(*keys) if n > 1 else (lambda t, k=keys[0]: (t[k],))
        to_fields = lambda t: _new_tuple(fields, pick(t))  # noqa: E731

    # Encoding: constructor-order values -> flat wire-order struct items.
    by_wire = [cls.orders.index(w) for w in range(n)]      # constructor index of wire field w
    pack = layout.pack
    if any(is_array):
        # The wire layout as runs of scalars and whole arrays, each taken out of the values by
        # one C-level itemgetter: 3 steps for HIL_STATE_QUATERNION, 0.4 us less than a loop
        # over its 16 fields.
        runs: list[tuple[bool, list[int]]] = []            # (an array?, constructor indices)
        for w in range(n):
            if is_array[w] or not runs or runs[-1][0]:
                runs.append((is_array[w], []))
            runs[-1][1].append(by_wire[w])
        takes = [itemgetter(index[0]) if array                        # the array itself
                 else itemgetter(*index) if len(index) > 1            # a tuple of scalars
                 else itemgetter(slice(index[0], index[0] + 1))       # one scalar, as a 1-tuple
                 for array, index in runs]

        def pack_values(values: Sequence) -> bytes:
            items = []
            for take in takes:
                items += take(values)          # a wrong array length fails in struct, as it should
            return pack(*items)
    elif by_wire == list(range(n)):
        def pack_values(values: Sequence) -> bytes:
            return pack(*values)
    else:                                      # (n > 1: one field is always in order)
        reorder = itemgetter(*by_wire)

        def pack_values(values: Sequence) -> bytes:
            return pack(*reorder(values))

    return MessageSpec(cls.id, cls.msgname, fields, layout, layout.size, bytes((cls.crc_extra,)),
                       bytes(layout.size), pack_values, to_fields)


def _specs(msg_ids: Iterable[int]) -> dict[int, MessageSpec]:
    return {mid: message_spec(mavlink.mavlink_map[mid]) for mid in msg_ids}


class FastEncoder:
    """Packs unsigned MAVLink 2 frames from one (system, component), with its own sequence."""

    def __init__(self, src_system: int, src_component: int, msg_ids: Iterable[int]):
        self.seq = 0                           # the next frame's sequence number
        self.src_system = src_system
        self.src_component = src_component
        self._specs = _specs(msg_ids)
        self._mav = mavlink.MAVLink(None, src_system, src_component)   # for ids with no fast entry

    def encode(self, msg_id: int, values: Sequence) -> bytes:
        """One frame. `values`: every field in pymavlink's constructor order (a decoded
        `Frame.fields` will do). Raises what pymavlink's pack raises on values out of range."""
        spec = self._specs.get(msg_id)
        if spec is None:
            return self._encode_slow(msg_id, values)
        payload = spec.pack(values).rstrip(b"\0") or b"\0"
        seq = self.seq
        frame = _HEADER.pack(_MARKER, len(payload), 0, 0, seq, self.src_system, self.src_component,
                             msg_id & 0xFFFF, msg_id >> 16) + payload
        self.seq = (seq + 1) & 0xFF
        return frame + _CRC.pack(crc16(frame[1:] + spec.crc_extra))

    def _encode_slow(self, msg_id: int, values: Sequence) -> bytes:
        mav = self._mav
        mav.seq = self.seq
        frame = mavlink.mavlink_map[msg_id](*values).pack(mav)
        self.seq = (self.seq + 1) & 0xFF
        return frame


class Frame(NamedTuple):
    """One decoded frame. `fields` is the fast path's named tuple or, from `frame_of`, a
    pymavlink message: both have pymavlink's field names as attributes."""
    msg_id: int
    system_id: int
    component_id: int
    seq: int
    fields: tuple


class Truncated(NamedTuple):
    """The start of a frame that the datagram ends before completing."""
    data: bytes


def frame_of(msg) -> Frame:
    """A pymavlink message (not BAD_DATA) in the same shape as a fast-path `Frame`."""
    return Frame(msg.get_msgId(), msg.get_srcSystem(), msg.get_srcComponent(), msg.get_seq(), msg)


class FastDecoder:
    """Decodes whole datagrams: the fast path for `msg_ids`, pymavlink for everything else.

    `mav` is the pymavlink endpoint of the fallback (a new one by default; it is switched to
    robust parsing). When a signing key is set on it, every frame goes to pymavlink, which
    checks the signatures.
    """

    def __init__(self, msg_ids: Iterable[int], mav: mavlink.MAVLink | None = None):
        self._specs = _specs(msg_ids)
        self.mav = mav if mav is not None else mavlink.MAVLink(None)
        self.mav.robust_parsing = True         # bad bytes become MAVLink_bad_data, not exceptions

    def decode(self, datagram) -> list:
        """`Frame`s, pymavlink messages and a final `Truncated`, in datagram order."""
        data = datagram if type(datagram) is bytes else bytes(datagram)
        if self.mav.signing.secret_key is not None:
            return self._slow(data)
        out = []
        specs = self._specs
        i, n = 0, len(data)
        while i < n:
            if data[i] != _MARKER or n - i < _MIN_FRAME:
                out += self._slow(data[i:])    # MAVLink 1, garbage, or a short tail
                break
            _, plen, flags, _, seq, sysid, compid, id_low, id_high = _HEADER.unpack_from(data, i)
            end = i + _MIN_FRAME + plen + (_SIGNATURE_LEN if flags & _SIGNED else 0)
            if end > n:
                out += self._slow(data[i:])
                break
            spec = None if flags else specs.get(id_low | id_high << 16)
            # A payload longer than pymavlink's layout (a newer dialect's extensions) is rare
            # enough to leave to pymavlink, which drops the extra bytes.
            if spec is not None and plen <= spec.size:
                p = i + _HEADER_LEN
                c = p + plen
                if crc16(data[i + 1:c] + spec.crc_extra) == data[c] | data[c + 1] << 8:
                    if plen == spec.size:
                        items = spec.layout.unpack_from(data, p)
                    else:                      # MAVLink 2 dropped trailing zeros: put them back
                        items = spec.layout.unpack(data[p:c] + spec.zeros[plen:])
                    out.append(_new_tuple(Frame, (spec.msg_id, sysid, compid, seq, spec.to_fields(items))))
                    i = end
                    continue
            out += self._slow(data[i:end])     # signed, unknown id, bad CRC, ...: pymavlink's verdict
            i = end
        return out

    def _slow(self, data: bytes) -> list:
        """pymavlink's parse of `data` from a clean parser state, which it is left in again."""
        mav = self.mav
        _reset(mav)
        try:
            out = mav.parse_buffer(data) or []
            if mav.buf_len():
                out.append(Truncated(bytes(mav.buf[mav.buf_index:])))
        except Exception as exc:               # pymavlink has more failure modes than it documents
            out = [mavlink.MAVLink_bad_data(data, f"{type(exc).__name__}: {exc}")]
        _reset(mav)
        return out


def _reset(mav: mavlink.MAVLink) -> None:
    """Forget any partial frame: a datagram is complete in itself."""
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = mavlink.HEADER_LEN_V1 + 2
    mav.have_prefix_error = False
