"""quadcommon.fastmav against pymavlink, frame for frame: the fast encoder must give the bytes
pymavlink's pack gives, the fast decoder the values pymavlink's parser gives, and everything the
fast path does not take must get exactly pymavlink's verdict."""
import math
import random
import struct

import pytest
from pymavlink.dialects.v20 import common as mavlink
from pymavlink.generator import mavcrc

from quadcommon import fastmav
from quadcommon.fastmav import FastDecoder, FastEncoder, Frame, Truncated, frame_of, message_spec

SIM_LINK = [mavlink.MAVLINK_MSG_ID_HIL_SENSOR, mavlink.MAVLINK_MSG_ID_HIL_GPS,
            mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS, mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_HEARTBEAT,
            mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_COMMAND_ACK]
NAMES = {mid: mavlink.mavlink_map[mid].msgname for mid in SIM_LINK}
PER_TYPE = 2000                         # random messages of each sim-link type, per test

INT_RANGES = {"int8_t": (-2 ** 7, 2 ** 7 - 1), "uint8_t": (0, 2 ** 8 - 1),
              "int16_t": (-2 ** 15, 2 ** 15 - 1), "uint16_t": (0, 2 ** 16 - 1),
              "int32_t": (-2 ** 31, 2 ** 31 - 1), "uint32_t": (0, 2 ** 32 - 1),
              "int64_t": (-2 ** 63, 2 ** 63 - 1), "uint64_t": (0, 2 ** 64 - 1)}
FLT_MAX = struct.unpack("<f", b"\xff\xff\x7f\x7f")[0]
SPECIAL_FLOATS = [0.0, -0.0, math.nan, -math.nan, math.inf, -math.inf, 1.0, -1.0, FLT_MAX, -FLT_MAX,
                  1.1754943508222875e-38, 1e-45, 9.80665, 1e-7, 2.5e7]


# -- random messages ---------------------------------------------------------------------------
def random_scalar(rng: random.Random, ftype: str):
    if ftype in INT_RANGES:
        lo, hi = INT_RANGES[ftype]
        return rng.choice([lo, hi, 0, 1, max(lo, -1), rng.randint(lo, hi), rng.randint(lo, hi)])
    if ftype == "float":
        r = rng.random()
        if r < 0.4:
            return rng.choice(SPECIAL_FLOATS)
        if r < 0.7:                      # any 32-bit pattern: NaNs with payloads, denormals
            return struct.unpack("<f", rng.randbytes(4))[0]
        return rng.uniform(-1e4, 1e4)
    if ftype == "double":
        return rng.choice([rng.choice(SPECIAL_FLOATS), struct.unpack("<d", rng.randbytes(8))[0],
                           rng.uniform(-1e9, 1e9)])
    raise AssertionError(f"no generator for {ftype}")


def random_values(rng: random.Random, cls) -> list:
    """Constructor-order values; often zeros at the end of the wire layout, which MAVLink 2
    truncates, and sometimes a zero anywhere."""
    n = len(cls.fieldnames)
    zero_from = rng.randrange(n + 1) if rng.random() < 0.5 else n     # wire positions >= this: 0
    out = []
    for i, ftype in enumerate(cls.fieldtypes):
        w = cls.orders[i]
        count = cls.array_lengths[w]
        zero = w >= zero_from or rng.random() < 0.1
        make = (lambda: 0.0 if ftype in ("float", "double") else 0) if zero else (lambda: random_scalar(rng, ftype))
        out.append([make() for _ in range(count)] if count else make())
    return out


def pymavlink_pack(cls, values, seq, sysid, compid) -> bytes:
    mav = mavlink.MAVLink(None, sysid, compid)
    mav.seq = seq
    return cls(*values).pack(mav)


