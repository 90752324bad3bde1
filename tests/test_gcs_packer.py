"""FramePacker (flightstack/mavlink/codec.py) packs what pymavlink's pack does, byte for byte."""
import struct

import pytest

from flightstack.mavlink.codec import FramePacker, mavlink


def _sample(cls, k: int):
    """Constructor values of message class `cls`, varied by k (non-zero, so that the trailing-zero
    truncation has work to do only where a value is 0)."""
    values = []
    for name in cls.fieldnames:
        i = cls.ordered_fieldnames.index(name)
        t, n = cls.fieldtypes[cls.fieldnames.index(name)], cls.array_lengths[i]
        v = (0.25 * (k + 1) if t in ("float", "double") else (k + 3) % 100)
        values.append([v] * n if n else v)
    return values


def _classes():
    return [cls for cls in mavlink.mavlink_map.values() if "char" not in cls.fieldtypes]


def test_every_message_without_char_fields_packs_as_pymavlink_does():
    mav = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
    packer = FramePacker(7, 1)
    classes = _classes()
    assert len(classes) > 100
    for cls in classes:
        for k in (0, 1):
            msg = cls(*_sample(cls, k))
            assert packer.pack(msg) == msg.pack(mav), cls.msgname
        zero = cls(*[[0] * len(v) if isinstance(v, list) else 0 for v in _sample(cls, 0)])
        assert packer.pack(zero) == zero.pack(mav), cls.msgname     # payload truncated to one byte


def test_char_messages_and_sequence_stay_pymavlinks():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    packer = FramePacker(1, 1)
    text = mavlink.MAVLink_statustext_message(6, b"hello")
    att = mavlink.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0.0, 0.0, 0.0)
    for _ in range(3):                                  # seq stays 0, frame after frame
        assert packer.pack(text) == text.pack(mav)
        assert packer.pack(att) == att.pack(mav)
        assert packer.pack(att)[4] == 0


def test_out_of_range_raises_as_pymavlink_does():
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    msg = mavlink.MAVLink_vfr_hud_message(1.0, 1.0, 70000, 50, 1.0, 0.0)   # heading is int16
    with pytest.raises(struct.error):
        msg.pack(mav)
    with pytest.raises(struct.error):
        FramePacker(1, 1).pack(msg)
