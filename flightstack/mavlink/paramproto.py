"""MAVLink parameter protocol over the one registry, with PX4's types and encoding.

Integer and enum parameters (`ParamDef.integer`) are MAV_PARAM_TYPE_INT32, everything else
REAL32. As PX4 does (and announces with MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), an
INT32 travels byte-wise in the float param_value field: its four bytes are the float's, so
2 is sent as the float whose bits are 0x00000002.

List streams every parameter in index order, a few per poll so a client's buffer never
overflows; read by name or index; set always answers with PARAM_VALUE holding the value now in
force, with its type (the old value when a set is refused, with a STATUSTEXT saying why). A set
whose param_type is not the parameter's is refused, as MAVSDK and QGC compare types strictly.
"""
from __future__ import annotations

import struct

from flightstack.mavlink.codec import mavlink
from flightstack.params import ParamDef, ParamRegistry

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT32 = mavlink.MAV_PARAM_TYPE_INT32
BURST = 8          # PARAM_VALUEs per poll while streaming a list
_F32, _I32 = struct.Struct("<f"), struct.Struct("<i")


def param_type(d: ParamDef) -> int:
    return INT32 if d.integer else REAL32


def type_name(t: int) -> str:
    e = mavlink.enums["MAV_PARAM_TYPE"].get(t)
    return e.name.replace("MAV_PARAM_TYPE_", "") if e else str(t)


def encode_value(d: ParamDef, value: float) -> float:
    """The param_value field for a parameter's value (byte-wise for INT32)."""
    if d.integer:
        return _F32.unpack(_I32.pack(int(value)))[0]
    return value


def decode_value(t: int, field: float) -> float:
    """The value a param_value field of type t carries (INT32 byte-wise)."""
    if t == INT32:
        try:
            return float(_I32.unpack(_F32.pack(field))[0])
        except (OverflowError, struct.error):
            return float("nan")
    return field


class ParamProtocol:
    def __init__(self, registry: ParamRegistry):
        self.reg = registry
        self.streams: list[list] = []     # [link, next index]

    def value_msg(self, index: int):
        d, v = self.reg.at(index)
        return mavlink.MAVLink_param_value_message(d.name.encode(), encode_value(d, v), param_type(d),
                                                   len(self.reg), index)

    def request_list(self, link) -> None:
        for s in self.streams:
            if s[0] is link:
                s[1] = 0          # a second request restarts the list
                return
        self.streams.append([link, 0])

    def pending(self):
        """(link, messages) to send this poll for the lists being streamed."""
        out = []
        for s in list(self.streams):
            link, i = s
            n = min(len(self.reg), i + BURST)
            out.append((link, [self.value_msg(k) for k in range(i, n)]))
            if n >= len(self.reg):
                self.streams.remove(s)
            else:
                s[1] = n
        return out

    def read(self, param_id: str, index: int):
        """(message or None, error text or None)."""
        if index >= 0:
            if index >= len(self.reg):
                return None, f"unknown parameter index {index}"
            return self.value_msg(index), None
        name = param_id.strip("\x00")
        if name not in self.reg:
            return None, f"unknown parameter {name!r}"
        return self.value_msg(self.reg.index(name)), None

    def set(self, param_id: str, value: float, ptype: int):
        """(PARAM_VALUE or None, refusal text or None) for a PARAM_SET of `value` (the
        param_value field) with param_type `ptype`: the value now in force is always sent back,
        the old one when the set is refused."""
        name = param_id.strip("\x00")
        if name not in self.reg:
            return None, f"PARAM_SET refused: unknown parameter {name!r}"
        d = self.reg.definition(name)
        before = self.reg.get(name)
        msg = self.value_msg(self.reg.index(name))
        if ptype != param_type(d):
            return msg, (f"PARAM_SET refused, kept {before:g}: {name} is {type_name(param_type(d))}, "
                         f"not {type_name(ptype)}")
        why = self.reg.set(name, decode_value(ptype, value) if isinstance(value, float) else float("nan"))
        if why:
            return msg, f"PARAM_SET refused, kept {before:g}: {why}"
        return self.value_msg(self.reg.index(name)), None