# -- comparing outcomes --------------------------------------------------------------------------
def same_value(a, b) -> bool:
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return (isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and len(a) == len(b)
                and all(same_value(x, y) for x, y in zip(a, b)))
    if isinstance(a, float) and isinstance(b, float):
        if math.isnan(a) or math.isnan(b):
            return math.isnan(a) and math.isnan(b)
        return a == b and math.copysign(1.0, a) == math.copysign(1.0, b)
    return type(a) is type(b) and a == b


def verdict(item):
    """A comparable summary of one decoded item, from the fast path or from pymavlink."""
    if type(item) is Truncated:
        return ("truncated", item.data)
    if type(item) is Frame:
        return ("message", mavlink.mavlink_map[item.msg_id].msgname, item.system_id, item.component_id,
                item.seq, tuple(item.fields))
    mid = item.get_msgId()
    if mid == mavlink.MAVLINK_MSG_ID_BAD_DATA:
        return ("bad", bytes(item.data), item.reason)
    if mid == mavlink.MAVLINK_MSG_ID_UNKNOWN:
        return ("unknown", item.get_type(), bytes(item.data))
    return ("message", item.get_type(), item.get_srcSystem(), item.get_srcComponent(), item.get_seq(),
            tuple(getattr(item, f) for f in item.get_fieldnames()))


def same_verdicts(fast: list, ref: list) -> bool:
    return len(fast) == len(ref) and all(
        len(a) == len(b) and all(same_value(x, y) if isinstance(x, (tuple, list, float)) else x == y
                                 for x, y in zip(a, b))
        for a, b in zip(fast, ref))


def pymavlink_verdicts(datagram: bytes, mav=None) -> list:
    """What a fresh robust pymavlink parser makes of one datagram, its leftover included."""
    mav = mav or mavlink.MAVLink(None)
    mav.robust_parsing = True
    msgs = mav.parse_buffer(datagram) or []
    out = [verdict(m) for m in msgs]
    if mav.buf_len():
        out.append(("truncated", bytes(mav.buf[mav.buf_index:])))
    return out


def random_frames(rng: random.Random, count: int, ids=SIM_LINK) -> list[bytes]:
    out = []
    for _ in range(count):
        cls = mavlink.mavlink_map[rng.choice(ids)]
        out.append(pymavlink_pack(cls, random_values(rng, cls), rng.randrange(256), rng.randrange(256),
                                  rng.randrange(256)))
    return out


# -- (a) encoding ----------------------------------------------------------------------------------
@pytest.mark.parametrize("msg_id", SIM_LINK, ids=NAMES.get)
def test_fast_encode_gives_pymavlinks_bytes(msg_id):
    rng = random.Random(msg_id)
    cls = mavlink.mavlink_map[msg_id]
    truncated = 0
    for k in range(PER_TYPE):
        if k % 250 == 0:                 # new identities now and then, seq carried on from 0
            enc = FastEncoder(rng.randrange(256), rng.randrange(256), SIM_LINK)
        values = random_values(rng, cls)
        seq = enc.seq
        frame = enc.encode(msg_id, values)
        assert frame == pymavlink_pack(cls, values, seq, enc.src_system, enc.src_component), values
        truncated += frame[1] < cls.unpacker.size
    assert truncated > PER_TYPE // 10    # the zeros really exercised MAVLink 2 truncation


def test_an_all_zero_payload_keeps_one_byte():
    cls = mavlink.MAVLink_local_position_ned_message
    frame = FastEncoder(1, 1, [cls.id]).encode(cls.id, (0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert frame[1] == 1 and len(frame) == 10 + 1 + 2
    assert frame == pymavlink_pack(cls, (0,) * 7, 0, 1, 1)


def test_decoded_fields_encode_back_to_the_same_frame():
    rng = random.Random(5)
    enc = FastEncoder(1, 51, SIM_LINK)
    dec = FastDecoder(SIM_LINK)
    for _ in range(500):
        cls = mavlink.mavlink_map[rng.choice(SIM_LINK)]
        enc.seq = rng.randrange(256)
        frame = pymavlink_pack(cls, random_values(rng, cls), enc.seq, 1, 51)
        [f] = dec.decode(frame)
        assert enc.encode(f.msg_id, f.fields) == frame


def test_bad_values_raise_like_pymavlink_and_do_not_use_up_a_seq():
    enc = FastEncoder(1, 1, SIM_LINK)
    ack = mavlink.MAVLINK_MSG_ID_COMMAND_ACK
    act = mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
    for msg_id, values in [(ack, (70000, 0, 0, 0, 1, 1)),            # command is a uint16
                           (ack, (1.5, 0, 0, 0, 1, 1)),              # not an integer
                           (act, (1, [0.0] * 15, 0, 1))]:            # controls has 16
        with pytest.raises(Exception) as fast_error:
            enc.encode(msg_id, values)
        with pytest.raises(Exception) as pymavlink_error:
            pymavlink_pack(mavlink.mavlink_map[msg_id], values, 0, 1, 1)
        assert fast_error.type is pymavlink_error.type or fast_error.type is struct.error
        assert enc.seq == 0


# -- (b), (c) decoding -----------------------------------------------------------------------------
@pytest.mark.parametrize("msg_id", SIM_LINK, ids=NAMES.get)
def test_fast_decode_gives_pymavlinks_values(msg_id):
    rng = random.Random(1000 + msg_id)
    cls = mavlink.mavlink_map[msg_id]
    dec = FastDecoder(SIM_LINK)
    spec = message_spec(cls)
    truncated = 0
    for _ in range(PER_TYPE):
        frame = pymavlink_pack(cls, random_values(rng, cls), rng.randrange(256), rng.randrange(256),
                               rng.randrange(256))
        truncated += frame[1] < spec.size
        [item] = dec.decode(frame)
        assert type(item) is Frame and type(item.fields) is spec.fields     # the fast path, not the fallback
        [ref] = mavlink.MAVLink(None).parse_buffer(frame)
        assert (item.msg_id, item.system_id, item.component_id, item.seq) == (
            ref.get_msgId(), ref.get_srcSystem(), ref.get_srcComponent(), ref.get_seq())
        assert item.fields._fields == tuple(ref.get_fieldnames())
        for name in ref.get_fieldnames():
            assert same_value(getattr(item.fields, name), getattr(ref, name)), (name, frame.hex())
    assert truncated > PER_TYPE // 10


@pytest.mark.parametrize("msg_id", SIM_LINK, ids=NAMES.get)
def test_every_truncation_length_decodes_like_pymavlink(msg_id):
    """Hand-made frames with the payload cut at every length 0..full (CRC recomputed): zero
    padding must give what pymavlink's padding gives, and length 0 too."""
    rng = random.Random(7)
    cls = mavlink.mavlink_map[msg_id]
    full = cls.unpacker.pack(*[v for v in _wire_items(cls, random_values(rng, cls))])
    dec = FastDecoder(SIM_LINK)
    for plen in range(len(full) + 1):
        frame = _frame(cls, full[:plen], seq=plen)
        [item] = dec.decode(frame)
        assert type(item) is Frame
        assert same_verdicts([verdict(item)], pymavlink_verdicts(frame))


def test_a_payload_longer_than_known_goes_to_pymavlink():
    cls = mavlink.MAVLink_hil_sensor_message
    full = cls.unpacker.pack(*_wire_items(cls, [5] + [1.0] * 13 + [8191, 2]))
    frame = _frame(cls, full + b"\x07\x08")                 # a newer dialect's extension
    [item] = FastDecoder(SIM_LINK).decode(frame)
    assert type(item) is cls
    assert same_verdicts([verdict(item)], pymavlink_verdicts(frame))


def _wire_items(cls, values):
    """Flat wire-order struct items of constructor-order values, the way pymavlink's pack
    orders them (test-side twin of the fast packer, from the same tables)."""
    items = []
    for w in range(len(cls.fieldnames)):
        v = values[cls.orders.index(w)]
        items.extend(v) if cls.array_lengths[w] else items.append(v)
    return items


def _frame(cls, payload: bytes, seq=0, sysid=1, compid=1, flags=0, msg_id=None) -> bytes:
    """A MAVLink 2 frame around any payload, CRC computed with pymavlink's own x25crc."""
    msg_id = cls.id if msg_id is None else msg_id
    head = struct.pack("<BBBBBBBHB", 0xFD, len(payload), flags, 0, seq, sysid, compid,
                       msg_id & 0xFFFF, msg_id >> 16) + payload
    crc = mavcrc.x25crc(head[1:])
    crc.accumulate(bytes((cls.crc_extra,)))
    return head + struct.pack("<H", crc.crc)


# -- (d) several frames in a datagram ----------------------------------------------------------------
def test_datagrams_of_several_frames_decode_like_pymavlink():
    rng = random.Random(11)
    dec = FastDecoder(SIM_LINK)
    fast_frames = 0
    for _ in range(1000):
        datagram = b"".join(random_frames(rng, rng.randrange(1, 7)))
        out = dec.decode(datagram)
        fast_frames += sum(type(i) is Frame for i in out)
        assert same_verdicts([verdict(i) for i in out], pymavlink_verdicts(datagram))
    assert fast_frames > 3000


def test_a_plant_step_datagram_is_all_fast():
    rng = random.Random(12)
    order = [mavlink.MAVLINK_MSG_ID_HIL_GPS, mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION,
             mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_HIL_SENSOR]
    enc = FastEncoder(1, 51, order)
    datagram = b"".join(enc.encode(mid, random_values(rng, mavlink.mavlink_map[mid])) for mid in order)
    out = FastDecoder(SIM_LINK).decode(datagram)
    assert [(type(i), i.msg_id, i.seq) for i in out] == [(Frame, mid, k) for k, mid in enumerate(order)]
    assert same_verdicts([verdict(i) for i in out], pymavlink_verdicts(datagram))


def test_memoryview_and_bytearray_input():
    rng = random.Random(13)
    datagram = b"".join(random_frames(rng, 4))
    dec = FastDecoder(SIM_LINK)
    ref = [verdict(i) for i in dec.decode(datagram)]
    for data in (bytearray(datagram), memoryview(datagram), memoryview(b"xx" + datagram)[2:]):
        assert same_verdicts([verdict(i) for i in dec.decode(data)], ref)


# -- (e) the fallback ----------------------------------------------------------------------------------
def _named_bad_inputs() -> dict[str, bytes]:
    rng = random.Random(21)
    good = random_frames(rng, 3)
    signer = mavlink.MAVLink(None, 1, 1)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.sign_outgoing = True
    signer.signing.timestamp = 123456
    signed = mavlink.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3).pack(signer)
    v1 = mavlink.MAVLink(None, 1, 1)
    bad_crc = bytearray(good[0])
    bad_crc[-2] ^= 0x01
    hsq = mavlink.MAVLink_hil_state_quaternion_message
    full = hsq.unpacker.pack(*_wire_items(hsq, [1, [1.0, 0.0, 0.0, 0.0]] + [2] * 14))
    return {
        "signed frame": signed,
        "signed then fast frames": signed + good[1] + good[2],
        "unknown incompat flag": _frame(hsq, full, flags=0x02),
        "other message id": mavlink.MAVLink_param_request_list_message(1, 1).pack(mavlink.MAVLink(None, 1, 1)),
        "message id not in the dialect": _frame(hsq, b"\x12\x34", msg_id=12345),
        "mavlink 1 frame": mavlink.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3).pack(v1, force_mavlink1=True),
        "mavlink 1 then v2": (mavlink.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3).pack(v1, force_mavlink1=True)
                              + good[0]),
        "bad crc": bytes(bad_crc),
        "bad crc between good ones": good[1] + bytes(bad_crc) + good[2],
        "crc extra of another message": _frame(mavlink.MAVLink_heartbeat_message, full, msg_id=hsq.id),
        "garbage": rng.randbytes(300),
        "garbage then a frame": rng.randbytes(20).replace(b"\xfd", b"\x00").replace(b"\xfe", b"\x00") + good[0],
        "a frame then garbage": good[0] + b"\x00\x01\x02",
        "truncated frame": good[0][:len(good[0]) // 2],
        "frame then a truncated one": good[0] + good[1][:-1],
        "just a marker": b"\xfd",
        "a header only": good[0][:10],
        "empty": b"",
    }


@pytest.mark.parametrize("name", list(_named_bad_inputs()))
def test_unusual_input_gets_pymavlinks_verdict(name):
    datagram = _named_bad_inputs()[name]
    out = FastDecoder(SIM_LINK).decode(datagram)
    ref = pymavlink_verdicts(datagram)
    assert same_verdicts([verdict(i) for i in out], ref), (out, ref)
    if name in ("signed frame", "other message id", "mavlink 1 frame"):
        [m] = out
        assert type(m) is not Frame and m.get_msgId() >= 0        # a pymavlink message
    if name in ("bad crc", "unknown incompat flag", "crc extra of another message"):
        assert [i.get_type() for i in out] == ["BAD_DATA"]
    if name.startswith("truncated") or name in ("just a marker", "a header only"):
        assert type(out[-1]) is Truncated


def test_mutated_datagrams_get_pymavlinks_verdict():
    """Random damage to good datagrams (bytes changed, cut, appended): the fast decoder never
    raises and always agrees with pymavlink."""
    rng = random.Random(31)
    dec = FastDecoder(SIM_LINK)
    for _ in range(3000):
        data = bytearray(b"".join(random_frames(rng, rng.randrange(1, 4))))
        for _ in range(rng.randrange(1, 4)):
            op = rng.randrange(4)
            if op == 0:
                data[rng.randrange(len(data))] = rng.randrange(256)
            elif op == 1 and len(data) > 1:
                data[1 + rng.randrange(min(len(data) - 1, 12))] ^= 1 << rng.randrange(8)   # header bits
            elif op == 2 and len(data) > 1:
                del data[rng.randrange(1, len(data)):]
            else:
                data += rng.randbytes(rng.randrange(1, 30))
            if not data:
                data = bytearray(b"\xfd")
        datagram = bytes(data)
        assert same_verdicts([verdict(i) for i in dec.decode(datagram)], pymavlink_verdicts(datagram)), datagram.hex()


def test_with_a_signing_key_pymavlink_checks_every_frame():
    key = bytes(range(32))

    def keyed():
        mav = mavlink.MAVLink(None)
        mav.signing.secret_key = key
        return mav
    signer = mavlink.MAVLink(None, 1, 1)
    signer.signing.secret_key, signer.signing.sign_outgoing = key, True
    unsigned = random_frames(random.Random(41), 2)
    datagram = unsigned[0] + mavlink.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3).pack(signer) + unsigned[1]
    out = FastDecoder(SIM_LINK, keyed()).decode(datagram)
    assert [i.get_type() for i in out] == ["BAD_DATA", "HEARTBEAT", "BAD_DATA"]
    assert same_verdicts([verdict(i) for i in out], pymavlink_verdicts(datagram, keyed()))


def test_a_shared_endpoints_partial_frame_does_not_leak_in():
    """The fallback may share a pymavlink endpoint (the flight controller's does); whatever
    another user left in its buffer must not change a datagram's verdict."""
    rng = random.Random(45)
    mav = mavlink.MAVLink(None)
    mav.parse_buffer(random_frames(rng, 1)[0][:15])        # half a frame, left in mav.buf
    datagram = b"\x00\x01" + random_frames(rng, 1)[0]      # starts off the fast path
    out = FastDecoder(SIM_LINK, mav).decode(datagram)
    assert same_verdicts([verdict(i) for i in out], pymavlink_verdicts(datagram))
    assert mav.buf_len() == 0


def test_frame_of_puts_a_pymavlink_message_in_the_fast_shape():
    frame = pymavlink_pack(mavlink.MAVLink_command_ack_message, (511, 4, 0, 0, 1, 1), 9, 1, 51)
    [fast] = FastDecoder(SIM_LINK).decode(frame)
    [slow] = FastDecoder([]).decode(frame)
    wrapped = frame_of(slow)
    assert wrapped[:4] == fast[:4] == (mavlink.MAVLINK_MSG_ID_COMMAND_ACK, 1, 51, 9)
    assert all(getattr(wrapped.fields, f) == getattr(fast.fields, f) for f in fast.fields._fields)


# -- (f) sequence numbers ----------------------------------------------------------------------------
def test_sequence_numbers_run_on_mod_256_per_encoder():
    rng = random.Random(51)
    a = FastEncoder(1, 51, SIM_LINK[:4])                # the rest goes through pymavlink
    b = FastEncoder(1, 1, SIM_LINK)
    seen_a = []
    for k in range(1000):
        mid = rng.choice(SIM_LINK)
        frame = a.encode(mid, random_values(rng, mavlink.mavlink_map[mid]))
        [m] = mavlink.MAVLink(None).parse_buffer(frame)
        assert m.get_msgId() == mid
        seen_a.append(m.get_seq())
        if k % 3 == 0:
            b.encode(mavlink.MAVLINK_MSG_ID_HEARTBEAT, (2, 12, 1, 0, 3, 3))
    assert seen_a == [k % 256 for k in range(1000)]
    assert b.seq == 334 % 256


# -- the table is derived and generic --------------------------------------------------------------
GENERIC = [c for c in mavlink.mavlink_map.values() if "char" not in c.fieldtypes]


def test_the_table_builds_for_every_message_without_char_fields():
    assert len(GENERIC) > 150
    rng = random.Random(61)
    ids = [c.id for c in GENERIC]
    enc = FastEncoder(3, 4, ids)
    dec = FastDecoder(ids)
    for cls in GENERIC:
        for _ in range(20):
            values = random_values(rng, cls)
            seq = enc.seq
            frame = enc.encode(cls.id, values)
            assert frame == pymavlink_pack(cls, values, seq, 3, 4), cls.msgname
            out = dec.decode(frame)
            assert type(out[0]) is Frame
            assert same_verdicts([verdict(i) for i in out], pymavlink_verdicts(frame)), cls.msgname


def test_char_fields_are_refused():
    with pytest.raises(ValueError, match="STATUSTEXT"):
        message_spec(mavlink.MAVLink_statustext_message)


def test_the_crc_is_pymavlinks():
    rng = random.Random(71)
    for _ in range(500):
        data = rng.randbytes(rng.randrange(0, 300))
        slow = mavcrc.x25crc_slow(data)
        assert fastmav.crc16(data) == slow.crc
        extra = rng.randrange(256)
        slow.accumulate(bytes((extra,)))
        assert fastmav.crc16(bytes((extra,)), fastmav.crc16(data)) == slow.crc


def test_the_benchmark_runs():
    """closedloop/bench_codec.py stays runnable (its figures are not asserted)."""
    import io
    from closedloop.bench_codec import bench_codec
    out = io.StringIO()
    results = bench_codec(number=5, file=out)
    assert set(NAMES.values()) | {"plant datagram, GPS", "plant datagram", "actuator answer"} == set(results)
    assert all(len(row) == 4 and all(us > 0 for us in row) for row in results.values())
    assert "HIL_SENSOR" in out.getvalue()
